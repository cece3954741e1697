"""Kalman filter for position, velocity and accelerometer bias, one filter per NED axis.

Per axis the state is ``[p, v, b]``: position [m], velocity [m/s] and the accelerometer bias
along that axis [m/s^2]. The input is the measured acceleration ``a`` (the accelerometer's
specific force rotated into NED, plus gravity), integrated over one filter step ``dt``::

    p' = p + v dt + (a - b) dt^2 / 2
    v' = v + (a - b) dt
    b' = b

    F = [[1, dt, -dt^2/2], [0, 1, -dt], [0, 0, 1]]
    Q = G G^T acc_noise^2 + diag(0, 0, (acc_bias_noise dt)^2),   G = [dt^2/2, dt, 0]

which is how EKF2 turns its delta-velocity noise (EKF2_ACC_NOISE) and bias process noise
(EKF2_ACC_B_NOISE) into process noise. Observations are scalar and direct (GPS position and
velocity, barometric height on the down axis), fused one at a time.

The three axes are independent: the bias is estimated along NED rather than body axes, which
is exact in level flight and a small-angle approximation otherwise.

Memory layout: ``x`` (3 axes, 3 states), ``P`` (3 axes, 3, 3). Compiled with numba.
"""
from __future__ import annotations

import numpy as np

from flightlab.jit import jit_inline

P_POS, P_VEL, P_BIAS = 0, 1, 2
"""Indices of position, velocity and bias in an axis state."""


def transition(dt: float) -> tuple[np.ndarray, np.ndarray]:
    """F and G of one axis for a step of ``dt`` [s] (for analysis and tests)."""
    f = np.array([[1.0, dt, -0.5 * dt * dt], [0.0, 1.0, -dt], [0.0, 0.0, 1.0]])
    g = np.array([0.5 * dt * dt, dt, 0.0])
    return f, g


def process_noise(dt: float, acc_noise: float, acc_bias_noise: float) -> np.ndarray:
    """Q of one axis for a step of ``dt`` [s] (for analysis and tests)."""
    _, g = transition(dt)
    q = np.outer(g, g) * acc_noise ** 2
    q[2, 2] += (acc_bias_noise * dt) ** 2
    return q


@jit_inline
def predict_axis(x, P, a, dt, acc_var, bias_var):
    """Propagate one axis (``x`` (3,), ``P`` (3, 3), in place) with measured acceleration ``a``.

    ``acc_var`` = acc_noise^2 [m^2/s^4], ``bias_var`` = (acc_bias_noise dt)^2 [m^2/s^4].
    """
    h = 0.5 * dt * dt
    u = a - x[P_BIAS]
    x[P_POS] += x[P_VEL] * dt + u * h
    x[P_VEL] += u * dt
    # P <- F P F^T + Q, written out for F = [[1, dt, -h], [0, 1, -dt], [0, 0, 1]]
    p00, p01, p02 = P[0, 0], P[0, 1], P[0, 2]
    p11, p12, p22 = P[1, 1], P[1, 2], P[2, 2]
    r0 = (p00 + dt * p01 - h * p02, p01 + dt * p11 - h * p12, p02 + dt * p12 - h * p22)
    r1 = (p01 - dt * p02, p11 - dt * p12, p12 - dt * p22)
    r2 = (p02, p12, p22)
    n00 = r0[0] + dt * r0[1] - h * r0[2]
    n01 = r0[1] - dt * r0[2]
    n02 = r0[2]
    n11 = r1[1] - dt * r1[2]
    n12 = r1[2]
    n22 = r2[2]
    P[0, 0] = n00 + h * h * acc_var
    P[0, 1] = P[1, 0] = n01 + h * dt * acc_var
    P[0, 2] = P[2, 0] = n02
    P[1, 1] = n11 + dt * dt * acc_var
    P[1, 2] = P[2, 1] = n12
    P[2, 2] = n22 + bias_var


@jit_inline
def fuse_axis(x, P, index, z, r_var, bias_limit):
    """Fuse a direct observation ``z`` of state ``index`` with variance ``r_var`` (in place).

    Returns
    -------
    innovation : float
        z - x[index] before the update.
    variance : float
        Its predicted variance P[index, index] + r_var.
    """
    nu = z - x[index]
    s = P[index, index] + r_var
    k0, k1, k2 = P[0, index] / s, P[1, index] / s, P[2, index] / s
    x[0] += k0 * nu
    x[1] += k1 * nu
    x[2] += k2 * nu
    if x[P_BIAS] > bias_limit:
        x[P_BIAS] = bias_limit
    elif x[P_BIAS] < -bias_limit:
        x[P_BIAS] = -bias_limit
    # Joseph-free form P <- P - K H P, kept symmetric: H P is row ``index`` of P
    h0, h1, h2 = P[index, 0], P[index, 1], P[index, 2]
    P[0, 0] -= k0 * h0
    P[0, 1] -= k0 * h1
    P[0, 2] -= k0 * h2
    P[1, 1] -= k1 * h1
    P[1, 2] -= k1 * h2
    P[2, 2] -= k2 * h2
    P[1, 0], P[2, 0], P[2, 1] = P[0, 1], P[0, 2], P[1, 2]
    return nu, s


@jit_inline
def propagate_mean(x, a, dt):
    """Propagate one axis's mean ``x`` (in place) with acceleration ``a``: the output predictor."""
    u = a - x[P_BIAS]
    x[P_POS] += x[P_VEL] * dt + 0.5 * u * dt * dt
    x[P_VEL] += u * dt
