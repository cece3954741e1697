"""A joint error-state Kalman filter in the manner of PX4's EKF2: attitude, velocity, position
and both IMU biases in one state, on a delayed fusion horizon, with a complementary output
predictor. A second onboard estimator beside :mod:`~flightlab.estimator.onboard` (Mahony
attitude filter plus per-axis linear Kalman filter), driven the same way (:func:`ekf2_step` has
the signature of :func:`~flightlab.estimator.onboard.onboard_step`).

State
-----
Nominal state (16 values, :data:`N_STATE`), as EKF2 orders it: quaternion ``q`` (w, x, y, z;
FRD body to NED), velocity ``v`` NED [m/s], position ``p`` NED [m], gyro bias ``b_g`` body
[rad/s], accelerometer bias ``b_a`` body [m/s^2]. A measured rate is ``w_m = w + b_g + noise``,
a measured specific force ``f_m = f + b_a + noise``.

Error state (15, :data:`N_ERR`): ``[dtheta, dv, dp, db_g, db_a]``. The attitude error is a
rotation vector in NED, ``R = exp([dtheta]x) R_hat`` (EKF2's convention: corrections are
applied as ``q <- dq(dtheta) * q``).

Prediction
----------
Per period ``dt`` (EKF2_PREDICT_US) with the period's mean rate and specific force:
``dang = (w_m - b_g) dt``, ``dvel = (f_m - b_a) dt``; ``q <- q * dq(dang)``; ``v <- v + R_mid dvel
+ g dt``; ``p <- p + (v_old + v_new) dt / 2`` (trapezoidal, as EKF2). ``R_mid`` is the rotation at
the middle of the period: the simulator's specific force is the plain mean over the period in
body axes, which the mid-period attitude rotates best (PX4's IMU down-sampler instead rotates
the accumulated delta velocity into the body frame at the end of the interval, so EKF2 uses the
end attitude).

Error dynamics ``d(dx)/dt = A dx + noise``, with ``a = R_mid (f_m - b_a)`` the specific force in
NED::

    d(dtheta)/dt = -R db_g               - R n_g
    d(dv)/dt     = -[a]x dtheta - R db_a - R n_a
    d(dp)/dt     = dv
    d(db_g)/dt   = n_bg,   d(db_a)/dt = n_ba

``F = I + A dt`` is block-sparse: identity plus the five 3x3 blocks ``-R dt`` (twice), ``-[a]x dt``
and ``I dt``. ``P <- F P F^T + Q`` is evaluated as ``F (F P)^T`` with those blocks only (about
800 multiply-adds instead of 6,750 for dense products). ``Q`` is diagonal, as in EKF2:
``(gyro_noise dt)^2`` on the attitude error (isotropic, so ``R Q R^T = Q``; EKF2_GYR_NOISE),
``(acc_noise dt)^2`` on velocity (EKF2_ACC_NOISE), ``(gyro_bias_noise dt)^2`` and
``(acc_bias_noise dt)^2`` on the biases (EKF2_GYR_B_NOISE, EKF2_ACC_B_NOISE).

Tilt is observed only through the specific-force coupling ``-[a]x dtheta``: a tilt error turns
gravity into a velocity error, which GPS velocity (and position) fusion sees, and the
covariance carries the correction back to the attitude and the gyro bias. There is no
accelerometer-as-gravity correction.

Fusion
------
Scalar, sequential, each a rank-one update ``P <- P - (P h)(P h)^T / s`` with
``s = h^T P h + r``, followed by the error-state reset (the error is added to the nominal state
and set to zero; like EKF2, the reset's covariance Jacobian is taken as identity). Observations:
magnetic heading (321 yaw, EKF2_HEAD_NOISE), barometric height on the down position
(EKF2_BARO_NOISE; the height reference), and, when a GPS sample arrives, GPS position north
and east (EKF2_GPS_P_NOISE) and GPS velocity north, east, down (EKF2_GPS_V_NOISE). Biases are
clamped to EKF2_ABL_LIM and EKF2_GYR_B_LIM after each update.

Delayed horizon
---------------
The filter runs ``D = gps_delay_steps`` periods (EKF2_GPS_DELAY) behind the present: the IMU,
barometer and heading samples wait in ring buffers of length ``D + 1`` and are used when the
horizon reaches them, so a GPS sample that arrives now, taken D periods ago, meets the state of
the time it was taken. Until D samples are buffered the horizon waits.

Output predictor
----------------
The present-time state (quaternion, velocity, position) is propagated every period with the
newest IMU sample and the horizon's bias estimates, and kept in a ring buffer aligned with the
IMU buffer. After each horizon update it is pulled towards the horizon state as EKF2's
``OutputPredictor`` does, from the buffered output of the horizon's time: the attitude by a
delta-angle correction ``0.5 dt / (max(D, 1) dt)`` times the angle error, added to every later
propagation; velocity and position by PI corrections with gains ``dt / EKF2_TAU_VEL`` and
``dt / EKF2_TAU_POS`` (integral gain a tenth of their square), applied to the whole buffer. With
no corrections the output equals the horizon state propagated through the buffered samples.

Conventions: NED, FRD body, quaternion (w, x, y, z) body to NED, SI units. Compiled with numba
(plain Python with FLIGHTLAB_NO_JIT=1). See docs/ekf2.md.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from flightlab.estimator.attitude import yaw_of
from flightlab.estimator.kalman import P_BIAS, P_POS, P_VEL
from flightlab.estimator.params import EstimatorParams
from flightlab.jit import jit, jit_inline
from flightlab.rotations import quat_mul, rotation_vector_quat
from flightlab.vehicle import GRAVITY

N_STATE = 16
"""Length of the nominal state."""
S_QUAT, S_VEL, S_POS, S_GYRO_BIAS, S_ACC_BIAS = 0, 4, 7, 10, 13
"""Offsets in the nominal state: quaternion (4), velocity (3), position (3), gyro bias (3),
accelerometer bias (3)."""

N_ERR = 15
"""Length of the error state."""
E_ATT, E_VEL, E_POS, E_GYRO_BIAS, E_ACC_BIAS = 0, 3, 6, 9, 12
"""Offsets in the error state (and the rows of ``P``)."""

N_OUT = 10
"""Length of an output-predictor record: quaternion, velocity, position (the nominal state's layout)."""

INNOV_GPS_POS, INNOV_GPS_VEL, INNOV_BARO = 0, 2, 5
"""First rows of :attr:`Ekf2Memory.innovations`: GPS position N, E; GPS velocity N, E, D; baro."""

HEADING_MIN_LEVEL = 1e-6
"""The 321 yaw is not fused when the body x axis' horizontal projection squared is below this
(pitch within 0.06 deg of +-90 deg, where the yaw is undefined)."""

_VAR_MAX_ATT, _VAR_MAX_GYRO_BIAS = 1.0, 1.0
_VAR_MIN_KINEMATIC, _VAR_MAX_KINEMATIC = 1e-6, 1e6
_VAR_MAX_ACC_BIAS = (0.1 * GRAVITY) ** 2
"""Variance limits of the covariance diagonal (EKF2's fixCovarianceErrors: attitude and gyro bias
at most 1, velocity and position in [1e-6, 1e6], accelerometer bias at most (0.1 g)^2)."""


class Ekf2Memory(NamedTuple):
    """Everything the joint filter carries from one period to the next.

    The fields ``q``, ``out``, ``gyro_bias``, ``innovations`` and ``step`` mean what they mean in
    :class:`~flightlab.estimator.onboard.EstimatorMemory`, so that
    :func:`~flightlab.estimator.onboard.estimate_as_paper_state` reads either.

    Attributes
    ----------
    state : ndarray (16,)
        Nominal state at the fusion horizon: quaternion, velocity NED [m/s], position NED [m],
        gyro bias body [rad/s], accelerometer bias body [m/s^2] (offsets ``S_*``).
    P : ndarray (15, 15)
        Error-state covariance at the fusion horizon (offsets ``E_*``; attitude [rad^2],
        velocity [m^2/s^2], position [m^2], gyro bias [rad^2/s^2], accelerometer bias [m^2/s^4]).
    imu : ndarray (D + 1, 6)
        Ring buffer of IMU samples, one per period: mean body rate [rad/s], mean specific force
        [m/s^2].
    baro : ndarray (D + 1,)
        Ring buffer of barometric down positions [m].
    heading : ndarray (D + 1,)
        Ring buffer of magnetic headings [rad].
    output : ndarray (D + 1, 10)
        Ring buffer of present-time states (quaternion, velocity, position), aligned with ``imu``.
    now : ndarray (10,)
        The present-time state: quaternion, velocity NED [m/s], position NED [m].
    correction : ndarray (9,)
        Output-predictor memory: delta-angle correction per period [rad], velocity error integral
        [m/s], position error integral [m].
    q : ndarray (4,)
        Present-time attitude (w, x, y, z), FRD body to NED.
    out : ndarray (3, 3)
        Present-time estimate per NED axis (rows), columns position [m], velocity [m/s] and
        accelerometer bias along that axis [m/s^2] (``kalman.P_POS``, ``P_VEL``, ``P_BIAS``).
    gyro_bias : ndarray (3,)
        Gyro bias estimate [rad/s].
    innovations : ndarray (6, 2)
        Last innovation (measurement minus prediction) and its variance, by row: GPS position N,
        E [m]; GPS velocity N, E, D [m/s]; baro (down) [m].
    step : ndarray (1,) int64
        Periods done.
    work : ndarray (15, 15)
        Scratch for the covariance prediction.
    gain : ndarray (15,)
        Scratch for a fusion: ``P h``.
    """

    state: np.ndarray
    P: np.ndarray
    imu: np.ndarray
    baro: np.ndarray
    heading: np.ndarray
    output: np.ndarray
    now: np.ndarray
    correction: np.ndarray
    q: np.ndarray
    out: np.ndarray
    gyro_bias: np.ndarray
    innovations: np.ndarray
    step: np.ndarray
    work: np.ndarray
    gain: np.ndarray


def ekf2_initial_memory(params: EstimatorParams, position_ned: Sequence[float],
                        velocity_ned: Sequence[float] = (0.0, 0.0, 0.0),
                        q: Sequence[float] = (1.0, 0.0, 0.0, 0.0)) -> Ekf2Memory:
    """Memory at start-up: state at the given position, velocity and attitude, zero biases,
    EKF2's initial uncertainties.

    Parameters
    ----------
    params : EstimatorParams
    position_ned : sequence of 3 floats
        NED position [m].
    velocity_ned : sequence of 3 floats
        NED velocity [m/s].
    q : sequence of 4 floats
        Attitude (w, x, y, z), FRD body to NED; normalised here.

    Returns
    -------
    Ekf2Memory
        Initial 1-sigma (EKF2's initialiseCovariance): tilt ``angle_err_init``
        (EKF2_ANGERR_INIT), heading ``head_noise`` (EKF2_HEAD_NOISE, as after EKF2's heading
        alignment), velocity ``gps_vel_noise`` (1.5 times that down), position
        ``gps_pos_noise`` (``baro_noise`` down, the height reference), gyro bias
        ``gyro_bias_init`` (EKF2_GBIAS_INIT), accelerometer bias ``acc_bias_init``
        (EKF2_ABIAS_INIT); no correlations.
    """
    quat = np.array(q, dtype=np.float64)
    quat /= np.linalg.norm(quat)
    state = np.zeros(N_STATE)
    state[S_QUAT:S_QUAT + 4] = quat
    state[S_VEL:S_VEL + 3] = velocity_ned
    state[S_POS:S_POS + 3] = position_ned
    variances = np.empty(N_ERR)
    variances[E_ATT:E_ATT + 3] = (params.angle_err_init ** 2, params.angle_err_init ** 2, params.head_noise ** 2)
    variances[E_VEL:E_VEL + 3] = (params.gps_vel_noise ** 2, params.gps_vel_noise ** 2,
                                  (1.5 * params.gps_vel_noise) ** 2)
    variances[E_POS:E_POS + 3] = (params.gps_pos_noise ** 2, params.gps_pos_noise ** 2, params.baro_noise ** 2)
    variances[E_GYRO_BIAS:E_GYRO_BIAS + 3] = params.gyro_bias_init ** 2
    variances[E_ACC_BIAS:E_ACC_BIAS + 3] = params.acc_bias_init ** 2
    ring = params.gps_delay_steps + 1
    yaw = yaw_of(quat)
    out = np.zeros((3, 3))
    out[:, P_POS] = position_ned
    out[:, P_VEL] = velocity_ned
    return Ekf2Memory(state=state, P=np.diag(variances), imu=np.zeros((ring, 6)),
                      baro=np.full(ring, float(position_ned[2])), heading=np.full(ring, yaw),
                      output=np.tile(state[:N_OUT], (ring, 1)), now=state[:N_OUT].copy(),
                      correction=np.zeros(9), q=quat.copy(), out=out, gyro_bias=np.zeros(3),
                      innovations=np.zeros((6, 2)), step=np.zeros(1, dtype=np.int64),
                      work=np.zeros((N_ERR, N_ERR)), gain=np.zeros(N_ERR))


@jit
def _integrate(x, dax, day, daz, dvx, dvy, dvz, dt):
    """Propagate ``x[0:10]`` (quaternion, velocity, position, in place) by one period.

    ``da*`` is the body delta angle [rad], ``dv*`` the body delta velocity (specific force times
    ``dt``) [m/s]. Returns the mid-period rotation matrix, row by row (9 floats), that rotated
    the delta velocity.
    """
    w, i, j, k = x[0], x[1], x[2], x[3]
    cw, cx, cy, cz = rotation_vector_quat(dax, day, daz)
    nw, nx, ny, nz = quat_mul(w, i, j, k, cw, cx, cy, cz)
    norm = math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
    nw, nx, ny, nz = nw / norm, nx / norm, ny / norm, nz / norm
    # the normalised sum of two unit quaternions is their geodesic midpoint
    mw, mx, my, mz = w + nw, i + nx, j + ny, k + nz
    norm = math.sqrt(mw * mw + mx * mx + my * my + mz * mz)
    mw, mx, my, mz = mw / norm, mx / norm, my / norm, mz / norm
    r00 = 1.0 - 2.0 * (my * my + mz * mz)
    r01 = 2.0 * (mx * my - mw * mz)
    r02 = 2.0 * (mx * mz + mw * my)
    r10 = 2.0 * (mx * my + mw * mz)
    r11 = 1.0 - 2.0 * (mx * mx + mz * mz)
    r12 = 2.0 * (my * mz - mw * mx)
    r20 = 2.0 * (mx * mz - mw * my)
    r21 = 2.0 * (my * mz + mw * mx)
    r22 = 1.0 - 2.0 * (mx * mx + my * my)
    v0, v1, v2 = x[4], x[5], x[6]
    x[4] = v0 + r00 * dvx + r01 * dvy + r02 * dvz
    x[5] = v1 + r10 * dvx + r11 * dvy + r12 * dvz
    x[6] = v2 + r20 * dvx + r21 * dvy + r22 * dvz + GRAVITY * dt
    x[7] += 0.5 * (v0 + x[4]) * dt
    x[8] += 0.5 * (v1 + x[5]) * dt
    x[9] += 0.5 * (v2 + x[6]) * dt
    x[0], x[1], x[2], x[3] = nw, nx, ny, nz
    return r00, r01, r02, r10, r11, r12, r20, r21, r22


@jit
def _f_times(src, dst, r00, r01, r02, r10, r11, r12, r20, r21, r22, a0, a1, a2, dt):
    """``dst = (F src)^T`` for ``F = I + A dt`` (module docstring), using its blocks only."""
    for c in range(N_ERR):
        t0, t1, t2 = src[0, c], src[1, c], src[2, c]
        v0, v1, v2 = src[3, c], src[4, c], src[5, c]
        g0, g1, g2 = src[9, c], src[10, c], src[11, c]
        b0, b1, b2 = src[12, c], src[13, c], src[14, c]
        dst[c, 0] = t0 - dt * (r00 * g0 + r01 * g1 + r02 * g2)
        dst[c, 1] = t1 - dt * (r10 * g0 + r11 * g1 + r12 * g2)
        dst[c, 2] = t2 - dt * (r20 * g0 + r21 * g1 + r22 * g2)
        # -[a]x = [[0, a2, -a1], [-a2, 0, a0], [a1, -a0, 0]]
        dst[c, 3] = v0 + dt * (a2 * t1 - a1 * t2 - (r00 * b0 + r01 * b1 + r02 * b2))
        dst[c, 4] = v1 + dt * (a0 * t2 - a2 * t0 - (r10 * b0 + r11 * b1 + r12 * b2))
        dst[c, 5] = v2 + dt * (a1 * t0 - a0 * t1 - (r20 * b0 + r21 * b1 + r22 * b2))
        dst[c, 6] = src[6, c] + dt * v0
        dst[c, 7] = src[7, c] + dt * v1
        dst[c, 8] = src[8, c] + dt * v2
        dst[c, 9], dst[c, 10], dst[c, 11] = g0, g1, g2
        dst[c, 12], dst[c, 13], dst[c, 14] = b0, b1, b2


@jit_inline
def _predict(mem, prm, h):
    """Predict the horizon state and covariance with the buffered IMU sample ``h``."""
    dt = prm.dt
    x, imu, P, W = mem.state, mem.imu, mem.P, mem.work
    dvx = (imu[h, 3] - x[S_ACC_BIAS]) * dt
    dvy = (imu[h, 4] - x[S_ACC_BIAS + 1]) * dt
    dvz = (imu[h, 5] - x[S_ACC_BIAS + 2]) * dt
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = _integrate(
        x, (imu[h, 0] - x[S_GYRO_BIAS]) * dt, (imu[h, 1] - x[S_GYRO_BIAS + 1]) * dt,
        (imu[h, 2] - x[S_GYRO_BIAS + 2]) * dt, dvx, dvy, dvz, dt)
    a0 = (r00 * dvx + r01 * dvy + r02 * dvz) / dt
    a1 = (r10 * dvx + r11 * dvy + r12 * dvz) / dt
    a2 = (r20 * dvx + r21 * dvy + r22 * dvz) / dt
    _f_times(P, W, r00, r01, r02, r10, r11, r12, r20, r21, r22, a0, a1, a2, dt)
    _f_times(W, P, r00, r01, r02, r10, r11, r12, r20, r21, r22, a0, a1, a2, dt)
    for i in range(N_ERR):
        for j in range(i + 1, N_ERR):
            m = 0.5 * (P[i, j] + P[j, i])
            P[i, j] = m
            P[j, i] = m
    q_att = (prm.gyro_noise * dt) ** 2
    q_vel = (prm.acc_noise * dt) ** 2
    q_gyro_bias = (prm.gyro_bias_noise * dt) ** 2
    q_acc_bias = (prm.acc_bias_noise * dt) ** 2
    for i in range(3):
        e = E_ATT + i
        P[e, e] = min(P[e, e] + q_att, _VAR_MAX_ATT)
        e = E_VEL + i
        P[e, e] = min(max(P[e, e] + q_vel, _VAR_MIN_KINEMATIC), _VAR_MAX_KINEMATIC)
        e = E_POS + i
        P[e, e] = min(max(P[e, e], _VAR_MIN_KINEMATIC), _VAR_MAX_KINEMATIC)
        e = E_GYRO_BIAS + i
        P[e, e] = min(P[e, e] + q_gyro_bias, _VAR_MAX_GYRO_BIAS)
        e = E_ACC_BIAS + i
        P[e, e] = min(P[e, e] + q_acc_bias, _VAR_MAX_ACC_BIAS)


@jit
def _fuse(mem, prm, s, innovation):
    """The update of a scalar observation with ``P h`` in ``mem.gain`` and innovation variance
    ``s``: rank-one covariance update, then the error-state reset into the nominal state."""
    P, g, x = mem.P, mem.gain, mem.state
    inv = 1.0 / s
    for i in range(N_ERR):
        for j in range(N_ERR):
            P[i, j] -= g[i] * g[j] * inv
    scale = innovation * inv
    dw, dx, dy, dz = rotation_vector_quat(g[0] * scale, g[1] * scale, g[2] * scale)
    w, qx, qy, qz = quat_mul(dw, dx, dy, dz, x[0], x[1], x[2], x[3])
    norm = math.sqrt(w * w + qx * qx + qy * qy + qz * qz)
    x[0], x[1], x[2], x[3] = w / norm, qx / norm, qy / norm, qz / norm
    gyro_limit, acc_limit = prm.gyro_bias_limit, prm.acc_bias_limit
    for i in range(3):
        x[S_VEL + i] += g[E_VEL + i] * scale
        x[S_POS + i] += g[E_POS + i] * scale
        x[S_GYRO_BIAS + i] = min(max(x[S_GYRO_BIAS + i] + g[E_GYRO_BIAS + i] * scale, -gyro_limit), gyro_limit)
        x[S_ACC_BIAS + i] = min(max(x[S_ACC_BIAS + i] + g[E_ACC_BIAS + i] * scale, -acc_limit), acc_limit)


@jit_inline
def _fuse_direct(mem, prm, e, z, r_var):
    """Fuse ``z``, a direct observation of the velocity or position component with error index
    ``e``, noise variance ``r_var``. Returns the innovation and its variance."""
    P, g = mem.P, mem.gain
    for i in range(N_ERR):
        g[i] = P[i, e]
    s = P[e, e] + r_var
    nu = z - mem.state[e + 1]   # velocity and position: nominal index = error index + 1
    _fuse(mem, prm, s, nu)
    return nu, s


@jit_inline
def _fuse_heading(mem, prm, psi):
    """Fuse a magnetic heading ``psi`` [rad] as the 321 yaw (EKF2's heading fusion)."""
    x, P, g = mem.state, mem.P, mem.gain
    w, i, j, k = x[0], x[1], x[2], x[3]
    r00 = 1.0 - 2.0 * (j * j + k * k)
    r10 = 2.0 * (i * j + w * k)
    r20 = 2.0 * (i * k - w * j)
    level = r00 * r00 + r10 * r10
    if level < HEADING_MIN_LEVEL:
        return
    # d yaw / d dtheta for a NED rotation error acting on the body x axis (r00, r10, r20)
    h0 = -r20 * r00 / level
    h1 = -r20 * r10 / level
    for n in range(N_ERR):
        g[n] = P[n, 0] * h0 + P[n, 1] * h1 + P[n, 2]
    s = h0 * g[0] + h1 * g[1] + g[2] + prm.head_noise * prm.head_noise
    nu = psi - math.atan2(r10, r00)
    nu = math.atan2(math.sin(nu), math.cos(nu))
    _fuse(mem, prm, s, nu)


@jit_inline
def _correct_output(mem, prm, h, slot, delay):
    """Pull the output predictor towards the horizon state (EKF2's correctOutputStates): ``h`` is
    the buffer slot of the horizon's time, ``slot`` the newest."""
    dt = prm.dt
    x, o, now, c = mem.state, mem.output, mem.now, mem.correction
    # body-frame rotation from the horizon state to the output of the same time
    ew, ex, ey, ez = quat_mul(x[0], -x[1], -x[2], -x[3], o[h, 0], o[h, 1], o[h, 2], o[h, 3])
    norm = math.sqrt(ew * ew + ex * ex + ey * ey + ez * ez)
    att_gain = 0.5 * dt / max(delay * dt, dt)
    scalar = (-2.0 if ew >= 0.0 else 2.0) * att_gain / norm
    c[0], c[1], c[2] = scalar * ex, scalar * ey, scalar * ez
    vel_gain = dt / min(max(prm.tau_vel, dt), 10.0)
    pos_gain = dt / min(max(prm.tau_pos, dt), 10.0)
    ring = o.shape[0]
    for i in range(3):
        vel_err = x[S_VEL + i] - o[h, 4 + i]
        pos_err = x[S_POS + i] - o[h, 7 + i]
        c[3 + i] += vel_err
        c[6 + i] += pos_err
        vel_corr = vel_err * vel_gain + c[3 + i] * vel_gain * vel_gain * 0.1
        pos_corr = pos_err * pos_gain + c[6 + i] * pos_gain * pos_gain * 0.1
        for r in range(ring):
            o[r, 4 + i] += vel_corr
            o[r, 7 + i] += pos_corr
        now[4 + i] = o[slot, 4 + i]
        now[7 + i] = o[slot, 7 + i]


@jit
def ekf2_step(mem, prm, rate_meas, f_body, psi_meas, baro_down, gps_new, gps_pos, gps_vel):
    """Advance the joint filter by one period (``prm.dt``) and update ``mem.q``, ``mem.out``,
    ``mem.gyro_bias`` and ``mem.innovations``.

    Parameters
    ----------
    mem : Ekf2Memory
        Modified in place.
    prm : EstimatorParams
    rate_meas, f_body : ndarray (3,)
        Mean gyro rate [rad/s] and specific force [m/s^2] over the period just ended, FRD body.
    psi_meas : float
        Magnetometer heading [rad] (321 yaw).
    baro_down : float
        Barometric height as a down position [m].
    gps_new : bool
        A GPS sample arrived this period (taken ``gps_delay_steps`` periods ago).
    gps_pos, gps_vel : ndarray (3,)
        That sample: NED position [m] and velocity [m/s] (its down position is not fused: the
        barometer is the height reference).
    """
    dt = prm.dt
    k = mem.step[0]
    delay = prm.gps_delay_steps
    ring = delay + 1
    slot = k % ring
    x, now, c = mem.state, mem.now, mem.correction
    for i in range(3):
        mem.imu[slot, i] = rate_meas[i]
        mem.imu[slot, 3 + i] = f_body[i]
    mem.baro[slot] = baro_down
    mem.heading[slot] = psi_meas
    # output predictor: the present time, with the newest sample and the horizon's biases
    _integrate(now, (rate_meas[0] - x[S_GYRO_BIAS]) * dt + c[0], (rate_meas[1] - x[S_GYRO_BIAS + 1]) * dt + c[1],
               (rate_meas[2] - x[S_GYRO_BIAS + 2]) * dt + c[2], (f_body[0] - x[S_ACC_BIAS]) * dt,
               (f_body[1] - x[S_ACC_BIAS + 1]) * dt, (f_body[2] - x[S_ACC_BIAS + 2]) * dt, dt)
    for i in range(N_OUT):
        mem.output[slot, i] = now[i]
    if k >= delay:
        h = (k - delay) % ring
        _predict(mem, prm, h)
        _fuse_heading(mem, prm, mem.heading[h])
        nu, s = _fuse_direct(mem, prm, E_POS + 2, mem.baro[h], prm.baro_noise * prm.baro_noise)
        mem.innovations[INNOV_BARO, 0], mem.innovations[INNOV_BARO, 1] = nu, s
        if gps_new:
            r_pos = prm.gps_pos_noise * prm.gps_pos_noise
            r_vel = prm.gps_vel_noise * prm.gps_vel_noise
            for axis in range(2):
                nu, s = _fuse_direct(mem, prm, E_POS + axis, gps_pos[axis], r_pos)
                mem.innovations[INNOV_GPS_POS + axis, 0], mem.innovations[INNOV_GPS_POS + axis, 1] = nu, s
            for axis in range(3):
                nu, s = _fuse_direct(mem, prm, E_VEL + axis, gps_vel[axis], r_vel)
                mem.innovations[INNOV_GPS_VEL + axis, 0], mem.innovations[INNOV_GPS_VEL + axis, 1] = nu, s
        _correct_output(mem, prm, h, slot, delay)
    qw, qx, qy, qz = now[0], now[1], now[2], now[3]
    bx, by, bz = x[S_ACC_BIAS], x[S_ACC_BIAS + 1], x[S_ACC_BIAS + 2]
    # the accelerometer bias along NED (the split filters' bias column): R(q) b_a
    mem.out[0, P_BIAS] = ((1 - 2 * (qy * qy + qz * qz)) * bx + 2 * (qx * qy - qw * qz) * by
                          + 2 * (qx * qz + qw * qy) * bz)
    mem.out[1, P_BIAS] = (2 * (qx * qy + qw * qz) * bx + (1 - 2 * (qx * qx + qz * qz)) * by
                          + 2 * (qy * qz - qw * qx) * bz)
    mem.out[2, P_BIAS] = (2 * (qx * qz - qw * qy) * bx + 2 * (qy * qz + qw * qx) * by
                          + (1 - 2 * (qx * qx + qy * qy)) * bz)
    for a in range(3):
        mem.q[a] = now[a]
        mem.out[a, P_POS] = now[7 + a]
        mem.out[a, P_VEL] = now[4 + a]
        mem.gyro_bias[a] = x[S_GYRO_BIAS + a]
    mem.q[3] = now[3]
    mem.step[0] = k + 1
