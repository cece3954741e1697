"""Estimator parameters, each with its source.

Sources: PX4 ``src/modules/ekf2/module.yaml`` (EKF2 defaults, as tabulated in the project's
outdoor fact sheet; the gyro-bias parameters from ``params_gyro_bias.yaml`` beside it) and PX4
``src/modules/attitude_estimator_q/attitude_estimator_q_params.c`` (complementary-filter
weights). See docs/simulator.md and docs/ekf2.md.
"""
from __future__ import annotations

from collections.abc import Mapping
from typing import NamedTuple


class EstimatorParams(NamedTuple):
    """What the onboard estimator assumes (not what the sensors do: see the campaign).

    Attributes
    ----------
    dt : float
        Filter step [s]: EKF2_PREDICT_US = 10000 us, equal to the control period.
    acc_noise : float
        Accelerometer process noise, EKF2_ACC_NOISE = 0.35 [m/s^2].
    acc_bias_noise : float
        Accelerometer bias process noise, EKF2_ACC_B_NOISE = 0.003 [m/s^3].
    acc_bias_init : float
        Initial 1-sigma accelerometer bias, EKF2_ABIAS_INIT = 0.2 [m/s^2].
    acc_bias_limit : float
        Clamp of the bias estimate, EKF2_ABL_LIM = 0.4 [m/s^2].
    gps_pos_noise : float
        GPS position observation noise, EKF2_GPS_P_NOISE = 0.5 [m].
    gps_vel_noise : float
        GPS velocity observation noise, EKF2_GPS_V_NOISE = 0.3 [m/s].
    baro_noise : float
        Barometric height observation noise, EKF2_BARO_NOISE = 3.5 [m].
    gps_delay_steps : int
        GPS measurement delay in filter steps: EKF2_GPS_DELAY = 110 ms = 11 steps. The fusion
        horizon lags the present by this much.
    w_acc : float
        Accelerometer weight of the attitude filter, ATT_W_ACC = 0.2 [1/s].
    w_mag : float
        Heading weight, ATT_W_MAG = 0.1 [1/s].
    w_gyro_bias : float
        Gyro bias weight, ATT_W_GYRO_BIAS = 0.1 [1/s^2].
    gyro_bias_max : float
        Clamp of the gyro bias estimate, ATT_BIAS_MAX = 0.05 [rad/s].
    gyro_noise : float
        Rate gyro process noise of the joint filter (:mod:`~flightlab.estimator.ekf2`),
        EKF2_GYR_NOISE = 0.015 [rad/s].
    gyro_bias_noise : float
        Gyro bias process noise, EKF2_GYR_B_NOISE = 0.001 [rad/s^2].
    gyro_bias_init : float
        Initial 1-sigma gyro bias, EKF2_GBIAS_INIT = 0.1 [rad/s].
    gyro_bias_limit : float
        Clamp of the joint filter's gyro bias estimate, EKF2_GYR_B_LIM = 0.15 [rad/s].
    angle_err_init : float
        Initial 1-sigma tilt error after alignment, EKF2_ANGERR_INIT = 0.1 [rad].
    head_noise : float
        Magnetic heading observation noise, EKF2_HEAD_NOISE = 0.3 [rad].
    tau_vel : float
        Time constant of the output predictor's velocity tracking, EKF2_TAU_VEL = 0.25 [s].
    tau_pos : float
        Time constant of the output predictor's position tracking, EKF2_TAU_POS = 0.25 [s].
    """

    dt: float = 0.01
    acc_noise: float = 0.35
    acc_bias_noise: float = 0.003
    acc_bias_init: float = 0.2
    acc_bias_limit: float = 0.4
    gps_pos_noise: float = 0.5
    gps_vel_noise: float = 0.3
    baro_noise: float = 3.5
    gps_delay_steps: int = 11
    w_acc: float = 0.2
    w_mag: float = 0.1
    w_gyro_bias: float = 0.1
    gyro_bias_max: float = 0.05
    gyro_noise: float = 0.015
    gyro_bias_noise: float = 0.001
    gyro_bias_init: float = 0.1
    gyro_bias_limit: float = 0.15
    angle_err_init: float = 0.1
    head_noise: float = 0.3
    tau_vel: float = 0.25
    tau_pos: float = 0.25


PX4_DEFAULTS = EstimatorParams()
"""The estimator as a PX4 vehicle runs it out of the box."""

PX4_PARAMETERS = {"acc_noise": "EKF2_ACC_NOISE", "acc_bias_noise": "EKF2_ACC_B_NOISE", "acc_bias_init": "EKF2_ABIAS_INIT",
                  "acc_bias_limit": "EKF2_ABL_LIM", "gps_pos_noise": "EKF2_GPS_P_NOISE",
                  "gps_vel_noise": "EKF2_GPS_V_NOISE", "baro_noise": "EKF2_BARO_NOISE",
                  "gps_delay_steps": "EKF2_GPS_DELAY", "w_acc": "ATT_W_ACC", "w_mag": "ATT_W_MAG",
                  "w_gyro_bias": "ATT_W_GYRO_BIAS", "gyro_bias_max": "ATT_BIAS_MAX",
                  "gyro_noise": "EKF2_GYR_NOISE", "gyro_bias_noise": "EKF2_GYR_B_NOISE",
                  "gyro_bias_init": "EKF2_GBIAS_INIT", "gyro_bias_limit": "EKF2_GYR_B_LIM",
                  "angle_err_init": "EKF2_ANGERR_INIT", "head_noise": "EKF2_HEAD_NOISE",
                  "tau_vel": "EKF2_TAU_VEL", "tau_pos": "EKF2_TAU_POS"}
"""Each field of :class:`EstimatorParams` -> the PX4 parameter it is (``EKF2_GPS_DELAY`` in ms,
the field in filter steps)."""


def from_px4(parameters: Mapping[str, float], base: EstimatorParams = PX4_DEFAULTS) -> EstimatorParams:
    """The filter a log's parameters set: each of :data:`PX4_PARAMETERS` the log has replaces
    ``base``'s value; the others stay."""
    values = {}
    for name, px4 in PX4_PARAMETERS.items():
        if px4 in parameters:
            value = float(parameters[px4])
            value = float(f"{value:.7g}")   # a float32 parameter, as it was set
            values[name] = max(0, int(round(value * 1e-3 / base.dt))) if name == "gps_delay_steps" else value
    return base._replace(**values)


def to_px4(params: EstimatorParams) -> dict[str, float]:
    """The PX4 parameters of a filter (the inverse of :func:`from_px4`)."""
    return {px4: (getattr(params, name) * params.dt * 1e3 if name == "gps_delay_steps" else getattr(params, name))
            for name, px4 in PX4_PARAMETERS.items()}
