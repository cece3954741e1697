"""PX4's multicopter attitude controller (lib/mc_att_control AttitudeControl; v1.11-v1.16).

The desired attitude q_d is split into a reduced attitude that only tilts the thrust axis onto
the desired one and a yaw rotation about it; the yaw part is scaled by the yaw weight w
(MC_YAW_WEIGHT). With the error quaternion q_e = q^-1 q_mix, the rates setpoint is
``2 * imag(canonical(q_e)) * (P_roll, P_pitch, P_yaw / w)`` plus the yaw rate feed-forward about
the world z axis, each axis clamped to MC_*RATE_MAX. Firmware before MC_YAW_WEIGHT (v1.8-v1.10,
mc_att_control_main.cpp) took w = clamp(P_yaw / mean(P_roll, P_pitch), 0, 1) and the yaw gain
mean(P_roll, P_pitch), which is the same law.

Quaternions are (w, x, y, z), body FRD to world NED, as PX4 logs them.
"""
from __future__ import annotations

import numpy as np


def multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of (n, 4) quaternions."""
    w1, x1, y1, z1 = a.T
    w2, x2, y2, z2 = b.T
    return np.column_stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def inverse(q: np.ndarray) -> np.ndarray:
    """Inverse of (n, 4) quaternions."""
    return q * np.array([1.0, -1.0, -1.0, -1.0]) / np.sum(q * q, axis=1, keepdims=True)


def canonical(q: np.ndarray) -> np.ndarray:
    """The quaternion of each antipodal pair whose first non-zero component is positive."""
    sign = np.where(q[:, 0] != 0, np.sign(q[:, 0]), np.where(q[:, 1] != 0, np.sign(q[:, 1]),
                    np.where(q[:, 2] != 0, np.sign(q[:, 2]), np.sign(q[:, 3]) + (q[:, 3] == 0))))
    return q * sign[:, None]


def dcm_z(q: np.ndarray) -> np.ndarray:
    """Third column of the rotation matrix: the body z axis in the world frame, (n, 3)."""
    w, x, y, z = q.T
    return np.column_stack([2 * (w * y + x * z), 2 * (y * z - w * x), w * w - x * x - y * y + z * z])


def between(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Shortest rotation from vectors ``src`` to ``dst`` (n, 3) as quaternions (half-way solution;
    for opposite vectors a rotation about an axis normal to ``src``)."""
    cross = np.cross(src, dst)
    dot = np.sum(src * dst, axis=1)
    w = dot + np.sqrt(np.sum(src * src, axis=1) * np.sum(dst * dst, axis=1))
    opposite = (np.linalg.norm(cross, axis=1) < 1e-5) & (dot < 0)
    if opposite.any():
        a = np.abs(src[opposite])
        axis = np.zeros_like(a)
        pick = np.where(a[:, 0] < a[:, 1], np.where(a[:, 0] < a[:, 2], 0, 2), np.where(a[:, 1] < a[:, 2], 1, 2))
        axis[np.arange(len(a)), pick] = 1.0
        cross[opposite] = np.cross(src[opposite], axis)
        w[opposite] = 0.0
    q = np.column_stack([w, cross])
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def rates_setpoint(q: np.ndarray, q_d: np.ndarray, yawspeed_sp: np.ndarray, gains: np.ndarray, yaw_weight: np.ndarray,
                   rate_max: np.ndarray) -> np.ndarray:
    """Body rates setpoint [rad/s], (n, 3).

    Parameters
    ----------
    q, q_d : ndarray
        (n, 4) attitude and attitude setpoint.
    yawspeed_sp : ndarray
        (n,) yaw rate feed-forward about the world z axis [rad/s]; NaN for none.
    gains : ndarray
        (n, 3) MC_ROLL_P, MC_PITCH_P, MC_YAW_P [1/s].
    yaw_weight : ndarray
        (n,) yaw weight, clamped to [0, 1].
    rate_max : ndarray
        (n, 3) rate limits [rad/s].
    """
    w = np.clip(yaw_weight, 0.0, 1.0)
    k = gains.astype(np.float64).copy()
    k[:, 2] = np.where(w > 1e-4, k[:, 2] / np.where(w > 1e-4, w, 1.0), k[:, 2])
    reduced = between(dcm_z(q), dcm_z(q_d))
    corner = (np.abs(reduced[:, 1]) > 1 - 1e-5) | (np.abs(reduced[:, 2]) > 1 - 1e-5)
    reduced = np.where(corner[:, None], q_d, multiply(reduced, q))
    mix = canonical(multiply(inverse(reduced), q_d))
    c0, c3 = np.clip(mix[:, 0], -1.0, 1.0), np.clip(mix[:, 3], -1.0, 1.0)
    yaw_part = np.column_stack([np.cos(w * np.arccos(c0)), np.zeros(len(q)), np.zeros(len(q)),
                                np.sin(w * np.arcsin(c3))])
    target = multiply(reduced, yaw_part)
    error = 2.0 * canonical(multiply(inverse(q), target))[:, 1:]
    rates = error * k
    world_z_in_body = dcm_z(inverse(q))
    rates = rates + np.where(np.isfinite(yawspeed_sp), yawspeed_sp, 0.0)[:, None] * world_z_in_body
    return np.clip(rates, -rate_max, rate_max)


def legacy_yaw_weight(gains: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Yaw weight and gains of firmware without MC_YAW_WEIGHT (v1.8-v1.10): w = P_yaw / mean(P_roll,
    P_pitch) clamped to [0, 1], and the gains as :func:`rates_setpoint` takes them (yaw gain w * mean)."""
    mean = 0.5 * (gains[:, 0] + gains[:, 1])
    w = np.clip(gains[:, 2] / np.where(mean > 0, mean, 1.0), 0.0, 1.0)
    out = gains.astype(np.float64).copy()
    out[:, 2] = w * mean
    return w, out
