"""Compiled rotation helpers shared by the simulator and the controllers' kernels.

The array versions for analysis (NumPy, not compiled) are in :mod:`flightlab.frames`; these
write into a preallocated array so that compiled loops allocate nothing per step.
"""
from __future__ import annotations

import math

from flightlab.jit import jit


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
