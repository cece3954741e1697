"""Turn raw PX4 topic tables into a :class:`~flightlab.flight.Flight`.

Both readers (ULog and MCAP) reduce a file to ``{topic: [instance tables]}`` with
field names spelled as in :mod:`flightlab.io.px4` and a ``timestamp`` field in
microseconds; this module does the rest once: stream selection, frame conversion,
the choice of the PWM outputs, modes, reference segments and warnings.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from datetime import datetime, timezone
from typing import Any

import numpy as np

from flightlab.errors import MissingDataError
from flightlab.flight import HOLD_LIMIT_S, Columns, Flight, FlightMeta, ModeSegment
from flightlab.io.metadata import clean_metadata
from flightlab.io.px4 import (MAV_TYPES, MULTICOPTER_TYPES, NAV_STATES, OUTPUTS_TOPIC,
                              STREAM_MAPS, to_paper_frame)
from flightlab.io.timestamps import as_microseconds, clean_timestamps

TopicTable = Mapping[str, np.ndarray]
"""One topic instance: field name -> samples, including ``timestamp`` [us]."""

PWM_RANGE_US = (800.0, 2200.0)
"""Values outside this range [us] mean an output instance is not PWM."""

UTC_PLAUSIBLE_US = (1_000_000_000_000_000, 4_102_444_800_000_000)
"""GPS UTC times [us] taken as real: 2001-09-09 to 2100-01-01."""

MOTOR_FUNCTION_FIRST = 101
"""PX4 output function number of motor 1 (``PWM_MAIN_FUNCn`` = 101 ... 112)."""


def assemble(
    topics: Mapping[str, list[TopicTable]],
    *,
    source: str,
    fmt: str,
    sha256: str,
    info: dict[str, Any],
    parameters: dict[str, Any],
    warnings: list[str],
    dropouts: list[tuple[int, float]] = (),
    mapping: str | None = None,
    reference_hold_s: float = HOLD_LIMIT_S,
    file_topics: Sequence[str] = (),
    parameter_defaults: dict[str, Any] | None = None,
) -> Flight:
    """Build a Flight from raw topic tables.

    Parameters
    ----------
    topics : mapping
        Canonical PX4 topic name -> list of instance tables (instance 0 first).
    source, fmt, sha256 : str
        File path, format name and content hash for the metadata.
    info, parameters : dict
        The log's info fields and initial parameters.
    warnings : list of str
        Warnings the reader already has (for example truncation).
    dropouts : list of (int, float)
        Logging dropouts as (timestamp [us], duration [ms]).
    mapping : str, optional
        The channel mapping the reader applied (recorded in the metadata).
    reference_hold_s : float
        Reference samples further apart than this [s] split setpoint segments.
    file_topics : sequence of str
        Every topic the file holds, PX4 or not, for the error message when nothing is usable
        (default: the keys of ``topics``).
    parameter_defaults : dict, optional
        The firmware's default parameter values, where the log carries them.

    Raises
    ------
    MissingDataError
        If the log has no position data.
    """
    warnings = list(warnings)
    topics, time_warnings = clean_timestamps(topics)
    info, parameters, meta_warnings = clean_metadata(info, parameters)
    warnings += time_warnings + meta_warnings
    raw = {name: _pick_stream(topics, maps) for name, maps in STREAM_MAPS.items()}
    if raw["position"] is None:
        found = ", ".join(sorted(set(file_topics) | set(topics))) or "none"
        raise MissingDataError(source, f"no position data (vehicle_local_position); topics found: {found}")
    states = [raw[name]["timestamp"] for name in ("position", "attitude") if raw[name] is not None]
    t0_us = int(min(s[0] for s in states))
    t_end_us = int(max(s[-1] for s in states))

    streams: dict[str, Columns] = {}
    for name, table in raw.items():
        if table is None:
            continue
        table, infinite = _flag_infinite(table)
        if infinite:
            warnings.append(f"{name}: {infinite} infinite values set to NaN (damaged data)")
        frame = {"t": (table["timestamp"].astype(np.int64) - t0_us) / 1e6}
        frame.update((k, v) for k, v in table.items() if k != "timestamp")
        streams[name] = to_paper_frame(name, frame)
    if "controls" in streams and "thrust_setpoint" in streams:
        del streams["controls"]

    instance, choice, channels = choose_pwm_instance(topics.get(OUTPUTS_TOPIC, []), parameters)
    if instance is not None:
        table = topics[OUTPUTS_TOPIC][instance]
        pwm = {"t": (table["timestamp"] - t0_us) / 1e6}
        for motor, channel in enumerate(channels, start=1):
            pwm[f"pwm_{motor}"] = table[f"output[{channel}]"].astype(np.float64)
        streams["pwm"] = pwm

    vehicle_type, is_quadrotor, type_warning = _vehicle_type(parameters, topics)
    meta = FlightMeta(
        source=source, format=fmt, sha256=sha256,
        duration_s=(t_end_us - t0_us) / 1e6, t0_us=t0_us,
        vehicle_type=vehicle_type, is_quadrotor=is_quadrotor,
        firmware=info.get("firmware"), hardware=info.get("ver_hw"),
        start_time_utc=_start_time(topics, t0_us),
        controller=info.get("flightlab_controller"),
        output_instance=instance, output_choice=choice,
        dropouts=len(dropouts), dropout_ms=float(sum(d for _, d in dropouts)),
        info=info, parameters=parameters, parameter_defaults=dict(parameter_defaults or {}),
        warnings=list(warnings), mapping=mapping, reference_hold_s=reference_hold_s,
    )
    if "status" in streams:
        meta.modes = _mode_segments(streams["status"], meta.duration_s)
    if "reference" in streams:
        meta.reference_segments = _reference_segments(streams["reference"], reference_hold_s)
    if type_warning:
        meta.warnings.append(type_warning)
    meta.warnings.extend(_validity_warnings(streams["position"]))
    if dropouts:
        meta.warnings.append(f"{len(dropouts)} logging dropouts, {meta.dropout_ms:.0f} ms lost in total")
    if "attitude" not in streams:
        meta.warnings.append("no attitude data: roll, pitch and yaw are NaN")
    if "reference" not in streams:
        meta.warnings.append("no position setpoints: tracking errors cannot be computed")
    elif not meta.reference_segments:
        meta.warnings.append("position setpoints present but never a full x, y, z reference")
    return Flight(meta, streams)


def _pick_stream(topics: Mapping[str, list[TopicTable]], maps) -> dict[str, np.ndarray] | None:
    for m in maps:
        instances = topics.get(m.topic)
        if not instances:
            continue
        table = instances[0]
        if len(table.get("timestamp", ())) == 0:
            continue
        if all(m.fields[r] in table for r in m.required):
            out = {"timestamp": np.asarray(table["timestamp"])}
            for name, fld in m.fields.items():
                if fld in table:
                    out[name] = np.asarray(table[fld])
            return out
    return None


def choose_pwm_instance(
    instances: list[TopicTable], parameters: Mapping[str, Any]
) -> tuple[int | None, str, list[int]]:
    """Choose the ``actuator_outputs`` instance that carries the motors' PWM.

    Motor channels come from ``PWM_MAIN_FUNCn`` (101 = motor 1) where the log has
    them, else the first four channels (quad X). An instance qualifies if those
    channels stay in :data:`PWM_RANGE_US`; among those, one whose outputs vary beats
    a constant one, and one that rests at the disarmed level (<= 1000 us) beats one
    centred like a servo.

    Returns
    -------
    instance : int or None
        Chosen instance, None if no instance qualifies.
    reason : str
        Why, in one line.
    channels : list of int
        Zero-based output channels of motors 1..4.
    """
    functions = {int(k[len("PWM_MAIN_FUNC"):]): int(v) for k, v in parameters.items()
                 if k.startswith("PWM_MAIN_FUNC") and k[len("PWM_MAIN_FUNC"):].isdigit()}
    motor_channels = sorted((f - MOTOR_FUNCTION_FIRST, n - 1) for n, f in functions.items()
                            if MOTOR_FUNCTION_FIRST <= f < MOTOR_FUNCTION_FIRST + 12)
    if len(motor_channels) >= 4:
        channels = [c for _, c in motor_channels[:4]]
        basis = "PWM_MAIN_FUNC" + ",".join(str(c + 1) for c in channels) + " = motors 1-4"
    else:
        channels = [0, 1, 2, 3]
        basis = "channels 1-4 assumed to be motors 1-4 (quad X)"
    if not instances:
        return None, "no actuator_outputs in the log", channels
    scored, notes = [], []
    for i, table in enumerate(instances):
        keys = [f"output[{c}]" for c in channels]
        if not all(k in table for k in keys) or len(table["timestamp"]) < 2:
            notes.append(f"instance {i}: too few samples or channels")
            continue
        values = np.stack([np.asarray(table[k], dtype=np.float64) for k in keys])
        lo, hi = float(np.nanmin(values)), float(np.nanmax(values))
        if hi <= 0:
            notes.append(f"instance {i}: all zero")
            continue
        if lo < PWM_RANGE_US[0] or hi > PWM_RANGE_US[1]:
            notes.append(f"instance {i}: {lo:.0f}-{hi:.0f}, not PWM")
            continue
        varies = float(np.nanmax(np.nanstd(values, axis=1))) > 1.0
        rests_low = lo <= 1000.0
        scored.append(((varies, rests_low, -i), i, lo, hi, varies))
    if not scored:
        return None, "; ".join(notes) or "no actuator_outputs instance in PWM range", channels
    scored.sort(reverse=True)
    _, i, lo, hi, varies = scored[0]
    reason = (f"instance {i} of {len(instances)}: {basis}; {lo:.0f}-{hi:.0f} us"
              f"{'' if varies else ', constant'}")
    if notes:
        reason += " (" + "; ".join(notes) + ")"
    return i, reason, channels


def _vehicle_type(parameters: Mapping[str, Any], topics) -> tuple[str, bool, str | None]:
    mav_type = parameters.get("MAV_TYPE")
    is_vtol = False
    status = topics.get("vehicle_status")
    if status and "is_vtol" in status[0]:
        is_vtol = bool(np.any(np.asarray(status[0]["is_vtol"]) != 0))
    if mav_type is None:
        return ("unknown", False, "vehicle type unknown (no MAV_TYPE parameter)")
    mav_type = int(mav_type)
    name = MAV_TYPES.get(mav_type, f"MAV_TYPE {mav_type}")
    if mav_type == 2 and not is_vtol:
        return name, True, None
    if mav_type in MULTICOPTER_TYPES and not is_vtol:
        return name, False, f"not a quadrotor ({name}): the quadrotor models do not apply"
    return name, False, f"not a multicopter ({name}, MAV_TYPE {mav_type}): the quadrotor models do not apply"


def _start_time(topics, t0_us: int) -> str | None:
    for topic in ("vehicle_gps_position", "sensor_gps"):
        for table in topics.get(topic, []):
            if "time_utc_usec" not in table:
                continue
            utc = as_microseconds(table["time_utc_usec"])
            ok = np.nonzero((utc > UTC_PLAUSIBLE_US[0]) & (utc < UTC_PLAUSIBLE_US[1]))[0]
            if len(ok):
                k = ok[0]
                start = utc[k] - (int(table["timestamp"][k]) - t0_us)
                return datetime.fromtimestamp(start / 1e6, tz=timezone.utc).isoformat(timespec="seconds")
    return None


def _mode_segments(status: Columns, duration: float) -> list[ModeSegment]:
    t = status["t"]
    nav = status["nav_state"]
    starts = np.concatenate([[0], np.nonzero(np.diff(nav))[0] + 1])
    segments = []
    for j, s in enumerate(starts):
        end = t[starts[j + 1]] if j + 1 < len(starts) else duration
        begin = max(float(t[s]), 0.0)
        if end <= 0:
            continue
        segments.append(ModeSegment(begin, float(min(end, duration)), int(nav[s]),
                                    NAV_STATES.get(int(nav[s]), f"nav_state {int(nav[s])}")))
    return segments


def _reference_segments(reference: Columns, hold_s: float) -> list[tuple[float, float]]:
    t = reference["t"]
    full = np.isfinite(np.column_stack([reference[c] for c in ("x_ref", "y_ref", "z_ref")])).all(axis=1)
    segments: list[tuple[float, float]] = []
    start = None
    for k in range(len(t)):
        gap = k > 0 and t[k] - t[k - 1] > hold_s
        if start is not None and (not full[k] or gap):
            segments.append((start, float(t[k - 1])))
            start = None
        if full[k] and start is None:
            start = float(t[k])
    if start is not None:
        segments.append((start, float(t[-1])))
    return [(max(a, 0.0), b) for a, b in segments if b - a >= 1.0 and b > 0]


def _flag_infinite(table: dict[str, np.ndarray]) -> tuple[dict[str, np.ndarray], int]:
    """The table with infinite values set to NaN (the missing-value flag), and how many there were."""
    count = 0
    out = {}
    for key, values in table.items():
        if values.dtype.kind == "f":
            bad = np.isinf(values)
            if bad.any():
                count += int(bad.sum())
                values = np.where(bad, np.nan, values)
        out[key] = values
    return out, count


def _validity_warnings(position: Columns) -> list[str]:
    out = []
    for flag, what in (("xy_valid", "horizontal position"), ("z_valid", "vertical position")):
        if flag in position:
            invalid = 1.0 - float(np.mean(position[flag]))
            if invalid > 0.0:
                extra = " (dead-reckoned; x, y drift and are not trustworthy)" if flag == "xy_valid" else ""
                out.append(f"{what} invalid ({flag} = 0) for {100 * invalid:.0f}% of samples{extra}")
    return out
