"""Reference trajectories with their derivatives, selectable by name.

``paper``: the printed mission (takeoff 0-10 s, 48-degree arc of radius 10 m 10-58 s,
landing 58-73 s), including its reference jumps at t = 10 s (0 -> -10 m in x) and
t = 58 s ((-6.69, -7.43) -> (0, 0)). ``paper-smooth``: the same pieces with each jump
replaced by a quintic (minimum-jerk) blend from the previous piece to the next.

A mission that starts on the ground is flown with a take-off (:func:`with_takeoff`): the
vehicle climbs on the mission's altitude reference above the point where it stands, then
blends into the mission's horizontal reference, as a PX4 vehicle takes off where it is before it
flies to its first waypoint.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from flightlab.errors import ConfigError

Piece = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]
"""t [s] -> position [m], velocity [m/s], acceleration [m/s^2], each (n, 3) in the paper frame."""

ARC_RATE = np.pi / 180.0
"""Angular rate of the paper's arc [rad/s] (one degree per second)."""

BLEND_S = 8.0
"""Duration of each smoothing blend in ``paper-smooth`` [s]."""


TAKEOFF_HOLD_S = 3.0
"""Climb above the standing point before the horizontal reference moves [s]: PX4's take-off
ramp, MPC_TKO_RAMP_T = 3 s (default)."""

TAKEOFF_BLEND_S = 3.0
"""Quintic blend from the standing point to the mission's horizontal reference after the hold [s]
(the same 3 s: at most 1.9 m/s and 1.9 m/s^2 for the 3 m a GPS bias and the placement give)."""

GROUND_Z = 0.0
"""Height of the ground in the paper frame [m]: a mission that starts at or below it takes off."""


def _stack(*cols):
    return np.stack([np.broadcast_to(c, cols[0].shape) for c in cols], axis=-1)


def _takeoff(t):
    tt = np.minimum(t, 10.0)
    z = tt / 2.0
    vz = np.where(t < 10.0, 0.5, 0.0)
    zero = np.zeros_like(t)
    return _stack(zero, zero, z), _stack(zero, zero, vz), _stack(zero, zero, zero)


def _arc(t):
    a = ARC_RATE * (t - 10.0)
    w = ARC_RATE
    zero = np.zeros_like(t)
    pos = _stack(-10.0 * np.cos(a), -10.0 * np.sin(a), zero + 5.0)
    vel = _stack(10.0 * w * np.sin(a), -10.0 * w * np.cos(a), zero)
    acc = _stack(10.0 * w * w * np.cos(a), 10.0 * w * w * np.sin(a), zero)
    return pos, vel, acc


def _landing(t):
    zero = np.zeros_like(t)
    z = np.maximum((73.0 - t) / 3.0, 0.0)
    vz = np.where(t < 73.0, -1.0 / 3.0, 0.0)
    return _stack(zero, zero, z), _stack(zero, zero, vz), _stack(zero, zero, zero)


def _blend(old, new, tau, duration):
    """Position, velocity and acceleration blended from ``old`` into ``new`` (each a triple of
    arrays, (n, k)) by the quintic of ``tau`` = (t - start) / ``duration`` [s], with the blend's
    own derivatives."""
    s, ds, dds = _quintic(tau)
    ds, dds = ds / duration, dds / duration ** 2
    s, ds, dds = s[:, None], ds[:, None], dds[:, None]
    (pos, vel, acc), (p_new, v_new, a_new) = old, new
    return ((1 - s) * pos + s * p_new, (1 - s) * vel + s * v_new + ds * (p_new - pos),
            (1 - s) * acc + s * a_new + 2 * ds * (v_new - vel) + dds * (p_new - pos))


def _quintic(tau):
    tau = np.clip(tau, 0.0, 1.0)
    s = tau**3 * (10 - 15 * tau + 6 * tau**2)
    ds = 30 * tau**2 * (1 - tau) ** 2
    dds = 60 * tau * (1 - tau) * (1 - 2 * tau)
    return s, ds, dds


@dataclass(frozen=True)
class Mission:
    """A reference made of pieces switched at given times, optionally blended.

    Attributes
    ----------
    name : str
    pieces : tuple of Piece
        Each piece is evaluated from its start on (and may be evaluated beyond its end
        while blending into the next).
    starts : tuple of float
        Start time of each piece after the first [s].
    duration : float
        Mission length [s].
    blend : float
        Blend duration at each switch [s]; 0 keeps the jumps.
    yaw : float
        Yaw reference [rad] (constant).
    takeoff : bool
        Whether a start on the ground is flown with a take-off (:func:`with_takeoff`); False
        for a log's own setpoints, which carry the take-off that vehicle flew.
    heading : SampledHeading or None
        A yaw reference that varies (a log's), instead of the constant ``yaw``.
    attitude : bool
        The horizontal reference is an acceleration alone, a logged attitude setpoint's tilt (its
        position and velocity NaN), as PX4's cascade flies a manual mode's sticks; only the
        ``px4`` controller flies it (:func:`attitude_mission`).
    """

    name: str
    pieces: tuple[Piece, ...]
    starts: tuple[float, ...]
    duration: float
    blend: float = 0.0
    yaw: float = 0.0
    takeoff: bool = True
    heading: SampledHeading | None = None
    attitude: bool = False

    def reference(self, t) -> np.ndarray:
        """The reference at times ``t`` [s] as rows ``x y z vx vy vz ax ay az yaw yawrate yawacc``."""
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        pos, vel, acc = self.pieces[0](t)
        for start, piece in zip(self.starts, self.pieces[1:]):
            p_new, v_new, a_new = piece(t)
            if self.blend > 0:
                pos, vel, acc = _blend((pos, vel, acc), (p_new, v_new, a_new), (t - start) / self.blend, self.blend)
            else:
                after = (t >= start)[:, None]
                pos, vel, acc = (np.where(after, p_new, pos), np.where(after, v_new, vel),
                                 np.where(after, a_new, acc))
        if self.heading is None:
            yaw, rate = np.full(len(t), self.yaw), np.zeros(len(t))
        else:
            yaw, rate = self.heading(t)
        return np.hstack([pos, vel, acc, yaw[:, None], rate[:, None], np.zeros((len(t), 1))])


def _hover(t):
    zero = np.zeros_like(t)
    return _stack(zero, zero, zero + STEP_HOVER_M), _stack(zero, zero, zero), _stack(zero, zero, zero)


def _stepped(t):
    zero = np.zeros_like(t)
    return _stack(zero + 1.0, zero, zero + STEP_HOVER_M + 1.0), _stack(zero, zero, zero), _stack(zero, zero, zero)


STEP_HOVER_M = 5.0
"""Hover height of the step mission [m]."""

STEP = Mission("step", (_hover, _stepped), (1.0,), 12.0)
"""Hover at 5 m, then at t = 1 s a 1 m step in x and in z at once (the step response of the
position loops; the axes are decoupled at hover)."""

MISSIONS = {
    "paper": Mission("paper", (_takeoff, _arc, _landing), (10.0, 58.0), 73.0),
    "paper-smooth": Mission("paper-smooth", (_takeoff, _arc, _landing), (10.0, 58.0), 73.0, blend=BLEND_S),
}
"""Missions by name."""


@dataclass(frozen=True)
class SampledPath:
    """A piece through sampled positions: linear between samples, with the sampled velocity
    feed-forward or the positions' time derivative, and the sampled acceleration feed-forward or
    none (a picklable :data:`Piece`).

    Attributes
    ----------
    t : ndarray (n,)
        Sample times [s], increasing.
    position : ndarray (n, 3)
        Positions [m], paper frame (NaN: no position reference on that axis).
    velocity : ndarray (n, 3) or None
        Velocity feed-forward [m/s], paper frame (None: the positions' time derivative).
    acceleration : ndarray (n, 3) or None
        Acceleration feed-forward [m/s^2], paper frame (None: zero).
    """

    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray | None = None
    acceleration: np.ndarray | None = None

    def __call__(self, t: np.ndarray):
        def sampled(columns: np.ndarray) -> np.ndarray:
            return np.column_stack([np.interp(t, self.t, columns[:, a]) for a in range(3)])

        velocity = self.velocity if self.velocity is not None else np.gradient(self.position, self.t, axis=0)
        acceleration = sampled(self.acceleration) if self.acceleration is not None else np.zeros((len(t), 3))
        return sampled(self.position), sampled(velocity), acceleration


@dataclass(frozen=True)
class SampledHeading:
    """A sampled yaw reference: linear between samples (unwrapped), its rate the time derivative.

    Attributes
    ----------
    t : ndarray (n,)
        Sample times [s], increasing.
    yaw : ndarray (n,)
        Yaw [rad], unwrapped.
    """

    t: np.ndarray
    yaw: np.ndarray

    def __call__(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Yaw [rad] and yaw rate [rad/s] at times ``t`` [s]."""
        return np.interp(t, self.t, self.yaw), np.interp(t, self.t, np.gradient(self.yaw, self.t))


def sampled_mission(name: str, t: np.ndarray, position: np.ndarray, yaw: float = 0.0,
                    velocity: np.ndarray | None = None) -> Mission:
    """A mission through sampled positions (paper frame) from t[0], which becomes t = 0 [s], flown
    as sampled (no take-off of its own: a log's setpoints carry theirs); ``velocity`` the velocity
    feed-forward [m/s] (None: the positions' time derivative)."""
    t = np.asarray(t, dtype=np.float64) - float(t[0])
    feed = None if velocity is None else np.asarray(velocity, dtype=np.float64)
    return Mission(name, (SampledPath(t, np.asarray(position, dtype=np.float64), feed),), (), float(t[-1]), yaw=yaw,
                   takeoff=False)


def attitude_mission(name: str, t: np.ndarray, acceleration_xy: np.ndarray, altitude: np.ndarray,
                     yaw: np.ndarray, climb_rate: np.ndarray) -> Mission:
    """A mission flown as PX4 flies a manual mode's attitude setpoints with the altitude held.

    The horizontal reference is the acceleration ``acceleration_xy`` alone (no position or
    velocity reference: PositionControl then adds no velocity term and holds its horizontal
    integrator), the vertical one the altitude track ``altitude``, the heading ``yaw``.

    Parameters
    ----------
    name : str
    t : ndarray (n,)
        Sample times [s] from t[0], which becomes t = 0.
    acceleration_xy : ndarray (n, 2)
        Horizontal acceleration [m/s^2], paper frame (North, East).
    altitude : ndarray (n,)
        Altitude [m, up].
    yaw : ndarray (n,)
        Heading [rad] (unwrapped here).
    climb_rate : ndarray (n,)
        Vertical velocity feed-forward [m/s, up].

    Returns
    -------
    Mission
        Its ``attitude`` is True: only the ``px4`` controller flies it.
    """
    t = np.asarray(t, dtype=np.float64) - float(t[0])
    n = len(t)
    position = np.column_stack([np.full(n, np.nan), np.full(n, np.nan), np.asarray(altitude, dtype=np.float64)])
    velocity = np.column_stack([np.full(n, np.nan), np.full(n, np.nan), np.asarray(climb_rate, dtype=np.float64)])
    acceleration = np.column_stack([np.asarray(acceleration_xy, dtype=np.float64), np.zeros(n)])
    return Mission(name, (SampledPath(t, position, velocity, acceleration),), (), float(t[-1]), takeoff=False,
                   heading=SampledHeading(t, np.unwrap(np.asarray(yaw, dtype=np.float64))), attitude=True)


def takeoff_end(plan: Mission) -> float:
    """When the take-off of :func:`with_takeoff` is over.

    Parameters
    ----------
    plan : Mission

    Returns
    -------
    float
        Time [s]: ``TAKEOFF_HOLD_S + TAKEOFF_BLEND_S`` for a mission that starts on the ground
        and takes off, 0 for one without a take-off (it starts in the air, or flies a log's own
        setpoints).
    """
    return TAKEOFF_HOLD_S + TAKEOFF_BLEND_S if plan.takeoff and plan.reference(0.0)[0, 2] <= GROUND_Z else 0.0


def with_takeoff(plan: Mission, refs: np.ndarray, t: np.ndarray, standing_xy: tuple[float, float]) -> np.ndarray:
    """The reference a vehicle standing at ``standing_xy`` flies: ``plan``'s, with a take-off.

    For ``TAKEOFF_HOLD_S`` the horizontal reference is the standing point (the position the
    vehicle believes it is at, at rest, velocity and acceleration zero) while the altitude follows
    the mission; over the next ``TAKEOFF_BLEND_S`` it blends into the mission's horizontal
    reference (quintic, with its velocity and acceleration). A mission without a take-off
    (:func:`takeoff_end` 0) is returned as it is.

    Parameters
    ----------
    plan : Mission
    refs : ndarray (n, 12)
        ``plan``'s reference at ``t`` (:meth:`Mission.reference`).
    t : ndarray (n,)
        Times [s] from 0.
    standing_xy : tuple of float
        The standing point, paper frame x, y [m].

    Returns
    -------
    ndarray (n, 12)
        A new reference; the mission's from :func:`takeoff_end` on.
    """
    if not takeoff_end(plan):
        return refs
    out = refs.copy()
    s, ds, dds = _quintic((np.asarray(t) - TAKEOFF_HOLD_S) / TAKEOFF_BLEND_S)
    ds, dds = ds / TAKEOFF_BLEND_S, dds / TAKEOFF_BLEND_S ** 2
    for axis in range(2):   # _blend from a point at rest, written out: the arithmetic the presets were tuned with
        gap = refs[:, axis] - standing_xy[axis]
        out[:, axis] = standing_xy[axis] + s * gap
        out[:, 3 + axis] = s * refs[:, 3 + axis] + ds * gap
        out[:, 6 + axis] = s * refs[:, 6 + axis] + 2 * ds * refs[:, 3 + axis] + dds * gap
    return out


def get_mission(name: str) -> Mission:
    """A mission by name (``paper``, ``paper-smooth``)."""
    try:
        return MISSIONS[name]
    except KeyError:
        raise ConfigError(None, f"unknown mission {name!r} (choose from {', '.join(MISSIONS)})") from None
