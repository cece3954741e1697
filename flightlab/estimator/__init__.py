"""The onboard estimator of the simulator: what a PX4 vehicle's controllers see.

- :mod:`~flightlab.estimator.params`: noise parameters and their sources (PX4 EKF2 and
  attitude_estimator_q defaults).
- :mod:`~flightlab.estimator.kalman`: per-axis Kalman filter for position, velocity and
  accelerometer bias, on a delayed fusion horizon with an output predictor.
- :mod:`~flightlab.estimator.attitude`: Mahony complementary filter (gyro, accelerometer, heading).
- :mod:`~flightlab.estimator.onboard`: both filters driven by the IMU, GPS and barometer, one
  control period at a time (compiled; called from the simulator's closed loop).

Pure math: no I/O, no simulator imports.
"""
