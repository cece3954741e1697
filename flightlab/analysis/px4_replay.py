"""Replay PX4's multicopter cascade stage by stage against what the firmware logged.

Each stage is fed the logged inputs of that stage and its output is compared with the logged
output at the logged sample times (docs/px4-replay.md):

=========================  ==========================================  ===============================
stage                      inputs (logged)                             compared with
=========================  ==========================================  ===============================
attitude -> rates          vehicle_attitude, vehicle_attitude_setpoint  vehicle_rates_setpoint
rates -> torque            vehicle_angular_velocity, rates setpoint,    vehicle_torque_setpoint
                           rate_ctrl_status, control_allocator_status   (actuator_controls_0 before
                                                                        v1.13)
allocation -> motors       vehicle_torque/thrust_setpoint               actuator_motors
motors -> outputs          actuator_motors                              actuator_outputs
=========================  ==========================================  ===============================

Figures are taken over the in-air span (``vehicle_land_detected.landed`` false).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from flightlab.control.px4.params import Px4Parameters
from flightlab.control.px4.rate import I_FACTOR_RATE, RateGains, integrator_step, lowpass_gain, rate_torque
from flightlab.errors import MissingDataError

TOPICS = (
    "vehicle_attitude", "vehicle_attitude_setpoint", "vehicle_rates_setpoint", "vehicle_angular_velocity",
    "rate_ctrl_status", "vehicle_torque_setpoint", "vehicle_thrust_setpoint", "actuator_motors",
    "actuator_outputs", "actuator_controls_0", "control_allocator_status", "vehicle_land_detected",
    "failure_detector_status", "battery_status", "vehicle_status",
)
"""Raw topics a PX4 replay reads."""

SEGMENT_S = 1.0
"""Length [s] of the segments the worst one is picked from."""

GOALS = {"attitude": 0.10, "rate": {"roll": 0.05, "pitch": 0.05, "yaw": 0.10}, "allocation": 0.03, "output": 0.01}
"""NRMSE goals per stage (v1.13 and later)."""

AXES = ("roll", "pitch", "yaw")


@dataclass
class ChannelFit:
    """Replayed against logged values of one channel.

    Attributes
    ----------
    samples : int
        Samples compared.
    nrmse : float
        RMS error over the standard deviation of the logged signal.
    rmse : float
        RMS error [unit of the channel].
    correlation : float
        Pearson correlation of replayed and logged values.
    worst_t : float
        Start [s from the log's first sample] of the segment with the largest RMS error.
    worst_nrmse : float
        That segment's RMS error over the whole span's logged standard deviation.
    """

    samples: int
    nrmse: float
    rmse: float
    correlation: float
    worst_t: float
    worst_nrmse: float


@dataclass
class Stage:
    """One stage's comparison.

    Attributes
    ----------
    name : str
        ``attitude``, ``rate``, ``allocation`` or ``output``.
    compared_with : str
        The logged topic the output is compared with.
    channels : dict
        Channel name -> :class:`ChannelFit` over the samples whose inputs were all logged;
        empty where the stage could not run.
    all_samples : dict
        Channel name -> :class:`ChannelFit` over every in-air sample, inputs that were not
        logged interpolated (see ``note``).
    note : str
        How samples were matched, or why the stage did not run.
    findings : list of str
        Causes the log shows for the worst segments.
    """

    name: str
    compared_with: str
    channels: dict[str, ChannelFit] = field(default_factory=dict)
    all_samples: dict[str, ChannelFit] = field(default_factory=dict)
    note: str = ""
    findings: list[str] = field(default_factory=list)


def fit(replayed: np.ndarray, logged: np.ndarray, t_s: np.ndarray) -> ChannelFit | None:
    """Figures of one channel over the samples where both sides are finite; None if fewer than 3."""
    ok = np.isfinite(replayed) & np.isfinite(logged)
    if ok.sum() < 3:
        return None
    a, b, t = replayed[ok], logged[ok], t_s[ok]
    err = a - b
    rmse = float(np.sqrt(np.mean(err ** 2)))
    std = float(np.std(b))
    nrmse = rmse / std if std > 0 else (0.0 if rmse == 0 else float("inf"))
    corr = float(np.corrcoef(a, b)[0, 1]) if std > 0 and np.std(a) > 0 else float("nan")
    segment = np.floor((t - t[0]) / SEGMENT_S).astype(np.int64)
    sums = np.bincount(segment, err ** 2)
    counts = np.bincount(segment)
    seg_rms = np.sqrt(np.divide(sums, counts, out=np.zeros_like(sums), where=counts > 0))
    worst = int(np.argmax(seg_rms))
    worst_t = float(t[0] + worst * SEGMENT_S)
    return ChannelFit(int(ok.sum()), nrmse, rmse, corr, worst_t, float(seg_rms[worst] / std) if std > 0 else 0.0)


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
    """

    source: str
    topics: dict
    params: Px4Parameters
    version: tuple[int, int, int, int]
    t0_us: int

    def table(self, name: str, instance: int = 0) -> dict | None:
        tables = self.topics.get(name, [])
        return tables[instance] if instance < len(tables) else None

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


def gyro_period_us(sample_us: np.ndarray) -> float:
    """The rate controller's period [us]: the shortest spacing of the logged gyro sample times
    (the logger keeps every n-th cycle, so every spacing is a multiple of it)."""
    d = np.diff(np.unique(sample_us))
    d = d[d > 0]
    if not len(d):
        return 1000.0
    shortest = float(d.min())
    steps = np.maximum(np.round(d / shortest), 1.0)
    return float(np.median(d / steps))


def rate_stage(log: LogView) -> Stage:
    """rates -> torque: vehicle_torque_setpoint (v1.13 and later) or actuator_controls_0 (before)
    replayed from the logged gyro, rates setpoint and integrator."""
    tq = log.table("vehicle_torque_setpoint")
    legacy = tq is None and log.table("actuator_controls_0") is not None
    out_topic, out_field = ("actuator_controls_0", "control") if legacy else ("vehicle_torque_setpoint", "xyz")
    stage = Stage("rate", out_topic)
    out = log.table(out_topic)
    av, sp, st = log.table("vehicle_angular_velocity"), log.table("vehicle_rates_setpoint"), log.table("rate_ctrl_status")
    missing = [name for name, t in (("vehicle_angular_velocity", av), (out_topic, out),
                                    ("vehicle_rates_setpoint", sp), ("rate_ctrl_status", st)) if t is None]
    if not missing and "timestamp_sample" not in out:
        missing.append(f"{out_topic}.timestamp_sample")
    if missing:
        stage.note = "inputs not logged: " + ", ".join(missing)
        return stage
    av_sample = stamps(av, "timestamp_sample")
    tq_sample, tq_pub = stamps(out, "timestamp_sample"), stamps(out)
    gyro, matched = match_samples(av_sample, tq_sample)
    gyro = gyro[matched]
    k_sample, k_pub = tq_sample[matched], tq_pub[matched]
    logged = vec(out, out_field)[matched]
    rate = vec(av, "xyz")[gyro]
    gains = RateGains.from_params(log.params, k_sample)
    has_derivative = "xyz_derivative[0]" in av
    accel = vec(av, "xyz_derivative")[gyro] if has_derivative else np.zeros_like(rate)
    compared = [i for i in range(3) if has_derivative or not np.any(gains.d[:, i])]
    rate_sp, fresh = setpoint_in_force(stamps(sp), np.column_stack([np.asarray(sp[a], dtype=np.float64) for a in AXES]),
                                       k_pub, publication_period_us(log))
    rate_sp = np.where(np.isfinite(rate_sp), rate_sp, rate)
    period_us = gyro_period_us(av_sample)
    integ = replay_integrator(log, st, k_sample, k_pub, rate_sp - rate, gains, period_us)
    torque = rate_torque(rate_sp, rate, accel, integ, gains)
    scale = battery_scale(log, k_pub)
    cutoff = log.params.at("MC_YAW_TQ_CUTOFF", k_sample)
    if (cutoff > 0).any():
        # the filter's state is the previous logged output (unscaled); it advances one step per
        # gyro cycle over the logged interval, the input held at this sample's PID torque
        prev = np.concatenate([[np.nan], logged[:-1, 2] / scale[:-1]])
        steps = np.concatenate([[np.inf], np.diff(k_sample) / period_us])
        g = lowpass_gain(cutoff, period_us * 1e-6, steps)
        torque[:, 2] = np.where(np.isfinite(prev), prev + g * (torque[:, 2] - prev), torque[:, 2])
    torque = np.where(scale[:, None] != 1.0, np.clip(torque * scale[:, None], -1.0, 1.0), torque)
    air = log.in_air(k_sample) & np.isfinite(rate_sp).all(axis=1)
    compare_channels(stage, log.seconds(k_sample), torque[:, compared], logged[:, compared],
                     [AXES[i] for i in compared], air, fresh)
    notes = [f"{matched.mean():.1%} of {len(tq_sample)} {out_topic} samples matched to their gyro sample by "
             f"timestamp_sample; {share(fresh, air)} of the in-air ones ran on a logged rates setpoint (the others: "
             f"setpoint interpolated between its logged samples, in all_samples); integrator from rate_ctrl_status, "
             f"advanced over unlogged cycles (gyro period {period_us:.0f} us)"]
    skipped = [AXES[i] for i in range(3) if i not in compared]
    if skipped:
        notes.append(f"{', '.join(skipped)} not compared: the D term's input (vehicle_angular_acceleration) "
                     "is not logged")
    if log.table("control_allocator_status") is None:
        notes.append("integrator saturation stops not logged (taken as none)")
    if legacy and log.is_vtol():
        notes.append("VTOL: actuator_controls_0 is vtol_att_control's copy of mc_rate_control's "
                     "actuator_controls_virtual_mc, which is not logged")
    stage.note = "; ".join(notes)
    return stage


def share(mask: np.ndarray, within: np.ndarray) -> str:
    """``mask``'s share of the ``within`` samples, as a percentage."""
    n = int(within.sum())
    return f"{(mask & within).sum() / n:.1%}" if n else "0%"


def compare_channels(stage: Stage, t: np.ndarray, replayed: np.ndarray, logged: np.ndarray, names, air: np.ndarray,
                     exact: np.ndarray) -> None:
    """Fill a stage's figures: ``channels`` over in-air samples with logged inputs (``exact``),
    ``all_samples`` over every in-air sample."""
    for i, name in enumerate(names):
        for target, mask in ((stage.channels, air & exact), (stage.all_samples, air)):
            result = fit(replayed[mask, i], logged[mask, i], t[mask])
            if result:
                target[name] = result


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


def publication_period_us(log: LogView) -> float:
    """Period [us] of the attitude controller, which publishes the rates setpoint once per
    vehicle_attitude update."""
    att = log.table("vehicle_attitude")
    if att is None:
        return 0.0
    return gyro_period_us(stamps(att, "timestamp_sample" if "timestamp_sample" in att else "timestamp"))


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


def replay_integrator(log: LogView, status: dict, k_sample: np.ndarray, k_pub: np.ndarray, error: np.ndarray,
                      gains: RateGains, period_us: float) -> np.ndarray:
    """(n, 3) integrator before each compared cycle's update.

    rate_ctrl_status (logged at a lower rate) gives the integrator after the update of the cycle
    that published it. A status published in the compared cycle itself is taken back by that
    cycle's update; otherwise the last status is advanced to the cycle, each logged rate error
    held over the time to the next logged sample, with the saturation and landed stops of that
    time.
    """
    st_pub = stamps(status)
    st_val = np.column_stack([np.asarray(status[f"{a}speed_integ"], dtype=np.float64) for a in AXES])
    sat_pos, sat_neg = log.saturation(k_pub)
    landed = log.landed_or_maybe(k_sample)
    dt = period_us * 1e-6
    out = np.empty_like(error)
    j_next = 0
    integ, t_integ = np.zeros(3), None
    for k in range(len(k_sample)):
        same_cycle = False
        while j_next < len(st_pub) and st_pub[j_next] <= k_pub[k]:
            integ = st_val[j_next]
            same_cycle = st_pub[j_next] >= k_sample[k]
            t_integ = k_sample[k] if same_cycle else st_pub[j_next]
            j_next += 1
        gi, lim = gains.i[k], gains.i_limit[k]
        if same_cycle:
            # undo this cycle's own update (exact unless the clamp acted)
            e = np.where(sat_pos[k], np.minimum(error[k], 0.0), error[k])
            e = np.where(sat_neg[k], np.maximum(e, 0.0), e)
            f = np.maximum(0.0, 1.0 - (e / I_FACTOR_RATE) ** 2)
            out[k] = integ if landed[k] else integ - f * gi * e * dt
            t_integ = k_sample[k] + period_us
            continue
        if t_integ is not None and k > 0 and k_sample[k] > t_integ:
            span = (k_sample[k] - t_integ) * 1e-6
            integ = integrator_step(integ[None], error[k - 1][None], span, gi, lim, sat_pos[k - 1][None],
                                    sat_neg[k - 1][None], landed[k - 1:k])[0]
        out[k] = integ
        integ = integrator_step(integ[None], error[k][None], dt, gi, lim, sat_pos[k][None], sat_neg[k][None],
                                landed[k:k + 1])[0]
        t_integ = k_sample[k] + period_us
    return out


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
                   firmware_version(raw.info), t0)


def motor_count(log: LogView) -> int:
    return int(log.params.get("CA_ROTOR_COUNT"))


def allocation_stage(log: LogView) -> Stage:
    """allocation -> motors (v1.13 and later): actuator_motors replayed from the logged torque and thrust."""
    from flightlab.control.px4.allocation import allocate, effectiveness, mixing_matrix, rotor_geometry

    stage = Stage("allocation", "actuator_motors")
    tq, th, am = log.table("vehicle_torque_setpoint"), log.table("vehicle_thrust_setpoint"), log.table("actuator_motors")
    missing = [n for n, t in (("vehicle_torque_setpoint", tq), ("vehicle_thrust_setpoint", th),
                              ("actuator_motors", am)) if t is None or "timestamp_sample" not in t]
    if missing:
        stage.note = "inputs not logged: " + ", ".join(missing)
        return stage
    if int(log.params.get("CA_AIRFRAME")) != 0:
        stage.note = f"not compared: CA_AIRFRAME {int(log.params.get('CA_AIRFRAME'))} is not a multirotor"
        return stage
    n = motor_count(log)
    am_sample = stamps(am, "timestamp_sample")
    tq_pos, tq_ok = match_samples(stamps(tq, "timestamp_sample"), am_sample)
    th_pos, th_ok = match_samples(stamps(th, "timestamp_sample"), am_sample)
    ok = tq_ok & th_ok
    control = np.full((len(am_sample), 6), np.nan)
    control[ok, :3] = vec(tq, "xyz")[tq_pos[ok]]
    control[ok, 3:] = vec(th, "xyz")[th_pos[ok]]
    logged = vec(am, "control", n)
    reversible = np.asarray(am.get("reversible_flags", np.zeros(len(am_sample))), dtype=np.int64)
    replayed = np.full((len(am_sample), n), np.nan)
    for rows in spans(am_sample, log.params.change_times(("CA_", "MC_AIRMODE")), ok):
        now = log.params.snapshot(int(am_sample[rows][0]))
        mix = mixing_matrix(effectiveness(rotor_geometry(now)))
        rev = ((reversible[rows][0] >> np.arange(n)) & 1).astype(bool)
        lo, hi = np.where(rev, -1.0, 0.0), np.ones(n)
        replayed[rows] = allocate(mix, control[rows], int(now.get("MC_AIRMODE")), lo, hi)
    stopped = ~np.isfinite(logged)
    replayed[stopped] = np.nan
    air = log.in_air(am_sample) & ok
    compare_channels(stage, log.seconds(am_sample), replayed, logged, [f"motor_{i + 1}" for i in range(n)], air,
                     np.ones(len(am_sample), dtype=bool))
    stage.note = (f"{ok.mean():.1%} of {len(am_sample)} actuator_motors samples matched to their torque and thrust "
                  f"setpoints by timestamp_sample; {n} rotors from CA_ROTOR*, MC_AIRMODE "
                  f"{int(log.params.get('MC_AIRMODE'))}")
    return stage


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


MOTOR_FUNCTION_FIRST = 101
"""PX4 output function of motor 1 (PWM_MAIN_FUNCn, UAVCAN_EC_FUNCn)."""


def motor_channels(params: Px4Parameters, prefix: str, count: int) -> dict[int, int]:
    """Motor index -> zero-based channel from ``{prefix}FUNCn`` parameters (motor functions only)."""
    out = {}
    for name, value in params.initial.items():
        tail = name[len(prefix) + 4:]
        if name.startswith(prefix + "FUNC") and tail.isdigit():
            motor = int(value) - MOTOR_FUNCTION_FIRST
            if 0 <= motor < count:
                out[motor] = int(tail) - 1
    return out


def protocol(params: Px4Parameters, pwm_motors: dict[int, int]) -> str | None:
    """The motor output protocol where it is not PWM (``DShot``, ``UAVCAN``), else None."""
    timers = [v for k, v in params.initial.items() if k.startswith("PWM_MAIN_TIM") and k[12:].isdigit()]
    if params.has("DSHOT_CONFIG") and params.get("DSHOT_CONFIG") > 0 or any(v <= -2 for v in timers):
        return "DShot"
    if not pwm_motors and motor_channels(params, "UAVCAN_EC_", 12):
        return "UAVCAN"
    return None


def output_stage(log: LogView) -> Stage:
    """motors -> outputs (v1.13 and later): PWM replayed from the logged actuator_motors."""
    from flightlab.control.px4.output import motor_to_pwm, thrust_curve
    from flightlab.io.assemble import choose_pwm_instance

    stage = Stage("output", "actuator_outputs")
    am = log.table("actuator_motors")
    outputs = log.topics.get("actuator_outputs", [])
    if am is None or not outputs:
        stage.note = "inputs not logged: " + ("actuator_motors" if am is None else "actuator_outputs")
        return stage
    n = motor_count(log)
    channels = motor_channels(log.params, "PWM_MAIN_", n)
    kind = protocol(log.params, channels)
    if kind:
        stage.note = f"not compared (protocol): motors driven by {kind}"
        return stage
    if len(channels) < n:
        stage.note = f"not compared: PWM_MAIN_FUNCn assign {len(channels)} of {n} motors"
        return stage
    instance, reason, _ = choose_pwm_instance(outputs, log.params.initial)
    if instance is None:
        stage.note = f"not compared: no actuator_outputs instance in PWM range ({reason})"
        return stage
    out = outputs[instance]
    out_t = stamps(out)
    am_pub, am_u = stamps(am), vec(am, "control", n)
    held, idx = hold(am_pub, am_u, out_t)
    period = gyro_period_us(stamps(am, "timestamp_sample")) if "timestamp_sample" in am else 0.0
    same = (idx >= 0) & (out_t - am_pub[np.maximum(idx, 0)] <= period)
    interp = np.column_stack([np.interp(out_t, am_pub, am_u[:, i]) for i in range(n)])
    u = np.where(same[:, None], held, interp)
    order = [channels[m] for m in range(n)]
    pick = lambda family: np.column_stack([log.params.at(f"{family}{c + 1}", out_t) for c in order])  # noqa: E731
    reversed_mask = (int(log.params.get("PWM_MAIN_REV")) >> np.array(order)) & 1 if log.params.has("PWM_MAIN_REV") \
        else np.zeros(n, dtype=int)
    reversible = np.asarray(am.get("reversible_flags", np.zeros(len(am_pub))), dtype=np.int64)
    rev_bits, _ = hold(am_pub, reversible.astype(np.float64), out_t)
    rev = ((np.nan_to_num(rev_bits).astype(np.int64)[:, None] >> np.arange(n)) & 1).astype(bool)
    x = thrust_curve(u, log.params.at("THR_MDL_FAC", out_t)[:, None])
    pwm = motor_to_pwm(x, pick("PWM_MAIN_MIN"), pick("PWM_MAIN_MAX"), pick("PWM_MAIN_DIS"), rev,
                       reversed_mask.astype(bool))
    logged = np.column_stack([np.asarray(out[f"output[{c}]"], dtype=np.float64) for c in order])
    air = log.in_air(out_t) & (idx >= 0)
    compare_channels(stage, log.seconds(out_t), pwm, logged, [f"motor_{m + 1}" for m in range(n)], air, same)
    stage.note = (f"actuator_outputs instance {instance}: {share(same, air)} of the in-air samples published in the "
                  f"cycle of a logged actuator_motors sample (the others: motors interpolated linearly in time, "
                  f"in all_samples); THR_MDL_FAC {log.params.get('THR_MDL_FAC'):g}")
    return stage


FAILURE_FLAGS = ("fd_roll", "fd_pitch", "fd_alt", "fd_ext", "fd_arm_escs", "fd_battery", "fd_imbalanced_prop",
                 "fd_motor")


FAILURE_BITS = ("roll", "pitch", "alt", "ext", "arm_esc", "battery", "imbalanced_prop", "motor")
"""Bits of vehicle_status.failure_detector_status (firmware before failure_detector_status had a topic)."""


def causes(log: LogView, t0_s: float, t1_s: float) -> list[str]:
    """What the log says about the span [t0, t1) [s]: failure detector flags, allocator saturation,
    parameter changes."""
    lo, hi = log.t0_us + int(t0_s * 1e6), log.t0_us + int(t1_s * 1e6)
    found = []
    fd = log.table("failure_detector_status")
    if fd is not None:
        rows = (stamps(fd) >= lo) & (stamps(fd) < hi)
        flags = [f for f in FAILURE_FLAGS if f in fd and np.any(np.asarray(fd[f])[rows])]
        mask = int(np.bitwise_or.reduce(np.asarray(fd["motor_failure_mask"], dtype=np.int64)[rows])) \
            if "motor_failure_mask" in fd and rows.any() else 0
        if flags or mask:
            found.append("failure detector: " + ", ".join(flags) + (f" (motor mask {mask:#x})" if mask else ""))
    vs = log.table("vehicle_status")
    if vs is not None and "failure_detector_status" in vs:
        rows = (stamps(vs) >= lo) & (stamps(vs) < hi)
        bits = int(np.bitwise_or.reduce(np.asarray(vs["failure_detector_status"], dtype=np.int64)[rows])) \
            if rows.any() else 0
        named = [name for bit, name in enumerate(FAILURE_BITS) if bits & (1 << bit)]
        if named:
            found.append("vehicle_status failure detector: " + ", ".join(named))
    cas = log.table("control_allocator_status")
    if cas is not None and "torque_setpoint_achieved" in cas:
        rows = (stamps(cas) >= lo) & (stamps(cas) < hi)
        missed = np.asarray(cas["torque_setpoint_achieved"])[rows] == 0
        if missed.any():
            found.append(f"allocator saturated: torque not achieved in {missed.mean():.0%} of its samples")
    for t, name, value in log.params.changed_between(lo, hi):
        found.append(f"parameter {name} set to {value:g} at {(t - log.t0_us) * 1e-6:.1f} s")
    return found


def add_findings(log: LogView, stage: Stage, goal: float | dict) -> None:
    """Name what the log shows in each channel's worst segment where it is more than twice the goal."""
    for name, c in stage.channels.items():
        limit = goal[name] if isinstance(goal, dict) else goal
        if c.worst_nrmse > 2 * limit:
            said = causes(log, c.worst_t, c.worst_t + SEGMENT_S)
            stage.findings.append(f"{name} diverges at {c.worst_t:.1f}-{c.worst_t + SEGMENT_S:.1f} s "
                                  f"(segment NRMSE {c.worst_nrmse:.1%}): " + ("; ".join(said) or "the log names no cause"))


@dataclass
class Px4Replay:
    """Every stage's comparison for one log.

    Attributes
    ----------
    source : str
    version : str
        Firmware version the log names (``v1.15.1``), or ``unknown``.
    stages : list of Stage
    """

    source: str
    version: str
    stages: list[Stage]

    def summary(self) -> dict:
        """JSON-ready figures of every stage and channel."""
        def channels(d):
            return {k: vars(v) for k, v in d.items()}
        return {"source": self.source, "controller": "px4", "firmware": self.version,
                "goals": GOALS,
                "stages": {s.name: {"compared_with": s.compared_with, "note": s.note, "findings": s.findings,
                                    "channels": channels(s.channels), "all_samples": channels(s.all_samples)}
                           for s in self.stages}}

    def text(self) -> str:
        """The stage table: one line per stage and channel, notes and findings below each stage."""
        lines = [f"{self.source}: PX4 {self.version}, stage-by-stage replay (in-air samples with logged inputs)",
                 f"{'stage':<11} {'channel':<8} {'samples':>7} {'NRMSE':>8} {'RMSE':>10} {'corr':>7} "
                 f"{'worst at [s]':>12} {'worst NRMSE':>11}"]
        for s in self.stages:
            for name, c in s.channels.items():
                lines.append(f"{s.name:<11} {name:<8} {c.samples:>7} {c.nrmse:>8.2%} {c.rmse:>10.4g} "
                             f"{c.correlation:>7.4f} {c.worst_t:>12.1f} {c.worst_nrmse:>11.2%}")
            lines.append(f"{s.name:<11} {'':<8} {s.note}")
            lines.extend(f"{s.name:<11} {'':<8} finding: {f}" for f in s.findings)
        return "\n".join(lines)


def replay_px4(path: str | Path) -> Px4Replay:
    """Replay PX4's cascade on a ULog file, stage by stage.

    Raises
    ------
    LogFormatError, MissingDataError
        As :func:`log_view`.
    """
    log = log_view(path)
    stages = []
    for func in (attitude_stage, rate_stage, allocation_stage, output_stage):
        stage = func(log)
        add_findings(log, stage, GOALS[stage.name])
        stages.append(stage)
    return Px4Replay(str(path), version_text(log.version), stages)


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


AUTO_NAV_STATES = frozenset({3, 4, 5, 6, 7, 8, 9, 12, 17, 18, 19, 20})
"""vehicle_status.nav_state values of PX4's auto modes (mission, loiter, RTL, land, takeoff ...)."""


def auto_mode(log: LogView, t_us: np.ndarray) -> np.ndarray:
    """Whether the vehicle was in an auto mode at each time (false where vehicle_status is not logged)."""
    vs = log.table("vehicle_status")
    if vs is None or "nav_state" not in vs:
        return np.zeros(len(t_us), dtype=bool)
    state, idx = hold(stamps(vs), np.asarray(vs["nav_state"], dtype=np.float64), t_us)
    return (idx >= 0) & np.isin(state, list(AUTO_NAV_STATES))


def attitude_stage(log: LogView) -> Stage:
    """attitude -> rates: vehicle_rates_setpoint replayed from the logged attitude and its setpoint."""
    from flightlab.control.px4.attitude import legacy_yaw_weight, rates_setpoint

    stage = Stage("attitude", "vehicle_rates_setpoint")
    att, asp, rsp = log.table("vehicle_attitude"), log.table("vehicle_attitude_setpoint"), log.table("vehicle_rates_setpoint")
    missing = [n for n, t in (("vehicle_attitude", att), ("vehicle_attitude_setpoint", asp),
                              ("vehicle_rates_setpoint", rsp)) if t is None]
    if not missing and "q_d[0]" not in asp:
        missing.append("vehicle_attitude_setpoint.q_d")
    if missing:
        stage.note = "inputs not logged: " + ", ".join(missing)
        return stage
    t = stamps(rsp)
    att_t, asp_t = stamps(att), stamps(asp)
    q, q_fresh = quaternion_in_force(att_t, quaternions(att, "q"), t, publication_period_us(log))
    q_d, qd_fresh = quaternion_in_force(asp_t, quaternions(asp, "q_d"), t, gyro_period_us(asp_t))
    yawspeed, _ = hold(asp_t, np.asarray(asp.get("yaw_sp_move_rate", np.full(len(asp_t), np.nan)), dtype=np.float64), t)
    p = log.params
    gains = np.column_stack([p.at(n, t) for n in ("MC_ROLL_P", "MC_PITCH_P", "MC_YAW_P")])
    if p.has("MC_YAW_WEIGHT"):
        weight = p.at("MC_YAW_WEIGHT", t)
        law = "yaw weight MC_YAW_WEIGHT"
    else:
        weight, gains = legacy_yaw_weight(gains)
        law = "yaw weight from MC_YAW_P / mean(MC_ROLL_P, MC_PITCH_P) (firmware before MC_YAW_WEIGHT)"
    if p.has("MC_YAW_FF"):
        yawspeed = yawspeed * p.at("MC_YAW_FF", t)
    rate_max = np.radians(p.per_axis("MC_{}RATE_MAX", t))
    auto = auto_mode(log, t)
    if p.has("MC_YAWRAUTO_MAX") and auto.any():
        # before v1.11 mc_att_control limited yaw to MC_YAWRAUTO_MAX in auto modes
        rate_max[:, 2] = np.where(auto, np.radians(p.at("MC_YAWRAUTO_MAX", t)), rate_max[:, 2])
        law += "; yaw limited to MC_YAWRAUTO_MAX in auto modes"
    replayed = rates_setpoint(q, q_d, yawspeed, gains, weight, rate_max)
    logged = np.column_stack([np.asarray(rsp[a], dtype=np.float64) for a in AXES])
    air = log.in_air(t) & np.isfinite(q).all(axis=1) & np.isfinite(q_d).all(axis=1)
    exact = q_fresh & qd_fresh
    compare_channels(stage, log.seconds(t), replayed, logged, AXES, air, exact)
    stage.note = (f"{share(exact, air)} of the in-air rates setpoints follow a logged attitude and attitude "
                  f"setpoint (the others: quaternions interpolated between logged samples, in all_samples); {law}")
    return stage
