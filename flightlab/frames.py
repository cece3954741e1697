"""Frame conventions: PX4 NED/FRD <-> the paper frame, quaternions <-> Euler angles.

The paper frame is x North, y East, z altitude up (NED with z negated). Angles are
PX4's roll, pitch, yaw (ZYX Euler angles of the FRD body relative to NED), unchanged.
"""
from __future__ import annotations

import numpy as np


def quaternion_to_euler(q0, q1, q2, q3):
    """Hamilton quaternion [w, x, y, z] (FRD body to NED) to ZYX Euler angles.

    Parameters
    ----------
    q0, q1, q2, q3 : array_like
        Quaternion components, scalar first. Need not be exactly normalised.

    Returns
    -------
    roll, pitch, yaw : ndarray
        Euler angles [rad]; pitch in [-pi/2, pi/2], roll and yaw in (-pi, pi].
    """
    w, x, y, z = (np.asarray(c, dtype=np.float64) for c in (q0, q1, q2, q3))
    norm = np.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / norm, x / norm, y / norm, z / norm
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def euler_to_quaternion(roll, pitch, yaw):
    """ZYX Euler angles [rad] to a Hamilton quaternion [w, x, y, z] (FRD body to NED).

    Returns
    -------
    ndarray, shape (..., 4)
        Unit quaternion, scalar first.
    """
    cr, sr = np.cos(np.asarray(roll) / 2), np.sin(np.asarray(roll) / 2)
    cp, sp = np.cos(np.asarray(pitch) / 2), np.sin(np.asarray(pitch) / 2)
    cy, sy = np.cos(np.asarray(yaw) / 2), np.sin(np.asarray(yaw) / 2)
    return np.stack(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ],
        axis=-1,
    )


def quaternion_multiply(a, b):
    """Hamilton product of quaternions [w, x, y, z] (arrays of shape (..., 4))."""
    w1, x1, y1, z1 = np.moveaxis(np.asarray(a, dtype=np.float64), -1, 0)
    w2, x2, y2, z2 = np.moveaxis(np.asarray(b, dtype=np.float64), -1, 0)
    return np.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2], axis=-1)


_ENU_NED_Q = np.array([0.0, np.sqrt(0.5), np.sqrt(0.5), 0.0])   # 180 deg about (1, 1, 0): ENU <-> NED
_FLU_FRD_Q = np.array([0.0, 1.0, 0.0, 0.0])                     # 180 deg about x: FLU <-> FRD


def swap_enu_ned_quaternion(q):
    """Body attitude ENU/FLU (ROS REP 103) <-> NED/FRD (PX4); the map is its own inverse.

    Parameters
    ----------
    q : array_like, shape (..., 4)
        Quaternion [w, x, y, z] of one convention.

    Returns
    -------
    ndarray, shape (..., 4)
        The same attitude in the other convention.
    """
    return quaternion_multiply(quaternion_multiply(_ENU_NED_Q, q), _FLU_FRD_Q)


def wrap_angle(angle):
    """Wrap angles [rad] into [-pi, pi)."""
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi

