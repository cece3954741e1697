"""The onboard estimators of the simulator: what a PX4 vehicle's controllers see.

- :mod:`~flightlab.estimator.params`: noise parameters and their sources (PX4 EKF2 and
  attitude_estimator_q defaults).
- :mod:`~flightlab.estimator.kalman`: per-axis Kalman filter for position, velocity and
  accelerometer bias, on a delayed fusion horizon with an output predictor.
- :mod:`~flightlab.estimator.attitude`: Mahony complementary filter (gyro, accelerometer, heading).
- :mod:`~flightlab.estimator.onboard`: both filters driven by the IMU, GPS and barometer, one
  control period at a time (compiled; called from the simulator's closed loop): ``ekf``.
- :mod:`~flightlab.estimator.ekf2`: a joint error-state filter in the manner of EKF2: ``ekf2``.
- :mod:`~flightlab.estimator.choice`: the estimators by name and the one step function the loop
  calls.

Pure math: no I/O, no simulator imports. This package file imports nothing, so that the command
line can name the estimators (:data:`ONBOARD_NAMES`) before any numerical code is loaded.
"""

ONBOARD_NAMES = ("ekf", "ekf2")
"""The onboard estimators' names (``--estimator``): :data:`flightlab.estimator.choice.ONBOARD`'s keys."""
