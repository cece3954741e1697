"""PX4's PositionControl (mc_pos_control, v1.14-v1.16) per sample, in NED: the P loop on position
and acceleration -> thrust with the vertical priority.

Plain Python on floats: the stage replay of a log (:mod:`flightlab.analysis.px4_position`) runs
these as they are, the simulator's kernel (:mod:`.kernel`) compiles the same functions.
"""
from __future__ import annotations

import math

ONE_G = 9.80665
"""PX4's CONSTANTS_ONE_G [m/s^2] (flightlab.vehicle.GRAVITY, without importing the compiled vehicle)."""

FLT_EPSILON = 1.1920928955078125e-07
"""float32 machine epsilon (PX4's FLT_EPSILON)."""


def velocity_setpoint(px, py, pz, spx, spy, spz, ffx, ffy, ffz, kp_xy, kp_z, vxy_max, v_up, v_down):
    """PositionControl::_positionControl (finite inputs): ``v_ff + P (p_sp - p)`` [m/s], the
    horizontal part limited to ``vxy_max`` keeping the position term first (ControlMath::constrainXY),
    the vertical to [-v_up, v_down]."""
    v0x, v0y, v1x, v1y = kp_xy * (spx - px), kp_xy * (spy - py), ffx, ffy
    sx, sy = v0x + v1x, v0y + v1y
    if math.hypot(sx, sy) <= vxy_max:
        vx, vy = sx, sy
    else:
        n0 = math.hypot(v0x, v0y)
        n1 = math.hypot(v1x, v1y)
        if n0 >= vxy_max:
            vx, vy = v0x / n0 * vxy_max, v0y / n0 * vxy_max
        elif n1 < 1e-6:
            vx, vy = v0x, v0y
        else:
            ux, uy = v1x / n1, v1y / n1
            b = ux * v0x + uy * v0y
            s = -b + math.sqrt(b * b - n0 * n0 + vxy_max * vxy_max)
            vx, vy = v0x + s * ux, v0y + s * uy
    vz = min(max(ffz + kp_z * (spz - pz), -v_up), v_down)
    return vx, vy, vz


def acceleration_to_thrust(ax, ay, az, hover, tilt_max, thr_min, thr_max, xy_margin, decouple):
    """PositionControl::_accelerationControl and the vertical priority of _velocityControl.

    Body z along (-a_x, -a_y, g) (with a_z unless ``decouple`` > 0.5), tilt limited to ``tilt_max``
    [rad] (ControlMath::limitTilt), collective thrust ``(a_z T_h / g - T_h) / cos`` capped at
    ``-thr_min``; then the vertical thrust within ``thr_max`` keeping ``xy_margin`` for the
    horizontal, the horizontal within what is left. Returns the thrust vector [normalised] and its
    vertical part before the priority (what the vertical anti-windup reads).
    """
    g = ONE_G
    z_force = -g if decouple > 0.5 else -g + az
    n = math.sqrt(ax * ax + ay * ay + z_force * z_force)
    bx, by, bz = -ax / n, -ay / n, -z_force / n
    angle = min(math.acos(min(max(bz, -1.0), 1.0)), tilt_max)
    r = math.hypot(bx, by)
    if r * r < FLT_EPSILON:
        bx, by, r = 1.0, 0.0, 1.0
    bx, by, bz = math.sin(angle) * bx / r, math.sin(angle) * by / r, math.cos(angle)
    collective = min((az * hover / g - hover) / bz, -thr_min)
    tx, ty, tz = bx * collective, by * collective, bz * collective
    tz_free = tz
    xy_norm = math.hypot(tx, ty)
    margin = min(xy_norm, xy_margin)
    tz = max(tz, -math.sqrt(thr_max * thr_max - margin * margin))
    room = thr_max * thr_max - tz * tz
    xy_max = math.sqrt(room) if room > 0.0 else 0.0
    if xy_norm > xy_max:
        tx, ty = tx / xy_norm * xy_max, ty / xy_norm * xy_max
    return tx, ty, tz, tz_free
