"""Mahony complementary attitude filter, as PX4's attitude_estimator_q runs it.

The quaternion ``q`` (w, x, y, z; FRD body to NED) is propagated with the gyro, minus the
estimated bias ``b``, plus a correction rate built from two vector observations in the body frame:

- down: measured ``d_m = -f / |f|`` from the accelerometer's specific force ``f``, estimated
  ``d_e = R(q)^T [0, 0, 1]``; correction ``w_acc (d_m x d_e)``;
- heading: the magnetometer's yaw ``psi_m``; correction ``w_mag wrap(psi_m - psi) d_e``
  (a rotation about the down axis).

The bias integrates the correction, ``b <- b - w_gyro_bias corr dt``, clamped to
``gyro_bias_max``, while the vehicle turns slower than 10 deg/s (as attitude_estimator_q does).
A sustained horizontal acceleration reads as tilt: the filter has no velocity aiding.
"""
from __future__ import annotations

import math

from flightlab.jit import jit_inline
from flightlab.rotations import quat_mul, rotation_vector_quat

SPIN_RATE_BIAS_LIMIT = 0.175
"""Above this body rate [rad/s] the gyro bias is not learnt (attitude_estimator_q)."""


@jit_inline
def down_in_body(q):
    """The NED down axis in body coordinates, R(q)^T [0, 0, 1]."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return 2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)


@jit_inline
def yaw_of(q):
    """ZYX yaw of ``q`` [rad]."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


@jit_inline
def mahony_update(q, b, rate_meas, f_body, psi_meas, dt, w_acc, w_mag, w_bias, bias_max):
    """One filter step of ``dt`` [s]; ``q`` (4,) and ``b`` (3,) are updated in place.

    Parameters
    ----------
    rate_meas : array (3,)
        Mean measured body rate over the step [rad/s].
    f_body : array (3,)
        Mean measured specific force over the step [m/s^2].
    psi_meas : float
        Measured heading [rad].
    """
    de0, de1, de2 = down_in_body(q)
    c0 = c1 = c2 = 0.0
    norm_f = math.sqrt(f_body[0] ** 2 + f_body[1] ** 2 + f_body[2] ** 2)
    if norm_f > 1e-3:
        dm0, dm1, dm2 = -f_body[0] / norm_f, -f_body[1] / norm_f, -f_body[2] / norm_f
        c0 = w_acc * (dm1 * de2 - dm2 * de1)
        c1 = w_acc * (dm2 * de0 - dm0 * de2)
        c2 = w_acc * (dm0 * de1 - dm1 * de0)
    e_psi = psi_meas - yaw_of(q)
    e_psi = math.atan2(math.sin(e_psi), math.cos(e_psi))
    c0 += w_mag * e_psi * de0
    c1 += w_mag * e_psi * de1
    c2 += w_mag * e_psi * de2
    spin = math.sqrt(rate_meas[0] ** 2 + rate_meas[1] ** 2 + rate_meas[2] ** 2)
    if spin < SPIN_RATE_BIAS_LIMIT:
        b[0] = min(max(b[0] - w_bias * c0 * dt, -bias_max), bias_max)
        b[1] = min(max(b[1] - w_bias * c1 * dt, -bias_max), bias_max)
        b[2] = min(max(b[2] - w_bias * c2 * dt, -bias_max), bias_max)
    wx = (rate_meas[0] - b[0] + c0) * dt
    wy = (rate_meas[1] - b[1] + c1) * dt
    wz = (rate_meas[2] - b[2] + c2) * dt
    if wx * wx + wy * wy + wz * wz > 1e-24:   # a rotation above 1e-12 rad
        dw, dx, dy, dz = rotation_vector_quat(wx, wy, wz)
        q[0], q[1], q[2], q[3] = quat_mul(q[0], q[1], q[2], q[3], dw, dx, dy, dz)
    norm = math.sqrt(q[0] ** 2 + q[1] ** 2 + q[2] ** 2 + q[3] ** 2)
    for i in range(4):
        q[i] /= norm
