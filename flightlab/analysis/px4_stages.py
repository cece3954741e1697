"""The inner four stages of PX4's multicopter cascade, each fed its logged inputs and compared with its
logged output (flightlab.analysis.px4_replay, docs/px4-replay.md)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from flightlab.analysis.px4_log import (LogView, auto_mode, battery_scale, gyro_period_us, hold, match_samples,
                                        publication_period_us, quaternion_in_force, quaternions, setpoint_in_force, spans,
                                        stamps, vec)
from flightlab.control.px4.params import Px4Parameters
from flightlab.control.px4.rate import I_FACTOR_RATE, RateGains, integrator_step, lowpass_gain, rate_torque


SEGMENT_S = 1.0
"""Length [s] of the segments the worst one is picked from."""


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
    matched : float or None
        Share of the in-air samples whose inputs were all logged (None where the stage did not run).
    series : dict
        Channel name -> (time [s], replayed, logged) over every in-air sample, for charts.
    """

    name: str
    compared_with: str
    channels: dict[str, ChannelFit] = field(default_factory=dict)
    all_samples: dict[str, ChannelFit] = field(default_factory=dict)
    note: str = ""
    findings: list[str] = field(default_factory=list)
    matched: float | None = None
    series: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = field(default_factory=dict)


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


def share(mask: np.ndarray, within: np.ndarray) -> str:
    """``mask``'s share of the ``within`` samples, as a percentage."""
    n = int(within.sum())
    return f"{(mask & within).sum() / n:.1%}" if n else "0%"


def compare_channels(stage: Stage, t: np.ndarray, replayed: np.ndarray, logged: np.ndarray, names, air: np.ndarray,
                     exact: np.ndarray) -> None:
    """Fill a stage's figures: ``channels`` over in-air samples with logged inputs (``exact``),
    ``all_samples`` over every in-air sample; keep the in-air series and the matched share."""
    stage.matched = float((air & exact).sum() / air.sum()) if air.any() else 0.0
    for i, name in enumerate(names):
        for target, mask in ((stage.channels, air & exact), (stage.all_samples, air)):
            result = fit(replayed[mask, i], logged[mask, i], t[mask])
            if result:
                target[name] = result
        stage.series[name] = (t[air], replayed[air, i], logged[air, i])


def attitude_stage(log: LogView) -> Stage:
    """attitude -> rates: vehicle_rates_setpoint replayed from the logged attitude and its setpoint."""
    from flightlab.control.px4.attitude import legacy_yaw_weight, rates_setpoint

    stage = Stage("attitude", "vehicle_rates_setpoint")
    (att, asp, rsp), missing = log.tables("vehicle_attitude", "vehicle_attitude_setpoint", "vehicle_rates_setpoint")
    if not missing and "q_d[0]" not in asp:
        missing.append("vehicle_attitude_setpoint.q_d")
    if missing:
        stage.note = "inputs not logged: " + ", ".join(missing)
        return stage
    t = stamps(rsp)
    att_t, asp_t = stamps(att), stamps(asp)
    q, q_fresh = quaternion_in_force(att_t, quaternions(att, "q"), t, publication_period_us(att_t))
    q_d, qd_fresh = quaternion_in_force(asp_t, quaternions(asp, "q_d"), t, publication_period_us(asp_t))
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


def rate_stage(log: LogView) -> Stage:
    """rates -> torque: vehicle_torque_setpoint (v1.13 and later) or actuator_controls_0 (before)
    replayed from the logged gyro, rates setpoint and integrator."""
    tq = log.table("vehicle_torque_setpoint")
    legacy = tq is None and log.table("actuator_controls_0") is not None
    out_topic, out_field = ("actuator_controls_0", "control") if legacy else ("vehicle_torque_setpoint", "xyz")
    stage = Stage("rate", out_topic)
    (av, out, sp, st), missing = log.tables("vehicle_angular_velocity", out_topic, "vehicle_rates_setpoint",
                                            "rate_ctrl_status")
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
                                       k_pub, publication_period_us(stamps(sp)))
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


def motor_count(log: LogView) -> int:
    return int(log.params.get("CA_ROTOR_COUNT"))


def allocation_stage(log: LogView) -> Stage:
    """allocation -> motors (v1.13 and later): actuator_motors replayed from the logged torque and thrust."""
    from flightlab.control.px4.allocation import allocate, effectiveness, mixing_matrix, rotor_geometry

    stage = Stage("allocation", "actuator_motors")
    tq, th, am = log.table("vehicle_torque_setpoint"), log.table("vehicle_thrust_setpoint"), log.table("actuator_motors")
    missing = [n for n, t in (("vehicle_torque_setpoint", tq), ("vehicle_thrust_setpoint", th),
                              ("actuator_motors", am)) if t is None or "timestamp_sample" not in t]
    if am is None and log.table("actuator_controls_0") is not None:
        stage.note = mixer_era(log)
        return stage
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
    """The motor output protocol where it is not PWM (``DShot``, ``UAVCAN``), else None: DSHOT_CONFIG
    or a DShot timer rate (PWM_MAIN_TIMn <= -2), UAVCAN_EC_FUNCn motors, or (mixer era) UAVCAN_ENABLE
    3 (ESCs) without PWM motor functions."""
    timers = [v for k, v in params.initial.items() if k.startswith("PWM_MAIN_TIM") and k[12:].isdigit()]
    if params.has("DSHOT_CONFIG") and params.get("DSHOT_CONFIG") > 0 or any(v <= -2 for v in timers):
        return "DShot"
    if not pwm_motors and (motor_channels(params, "UAVCAN_EC_", 12) or
                           params.has("UAVCAN_ENABLE") and params.get("UAVCAN_ENABLE") >= 3):
        return "UAVCAN"
    return None


def mixer_era(log: LogView) -> str:
    """Why a log of the mixer era (actuator_controls_0, no actuator_motors) is not replayed past the
    rate stage: its geometry is a mixer file, not a parameter."""
    autostart = int(log.params.get("SYS_AUTOSTART")) if log.params.has("SYS_AUTOSTART") else "unknown"
    return (f"not compared: mixer era (actuator_controls_0, no actuator_motors); the geometry is the mixer "
            f"file of SYS_AUTOSTART {autostart}, not a parameter")


def output_stage(log: LogView) -> Stage:
    """motors -> outputs (v1.13 and later): PWM replayed from the logged actuator_motors."""
    from flightlab.control.px4.output import motor_to_pwm, thrust_curve
    from flightlab.io.assemble import choose_pwm_instance

    stage = Stage("output", "actuator_outputs")
    am = log.table("actuator_motors")
    outputs = log.topics.get("actuator_outputs", [])
    n = motor_count(log)
    channels = motor_channels(log.params, "PWM_MAIN_", n)
    kind = protocol(log.params, channels)
    if kind and outputs:
        stage.note = f"not compared (protocol): motors driven by {kind}"
        return stage
    if am is None and outputs and log.table("actuator_controls_0") is not None:
        stage.note = mixer_era(log)
        return stage
    if am is None or not outputs:
        stage.note = "inputs not logged: " + ("actuator_motors" if am is None else "actuator_outputs")
        return stage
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
