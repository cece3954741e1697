"""PX4's control allocation for multirotors (control_allocator, lib/control_allocation; v1.13-v1.16).

The effectiveness matrix maps rotor commands u in [0, 1] to (torque xyz, thrust xyz) in FRD:
rotor i at position p_i with unit axis a_i (CA_ROTORi_AX/AY/AZ, default (0, 0, -1)), thrust
coefficient CT and moment ratio KM adds ``CT * (p_i x a_i) - CT * KM * a_i`` to the torque rows
and ``CT * a_i`` to the thrust rows. Its pseudo-inverse is normalised as PX4 does (roll and pitch
columns by one shared scale, yaw by its largest entry, thrust by its mean absolute entry; entries
below 1e-3 zeroed) and the sequential desaturation of MC_AIRMODE 0/1/2 gives up thrust (only
downwards without airmode), then roll and pitch, and yaw first of all.
"""
from __future__ import annotations

import numpy as np

from flightlab.control.px4.params import Px4Parameters

YAW_HEADROOM = 0.15
"""Share of the actuator range above its maximum that the yaw pass may use before thrust is cut."""

ZERO_ENTRY = 1e-3
"""Entries of the normalised mixing matrix below this are set to zero."""


def rotor_geometry(params: Px4Parameters) -> np.ndarray:
    """(n, 8) rotors from CA_ROTOR_COUNT and CA_ROTORi_*: PX, PY, PZ [m], AX, AY, AZ, CT, KM."""
    count = int(params.get("CA_ROTOR_COUNT"))
    keys = ("PX", "PY", "PZ", "AX", "AY", "AZ", "CT", "KM")
    return np.array([[params.get(f"CA_ROTOR{i}_{k}") for k in keys] for i in range(count)], dtype=np.float64)


def effectiveness(rotors: np.ndarray) -> np.ndarray:
    """(6, n) effectiveness matrix of rotors given as by :func:`rotor_geometry`."""
    pos, axis, ct, km = rotors[:, 0:3], rotors[:, 3:6], rotors[:, 6], rotors[:, 7]
    norm = np.linalg.norm(axis, axis=1, keepdims=True)
    axis = axis / np.where(norm > 0, norm, 1.0)
    thrust = ct[:, None] * axis
    moment = ct[:, None] * np.cross(pos, axis) - (ct * km)[:, None] * axis
    return np.vstack([moment.T, thrust.T])


def mixing_matrix(effect: np.ndarray) -> np.ndarray:
    """(n, 6) normalised pseudo-inverse of an effectiveness matrix (multirotor normalisation)."""
    mix = np.linalg.pinv(effect)
    nonzero_roll = int((np.abs(mix[:, 0]) > ZERO_ENTRY).sum())
    nonzero_pitch = int((np.abs(mix[:, 1]) > ZERO_ENTRY).sum())
    roll = np.sqrt(np.sum(mix[:, 0] ** 2) / (nonzero_roll / 2.0)) if nonzero_roll else 1.0
    pitch = np.sqrt(np.sum(mix[:, 1] ** 2) / (nonzero_pitch / 2.0)) if nonzero_pitch else 1.0
    scale = np.ones(6)
    scale[0] = scale[1] = max(roll, pitch)
    scale[2] = mix[:, 2].max()
    for axis in (2, 1, 0):  # thrust z first: an axis without actuators takes z's scale
        col = np.abs(mix[:, 3 + axis])
        count = int((col > np.finfo(np.float32).eps).sum())
        scale[3 + axis] = col.sum() / count if count else scale[5]
    out = mix.copy()
    if scale[0] > np.finfo(np.float32).eps:
        out[:, 0:2] /= scale[0]
    if scale[2] > np.finfo(np.float32).eps:
        out[:, 2] /= scale[2]
    if scale[3] > np.finfo(np.float32).eps:
        out[:, 3:6] /= scale[3:6]
    out[np.abs(out) < ZERO_ENTRY] = 0.0
    return out


def desaturation_gain(direction: np.ndarray, u: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(m,) gains along ``direction`` (n,) that reduce the saturation of each row of ``u`` (m, n):
    the sum of the smallest and largest gain that brings one saturated actuator to its bound."""
    active = np.abs(direction) >= np.finfo(np.float32).eps
    d = np.where(active, direction, 1.0)
    below = active & (u < lo)
    above = active & (u > hi)
    k = np.where(below, (lo - u) / d, np.where(above, (hi - u) / d, 0.0))
    return np.minimum(k.min(axis=1), 0.0) + np.maximum(k.max(axis=1), 0.0)


def desaturate(u: np.ndarray, direction: np.ndarray, lo: np.ndarray, hi: np.ndarray,
               increase_only: bool = False) -> np.ndarray:
    """PX4's two-pass desaturation of ``u`` (m, n) along ``direction`` (n,)."""
    gain = desaturation_gain(direction, u, lo, hi)
    skip = (gain < 0) if increase_only else np.zeros(len(u), dtype=bool)  # rows left as they are
    u = u + np.where(skip, 0.0, gain)[:, None] * direction
    gain = desaturation_gain(direction, u, lo, hi)
    return u + 0.5 * np.where(skip, 0.0, gain)[:, None] * direction


def allocate(mix: np.ndarray, control: np.ndarray, airmode: int, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Actuator setpoints (m, n) for control vectors (m, 6) [torque xyz, thrust xyz], clipped to [lo, hi].

    Parameters
    ----------
    mix : ndarray
        (n, 6) normalised mixing matrix.
    control : ndarray
        (m, 6) normalised torque and thrust setpoints (FRD).
    airmode : int
        MC_AIRMODE: 0 off, 1 roll and pitch, 2 roll, pitch and yaw.
    lo, hi : ndarray
        (n,) actuator bounds.
    """
    roll, pitch, yaw, thrust_z = mix[:, 0], mix[:, 1], mix[:, 2], mix[:, 5]
    if airmode == 2:
        u = control @ mix.T
        u = desaturate(u, thrust_z, lo, hi)
        u = desaturate(u, yaw, lo, hi)
    else:
        no_yaw = control.copy()
        no_yaw[:, 2] = 0.0
        u = no_yaw @ mix.T
        if airmode == 1:
            u = desaturate(u, thrust_z, lo, hi)
        else:
            u = desaturate(u, thrust_z, lo, hi, increase_only=True)
            u = desaturate(u, roll, lo, hi)
            u = desaturate(u, pitch, lo, hi)
        u = u + control[:, 2:3] * yaw
        u = desaturate(u, yaw, lo, hi + YAW_HEADROOM * (hi - lo))
        u = desaturate(u, thrust_z, lo, hi, increase_only=True)
    return np.clip(u, lo, hi)
