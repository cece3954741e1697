"""Compiled rotation helpers shared by the simulator and the controllers' kernels.

The array versions for analysis (NumPy, not compiled) are in :mod:`flightlab.frames`; these
write into a preallocated array so that compiled loops allocate nothing per step.
"""
from __future__ import annotations

import math

from flightlab.jit import jit, jit_inline


@jit
def euler_to_quat(roll, pitch, yaw, q):
    """Quaternion (w, x, y, z) of ZYX Euler angles [rad], written into ``q``."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    q[0] = cr * cp * cy + sr * sp * sy
    q[1] = sr * cp * cy - cr * sp * sy
    q[2] = cr * sp * cy + sr * cp * sy
    q[3] = cr * cp * sy - sr * sp * cy


@jit_inline
def quat_mul(aw, ax, ay, az, bw, bx, by, bz):
    """Hamilton product a * b of quaternions (w, x, y, z), as a tuple."""
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)


@jit_inline
def rotation_vector_quat(x, y, z):
    """The unit quaternion (w, x, y, z) of the rotation vector (x, y, z) [rad]; to first order
    below 1e-12 rad."""
    angle = math.sqrt(x * x + y * y + z * z)
    if angle > 1e-12:
        s = math.sin(0.5 * angle) / angle
        return math.cos(0.5 * angle), x * s, y * s, z * s
    return 1.0, 0.5 * x, 0.5 * y, 0.5 * z
