"""The onboard estimator, one control period at a time: attitude filter, then the position filter
on a delayed fusion horizon, then the output predictor.

Delayed horizon (as EKF2): the position filter runs ``D = gps_delay_steps`` periods behind the
present, so that a GPS sample that arrives now, taken D periods ago, is fused against the state
of the time it was taken. Barometer samples (no delay) wait in a buffer until the horizon
reaches them. The estimate handed to the controller is the horizon state propagated forward
through the buffered accelerations of the last D periods. EKF2 does that last step with a
complementary output predictor; for this linear filter the propagation is exact.

Conventions: NED, FRD body, quaternion (w, x, y, z) body to NED, SI units.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from flightlab.jit import jit
from flightlab.estimator.attitude import mahony_update
from flightlab.estimator.kalman import P_POS, P_VEL, fuse_axis, predict_axis, propagate_mean
from flightlab.estimator.params import EstimatorParams
from flightlab.vehicle import GRAVITY

NORTH, EAST, DOWN = 0, 1, 2


class EstimatorMemory(NamedTuple):
    """Everything the estimator carries from one period to the next.

    Attributes
    ----------
    x : ndarray (3, 3)
        Horizon state per NED axis: position, velocity, accelerometer bias.
    P : ndarray (3, 3, 3)
        Horizon covariance per axis.
    acc : ndarray (D + 1, 3)
        Ring buffer of measured NED accelerations [m/s^2], one per period.
    baro : ndarray (D + 1,)
        Ring buffer of barometric down positions [m].
    q : ndarray (4,)
        Attitude estimate.
    gyro_bias : ndarray (3,)
        Gyro bias estimate [rad/s].
    out : ndarray (3, 3)
        The present-time estimate (output predictor) per axis.
    acc_kinematic : ndarray (3,)
        Acceleration of the present-time estimate over the last period, NED [m/s^2].
    innovations : ndarray (6, 2)
        Last innovation and its variance, by row: GPS position N, E; GPS velocity N, E, D; baro.
    step : ndarray (1,) int64
        Periods done.
    """

    x: np.ndarray
    P: np.ndarray
    acc: np.ndarray
    baro: np.ndarray
    q: np.ndarray
    gyro_bias: np.ndarray
    out: np.ndarray
    acc_kinematic: np.ndarray
    innovations: np.ndarray
    step: np.ndarray


def initial_memory(params: EstimatorParams, position_ned, velocity_ned=(0.0, 0.0, 0.0),
                   q=(1.0, 0.0, 0.0, 0.0)) -> EstimatorMemory:
    """Memory at start-up: state at the given position, EKF2's initial uncertainties.

    Initial 1-sigma: position ``gps_pos_noise``, velocity ``gps_vel_noise``, bias
    ``acc_bias_init`` (EKF2_ABIAS_INIT).
    """
    x = np.zeros((3, 3))
    x[:, P_POS] = position_ned
    x[:, P_VEL] = velocity_ned
    P = np.zeros((3, 3, 3))
    P[:, 0, 0] = params.gps_pos_noise ** 2
    P[DOWN, 0, 0] = params.baro_noise ** 2
    P[:, 1, 1] = params.gps_vel_noise ** 2
    P[:, 2, 2] = params.acc_bias_init ** 2
    ring = params.gps_delay_steps + 1
    return EstimatorMemory(x=x, P=P, acc=np.zeros((ring, 3)), baro=np.full(ring, float(position_ned[2])),
                           q=np.array(q, dtype=np.float64), gyro_bias=np.zeros(3), out=x.copy(),
                           acc_kinematic=np.zeros(3), innovations=np.zeros((6, 2)), step=np.zeros(1, dtype=np.int64))


@jit
def onboard_step(mem, prm, rate_meas, f_body, psi_meas, baro_down, gps_new, gps_pos, gps_vel):
    """Advance the estimator by one period (``prm.dt``) and update ``mem.out``.

    Parameters
    ----------
    mem : EstimatorMemory
    prm : EstimatorParams
    rate_meas, f_body : ndarray (3,)
        Mean gyro rate [rad/s] and specific force [m/s^2] over the period just ended.
    psi_meas : float
        Magnetometer heading [rad].
    baro_down : float
        Barometric height as a down position [m].
    gps_new : bool
        A GPS sample arrived this period (taken ``gps_delay_steps`` periods ago).
    gps_pos, gps_vel : ndarray (3,)
        That sample: NED position [m] and velocity [m/s].
    """
    dt = prm.dt
    w, x, y, z = mem.q[0], mem.q[1], mem.q[2], mem.q[3]
    # acceleration compensation (attitude_estimator_q's ATT_ACC_COMP): remove the estimated
    # kinematic acceleration so that the accelerometer's reference is gravity alone
    k0, k1, k2 = mem.acc_kinematic[0], mem.acc_kinematic[1], mem.acc_kinematic[2]
    gravity_body = np.empty(3)
    gravity_body[0] = f_body[0] - ((1 - 2 * (y * y + z * z)) * k0 + 2 * (x * y + w * z) * k1 + 2 * (x * z - w * y) * k2)
    gravity_body[1] = f_body[1] - (2 * (x * y - w * z) * k0 + (1 - 2 * (x * x + z * z)) * k1 + 2 * (y * z + w * x) * k2)
    gravity_body[2] = f_body[2] - (2 * (x * z + w * y) * k0 + 2 * (y * z - w * x) * k1 + (1 - 2 * (x * x + y * y)) * k2)
    mahony_update(mem.q, mem.gyro_bias, rate_meas, gravity_body, psi_meas, dt,
                  prm.w_acc, prm.w_mag, prm.w_gyro_bias, prm.gyro_bias_max)
    w, x, y, z = mem.q[0], mem.q[1], mem.q[2], mem.q[3]
    f0, f1, f2 = f_body[0], f_body[1], f_body[2]
    a_n = (1 - 2 * (y * y + z * z)) * f0 + 2 * (x * y - w * z) * f1 + 2 * (x * z + w * y) * f2
    a_e = 2 * (x * y + w * z) * f0 + (1 - 2 * (x * x + z * z)) * f1 + 2 * (y * z - w * x) * f2
    a_d = 2 * (x * z - w * y) * f0 + 2 * (y * z + w * x) * f1 + (1 - 2 * (x * x + y * y)) * f2 + GRAVITY
    k = mem.step[0]
    delay = prm.gps_delay_steps
    ring = delay + 1
    slot = k % ring
    mem.acc[slot, 0], mem.acc[slot, 1], mem.acc[slot, 2] = a_n, a_e, a_d
    mem.baro[slot] = baro_down
    acc_var = prm.acc_noise * prm.acc_noise
    bias_var = (prm.acc_bias_noise * dt) ** 2
    first = 0
    if k >= delay:
        horizon = (k - delay) % ring
        for axis in range(3):
            predict_axis(mem.x[axis], mem.P[axis], mem.acc[horizon, axis], dt, acc_var, bias_var)
        nu, s = fuse_axis(mem.x[DOWN], mem.P[DOWN], P_POS, mem.baro[horizon], prm.baro_noise ** 2,
                          prm.acc_bias_limit)
        mem.innovations[5, 0], mem.innovations[5, 1] = nu, s
        if gps_new:
            for axis in range(2):
                nu, s = fuse_axis(mem.x[axis], mem.P[axis], P_POS, gps_pos[axis], prm.gps_pos_noise ** 2,
                                  prm.acc_bias_limit)
                mem.innovations[axis, 0], mem.innovations[axis, 1] = nu, s
            for axis in range(3):
                nu, s = fuse_axis(mem.x[axis], mem.P[axis], P_VEL, gps_vel[axis], prm.gps_vel_noise ** 2,
                                  prm.acc_bias_limit)
                mem.innovations[2 + axis, 0], mem.innovations[2 + axis, 1] = nu, s
        first = k - delay + 1
    for axis in range(3):
        mem.acc_kinematic[axis] = -mem.out[axis, P_VEL]
        for i in range(3):
            mem.out[axis, i] = mem.x[axis, i]
    for j in range(first, k + 1):
        for axis in range(3):
            propagate_mean(mem.out[axis], mem.acc[j % ring, axis], dt)
    for axis in range(3):
        mem.acc_kinematic[axis] = (mem.acc_kinematic[axis] + mem.out[axis, P_VEL]) / dt
    mem.step[0] = k + 1


@jit
def estimate_as_paper_state(mem, rate_meas, est, q_out):
    """The estimate in the controllers' layout: paper frame ``x y z vx vy vz roll pitch yaw p q r``
    (z up) into ``est`` (12,), and the attitude quaternion into ``q_out`` (4,)."""
    w, x, y, z = mem.q[0], mem.q[1], mem.q[2], mem.q[3]
    est[0], est[1], est[2] = mem.out[NORTH, P_POS], mem.out[EAST, P_POS], -mem.out[DOWN, P_POS]
    est[3], est[4], est[5] = mem.out[NORTH, P_VEL], mem.out[EAST, P_VEL], -mem.out[DOWN, P_VEL]
    est[6] = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    est[7] = math.asin(min(max(2.0 * (w * y - z * x), -1.0), 1.0))
    est[8] = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    for i in range(3):
        est[9 + i] = rate_meas[i] - mem.gyro_bias[i]
    for i in range(4):
        q_out[i] = mem.q[i]

