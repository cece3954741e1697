"""One run's row of the run table: its metrics, its group and where the group came from."""
from __future__ import annotations

from pathlib import Path, PurePosixPath

from flightlab.analysis.control_metrics import controller_metrics
from flightlab.analysis.metrics import flight_metrics
from flightlab.analysis.window import TAKEOFF_MODES, Window
from flightlab.errors import FlightlabError
from flightlab.flight import Flight

PAIR_KEYS = ("flightlab_pair_id", "flightlab_seed")
"""Log info keys that identify run i of a paired campaign, in order of preference."""


def pair_columns(info: dict) -> dict[str, object]:
    """``pair_key``, ``pair_id``, ``conditions``, ``scenario`` and ``airframe`` of a log from its
    info fields (None if absent)."""
    key = next((k for k in PAIR_KEYS if k in info), None)
    return {"pair_key": key, "pair_id": None if key is None else str(info[key]),
            "conditions": info.get("flightlab_conditions"),
            **{k: None if info.get(f"flightlab_{k}") is None else str(info[f"flightlab_{k}"])
               for k in ("scenario", "airframe")}}


def crashed_at(info: dict) -> float | None:
    """When the flight crashed [s from its start], from the simulator's ``flightlab_crashed_at``
    info field; None when it flew the whole mission or the log does not say."""
    value = info.get("flightlab_crashed_at")
    try:
        return None if value is None or str(value) == "none" else float(value)
    except ValueError:
        return None


def label_of(name: str, controller: str | None, manifest: dict[str, str]) -> tuple[str, str]:
    """Group label of the log at ``name`` (POSIX path below the root) and where it came from:
    the log's metadata, the manifest (by file name, then by path), or the sub-folder."""
    if controller is not None and str(controller):
        return str(controller), "log metadata"
    relative = PurePosixPath(name)
    for key in (relative.name, str(relative)):
        if key in manifest:
            return str(manifest[key]), "manifest"
    if len(relative.parts) > 1:
        return relative.parts[0], "sub-folder"
    return "unlabelled", "none"


def group_of(path: Path, root: Path, controller: str | None, manifest: dict[str, str]) -> tuple[str, str]:
    """:func:`label_of` for a file below a local folder."""
    return label_of(Path(path).relative_to(root).as_posix(), controller, manifest)


def flight_row(flight: Flight, name: str, manifest: dict[str, str], window: Window,
               cache_dir: Path | None = None) -> dict:
    """The run-table row of a flight read from ``name``, or FlightlabError saying why it has none
    (the replays its controller metrics need are kept in ``cache_dir``)."""
    meta = flight.meta
    if not meta.is_quadrotor:
        fix = ""
        if meta.mapping and meta.vehicle_type == "unknown":
            fix = (f": the log states no vehicle type; add vehicle = \"quadrotor\" at the top level of the mapping "
                   f"{meta.mapping} (docs/mcap-mapping.md)")
        raise FlightlabError(name, f"not a quadrotor ({meta.vehicle_type}){fix}")
    if window.kind == "reference" and not meta.reference_segments:
        raise FlightlabError(name, "no position-setpoint segment to evaluate tracking over")
    metrics = flight_metrics(flight, window)
    if not metrics["window_s"] and crashed_at(meta.info) is None:   # a crashed run is counted as such
        inside = (" (its reference lies inside PX4's take-off modes)"
                  if window.kind == "reference" and any(m.name in TAKEOFF_MODES for m in meta.modes) else "")
        raise FlightlabError(name, "the evaluation window holds no samples" + inside)
    group, source = label_of(name, meta.controller, manifest)
    return {"file": name, "group": group, "label_source": source,
            "sha256": meta.sha256, "mapping": meta.mapping, **pair_columns(meta.info),
            "crashed_at": crashed_at(meta.info), **metrics, **controller_metrics(flight, window, cache_dir=cache_dir)}

