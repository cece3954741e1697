"""PX4's multicopter cascade as pure math (numpy), parameterised from a log's parameters.

Each stage is a law PX4 runs on board, written from its public source (the tags named in
docs/px4-replay.md), vectorised over samples so that a replay can feed each stage the logged
inputs of that stage:

- :mod:`.params`: parameter values over time (initial values, changes, PX4 defaults);
- :mod:`.attitude`: attitude error with yaw weight -> body rates setpoint;
- :mod:`.rate`: rate PID (K-scaled P/I/D, feed-forward, integrator with anti-windup) -> torque;
- :mod:`.allocation`: rotor effectiveness, normalised pseudo-inverse, sequential desaturation;
- :mod:`.output`: thrust curve and the motor -> PWM mapping.
"""
