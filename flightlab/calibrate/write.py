"""The calibrated campaign: the ``paper-outdoor`` preset with each identified value in place,
its source segment and interval in the comment; every other value stays, named as a default."""
from __future__ import annotations

import re
from importlib import resources
from pathlib import Path

from flightlab.calibrate import BASE, SECTIONS
from flightlab.calibrate.identify import LogCalibration, best_per_key
from flightlab.calibrate.quantity import Quantity


def _value(q: Quantity) -> str:
    return f"{q.value:.6g}"  # a constant applies to every axis or motor of its key


def campaign_text(results: list[LogCalibration], name: str, sections: tuple[str, ...] = SECTIONS) -> str:
    """TOML text of the calibrated campaign (accepted by ``flightlab simulate --campaign``).

    Parameters
    ----------
    results : list of LogCalibration
        One per log.
    name : str
        The campaign's name.
    sections : tuple of str
        The sections (of :data:`SECTIONS`) that take calibrated values; the others keep the base
        preset's whole, e.g. ``("imu", "baro", "gps")`` for the calibrated sensors on the paper's vehicle.
    """
    base = resources.files("flightlab.campaign").joinpath(f"presets/{BASE}.toml").read_text(encoding="utf-8")
    best = {key: q for key, q in best_per_key(results).items() if key.split(".")[0] in sections}
    logs = ", ".join(Path(r.log).name + (" (simulated)" if r.simulated else "") for r in results)
    kept = [s for s in SECTIONS if s not in sections]
    head = [f"# Calibrated from {logs} by flightlab calibrate; values without a calibration comment are",
            f"# the {BASE} defaults. Each calibrated value: its 95 % interval and source segment."]
    if kept:
        head.append(f"# Calibrated sections: {', '.join(sections)}; {', '.join(kept)} kept whole from {BASE}.")
    head += [f'name = "{name}"', f'description = "Calibrated from {logs}"']
    lines, section = [], ""
    for line in base.splitlines():
        if re.match(r"^(name|description) = ", line) or (line.startswith("#") and not section):
            continue
        header = re.match(r"^\[(\w+)\]", line)
        if header:
            section = header.group(1)
            lines.append(line)
            lines += _new_keys(best, section, base)
            continue
        key = re.match(r"^(\w+) = ", line)
        full = f"{section}.{key.group(1)}" if key else ""
        lines.append(_line(best[full]) if full in best else line)
    unsupported = sorted({f"{u.key} ({u.name}: {u.reason})" for r in results for u in r.unsupported if u.key
                          and u.key not in best and u.key.split(".")[0] in sections})
    tail = [""] + [f"# default kept, {u}" for u in unsupported]
    return "\n".join(head + lines + tail) + "\n"


def _new_keys(best: dict[str, Quantity], section: str, base: str) -> list[str]:
    """Lines of calibrated keys of ``section`` that the base preset does not set (``motor_tau``)."""
    body = base.split(f"[{section}]")[1].split("\n[")[0]
    return [_line(q) for key, q in best.items()
            if key.split(".")[0] == section and not re.search(rf"^{key.split('.')[1]} = ", body, re.M)]


def _line(q: Quantity) -> str:
    bound = {"<=": "upper bound, ", ">=": "lower bound, "}.get(q.bound, "")
    return (f"{q.key.split('.')[1]} = {_value(q)}  # calibrated: {q.name} {q.value:.4g} {q.unit} "
            f"[{q.ci[0]:.3g}, {q.ci[1]:.3g}], {bound}{q.source}")
