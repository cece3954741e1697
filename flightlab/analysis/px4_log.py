"""A PX4 log as the stage replay reads it: raw topics, parameters over time, the time base, and
how a controller's inputs are found among logged samples (flightlab.analysis.px4_replay)."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from flightlab.control.px4.params import Px4Parameters
from flightlab.errors import MissingDataError
from flightlab.registry import PX4_CASCADE


TOPICS = (
    "vehicle_attitude", "vehicle_attitude_setpoint", "vehicle_rates_setpoint", "vehicle_angular_velocity",
    "rate_ctrl_status", "vehicle_torque_setpoint", "vehicle_thrust_setpoint", "actuator_motors",
    "actuator_outputs", "actuator_controls_0", "control_allocator_status", "vehicle_land_detected",
    "failure_detector_status", "battery_status", "vehicle_status", "esc_status", "vehicle_local_position",
    "vehicle_local_position_setpoint", "trajectory_setpoint", "hover_thrust_estimate", "takeoff_status",
)
"""Raw topics a PX4 replay reads."""


def hold(times: np.ndarray, values: np.ndarray, at: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Values of the latest sample at or before each of ``at`` (NaN before the first) and its index (-1)."""
    idx = np.searchsorted(times, at, side="right") - 1
    out = np.asarray(values, dtype=np.float64)[np.maximum(idx, 0)]
    if out.ndim == 1:
        out = np.where(idx >= 0, out, np.nan)
    else:
        out[idx < 0] = np.nan
    return out, idx


def vec(table: dict, name: str, n: int = 3) -> np.ndarray:
    """(samples, n) array of the fields ``name[0]`` .. ``name[n-1]``."""
    return np.column_stack([np.asarray(table[f"{name}[{i}]"], dtype=np.float64) for i in range(n)])


def stamps(table: dict, name: str = "timestamp") -> np.ndarray:
    return np.asarray(table[name], dtype=np.int64)


@dataclass
class LogView:
    """A log's raw topics, parameters and the time base the stages share.

    Attributes
    ----------
    source : str
    topics : dict
        Topic -> instance tables (:class:`flightlab.io.ulog.topics.RawTopics`).
    params : Px4Parameters
    version : tuple of int
        Firmware (major, minor, patch, type), as :func:`firmware_version`.
    t0_us : int
        The first attitude sample [us] (the first sample of any topic where there is none);
        times in the results are seconds from it.
    info : dict
        The log's info fields (``sys_name``, ``flightlab_controller`` ...).
    """

    source: str
    topics: dict
    params: Px4Parameters
    version: tuple[int, int, int, int]
    t0_us: int
    info: dict = field(default_factory=dict)

    def flown_by_other(self) -> str | None:
        """The controller of a simulated log that was not flown by PX4's cascade, else None."""
        controller = self.info.get("flightlab_controller")
        return str(controller) if controller is not None and controller != PX4_CASCADE else None

    def table(self, name: str, instance: int = 0) -> dict | None:
        tables = self.topics.get(name, [])
        return tables[instance] if instance < len(tables) else None

    def tables(self, *names: str) -> tuple[list[dict | None], list[str]]:
        """The first instance of each topic ``names`` (None where not logged) and the names not logged."""
        found = [self.table(name) for name in names]
        return found, [name for name, table in zip(names, found) if table is None]

    def seconds(self, t_us: np.ndarray) -> np.ndarray:
        return (np.asarray(t_us, dtype=np.int64) - self.t0_us) * 1e-6

    def in_air(self, t_us: np.ndarray) -> np.ndarray:
        """Whether the land detector said airborne (``landed`` false) and the vehicle flew as a
        multicopter at each time; the land detector's part is true where the log has none."""
        ld = self.table("vehicle_land_detected")
        airborne = np.ones(len(t_us), dtype=bool)
        if ld is not None:
            landed, idx = hold(stamps(ld), np.asarray(ld["landed"], dtype=np.float64), t_us)
            airborne = (idx >= 0) & (landed == 0)
        return airborne & self.rotary_wing(t_us)

    def rotary_wing(self, t_us: np.ndarray) -> np.ndarray:
        """Whether vehicle_status said rotary wing (a VTOL in multicopter mode) at each time; true
        where the log has no vehicle_status."""
        vs = self.table("vehicle_status")
        field = next((f for f in ("vehicle_type", "is_rotary_wing") if vs is not None and f in vs), None)
        if field is None:
            return np.ones(len(t_us), dtype=bool)
        state, idx = hold(stamps(vs), np.asarray(vs[field], dtype=np.float64), t_us)
        return (idx < 0) | (state == 1)  # VEHICLE_TYPE_ROTARY_WING is 1, as is is_rotary_wing true

    def is_vtol(self) -> bool:
        vs = self.table("vehicle_status")
        return vs is not None and "is_vtol" in vs and bool(np.any(vs["is_vtol"]))

    def landed_or_maybe(self, t_us: np.ndarray) -> np.ndarray:
        """Whether the rate controller held its integrator (landed or maybe landed) at each time."""
        ld = self.table("vehicle_land_detected")
        if ld is None:
            return np.zeros(len(t_us), dtype=bool)
        flag = np.asarray(ld["landed"], dtype=np.float64)
        if "maybe_landed" in ld:
            flag = np.maximum(flag, np.asarray(ld["maybe_landed"], dtype=np.float64))
        held, idx = hold(stamps(ld), flag, t_us)
        return (idx < 0) | (held > 0)

    def saturation(self, t_us: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(n, 3) positive and negative torque saturation the allocator reported at each time:
        torque not achieved and unallocated torque of that sign (as mc_rate_control reads it)."""
        cas = self.table("control_allocator_status")
        n = len(t_us)
        if cas is None or "unallocated_torque[0]" not in cas:
            return np.zeros((n, 3), dtype=bool), np.zeros((n, 3), dtype=bool)
        un = vec(cas, "unallocated_torque")
        achieved = np.asarray(cas["torque_setpoint_achieved"], dtype=np.float64)
        un = np.where(achieved[:, None] > 0, 0.0, un)
        held, idx = hold(stamps(cas), un, t_us)
        held[idx < 0] = 0.0
        eps = np.finfo(np.float32).eps
        return held > eps, held < -eps


MULTIPLE_TOLERANCE = 0.15
"""How far from a whole multiple of the period a logged spacing may be [periods] (timing jitter)."""


def _spacings(times_us: np.ndarray) -> np.ndarray:
    d = np.diff(np.unique(times_us))
    return d[d > 0]


def _refined(spacings: np.ndarray, period: float) -> float:
    """The median of the spacings over their whole multiples of ``period`` [us]."""
    steps = np.maximum(np.round(spacings / period), 1.0)
    return float(np.median(spacings / steps))


def gyro_period_us(sample_us: np.ndarray) -> float:
    """The rate controller's period [us]: the longest period of which 95 % of the logged gyro
    samples' spacings are whole multiples (the logger keeps some cycles, so every spacing is a
    multiple of it): the shortest spacing, or a whole fraction of it (spacings of 8 and 12 ms
    give 4 ms)."""
    d = _spacings(sample_us)
    if not len(d):
        return 1000.0
    shortest = float(d.min())
    for fraction in range(1, 9):
        multiples = d / (shortest / fraction)
        if np.mean(np.abs(multiples - np.round(multiples)) <= MULTIPLE_TOLERANCE) >= 0.95:
            return _refined(d, shortest / fraction)
    return _refined(d, shortest)


def setpoint_in_force(times: np.ndarray, values: np.ndarray, at: np.ndarray, period_us: float
                      ) -> tuple[np.ndarray, np.ndarray]:
    """The setpoint a controller ran on at each of ``at`` [us], and whether it was logged.

    The latest logged sample is the one in force if it is younger than the setpoint's publication
    period; otherwise a newer one, not logged, was in force, and the logged samples around it are
    interpolated linearly in time.
    """
    held, idx = hold(times, values, at)
    age = at - times[np.maximum(idx, 0)]
    fresh = (idx >= 0) & (age <= period_us)
    interp = np.column_stack([np.interp(at, times, values[:, i]) for i in range(values.shape[1])])
    interp[idx < 0] = np.nan
    return np.where(fresh[:, None], held, interp), fresh


def quaternions(table: dict, name: str) -> np.ndarray:
    return vec(table, name, 4)


def quaternion_in_force(times: np.ndarray, q: np.ndarray, at: np.ndarray, period_us: float
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Quaternions in force at ``at`` and whether they were logged (as :func:`setpoint_in_force`;
    the others normalised-linear between their logged neighbours, signs aligned)."""
    aligned = q.copy()
    flip = np.concatenate([[False], np.sum(q[1:] * q[:-1], axis=1) < 0])
    aligned[np.cumsum(flip) % 2 == 1] *= -1.0
    values, fresh = setpoint_in_force(times, aligned, at, period_us)
    return values / np.linalg.norm(values, axis=1, keepdims=True), fresh


def publication_period_us(times: np.ndarray) -> float:
    """Publication period [us] of a setpoint from its logged times: the shortest spacing (the
    logger keeps every n-th publication), refined over the spacings' multiples of it."""
    if len(times) < 2:
        return 0.0
    d = _spacings(times)
    return _refined(d, float(d.min())) if len(d) else 1000.0


def battery_scale(log: LogView, t_us: np.ndarray) -> np.ndarray:
    """The battery scale mc_rate_control applied (MC_BAT_SCALE_EN), 1 where off or unknown."""
    on = log.params.at("MC_BAT_SCALE_EN", t_us) > 0
    bs = log.table("battery_status")
    if not on.any() or bs is None or "scale" not in bs:
        return np.ones(len(t_us))
    scale = np.asarray(bs["scale"], dtype=np.float64)
    ok = (scale > 0) & (np.asarray(bs.get("connected", np.ones(len(scale))), dtype=np.float64) > 0)
    held, idx = hold(stamps(bs)[ok], scale[ok], t_us)
    return np.where(on & (idx >= 0), held, 1.0)


AUTO_NAV_STATES = frozenset({3, 4, 5, 6, 7, 8, 9, 12, 17, 18, 19, 20})
"""vehicle_status.nav_state values of PX4's auto modes (mission, loiter, RTL, land, takeoff ...)."""


def auto_mode(log: LogView, t_us: np.ndarray) -> np.ndarray:
    """Whether the vehicle was in an auto mode at each time (false where vehicle_status is not logged)."""
    vs = log.table("vehicle_status")
    if vs is None or "nav_state" not in vs:
        return np.zeros(len(t_us), dtype=bool)
    state, idx = hold(stamps(vs), np.asarray(vs["nav_state"], dtype=np.float64), t_us)
    return (idx >= 0) & np.isin(state, list(AUTO_NAV_STATES))


def match_samples(source: np.ndarray, wanted: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Index into ``source`` of each of ``wanted`` (equal sample times) and whether it was found."""
    order = np.argsort(source, kind="stable")
    pos = np.clip(np.searchsorted(source[order], wanted), 0, len(source) - 1)
    found = source[order][pos] == wanted
    return order[pos], found


def spans(t_us: np.ndarray, change_times: list[int], within: np.ndarray):
    """Boolean row masks of ``within`` split at parameter change times (non-empty spans only)."""
    bounds = [np.iinfo(np.int64).min, *change_times, np.iinfo(np.int64).max]
    for lo, hi in zip(bounds, bounds[1:]):
        rows = within & (t_us >= lo) & (t_us < hi)
        if rows.any():
            yield rows


def firmware_version(info: dict) -> tuple[int, int, int, int]:
    """(major, minor, patch, type) from the ULog ``ver_sw_release`` field (0xAABBCCTT; type 255 is a
    release, 192 and up a release candidate, 128 beta, 64 alpha, 0 development), zeros if absent."""
    v = info.get("ver_sw_release")
    if not isinstance(v, (int, np.integer)) or v <= 0:
        return (0, 0, 0, 0)
    v = int(v)
    return ((v >> 24) & 0xFF, (v >> 16) & 0xFF, (v >> 8) & 0xFF, v & 0xFF)


def version_text(version: tuple[int, int, int, int]) -> str:
    """``v1.15.1``, ``v1.16.1 rc``, ``v1.6.0 dev`` ...; ``unknown`` where the log does not say."""
    if version[:3] == (0, 0, 0):
        return "unknown"
    kind = version[3]
    suffix = "" if kind == 255 else " rc" if kind >= 192 else " beta" if kind >= 128 else " alpha" if kind >= 64 \
        else " dev"
    return "v{}.{}.{}".format(*version[:3]) + suffix


def log_view(path: str | Path) -> LogView:
    """Read the topics and parameters a PX4 replay needs from a ULog file.

    Raises
    ------
    LogFormatError
        Not a readable ULog file (an MCAP file is refused here too).
    MissingDataError
        No topic of the cascade in the log.
    """
    from flightlab.errors import LogFormatError
    from flightlab.io.ulog.topics import read_topics

    path = Path(path)
    if path.suffix == ".mcap":
        raise LogFormatError(path, "a PX4 replay reads ULog files (.ulg), not MCAP")
    raw = read_topics(path, TOPICS)
    if not raw.topics:
        raise MissingDataError(path, "no PX4 controller topics (" + ", ".join(TOPICS[:6]) + ", ...) in the log")
    status = raw.table("vehicle_status")
    field = next((f for f in ("vehicle_type", "is_rotary_wing") if status is not None and f in status), None)
    if field is not None and not np.any(np.asarray(status[field]) == 1):
        raise MissingDataError(path, "the vehicle never flew as a multicopter (vehicle_status): the PX4 replay "
                                     "models the multicopter cascade")
    first = raw.topics.get("vehicle_attitude") or [t for tables in raw.topics.values() for t in tables]
    t0 = min(int(np.min(t["timestamp"])) for t in first if len(t["timestamp"]))
    return LogView(str(path), raw.topics, Px4Parameters(raw.parameters, raw.changed_parameters),
                   firmware_version(raw.info), t0, dict(raw.info))
