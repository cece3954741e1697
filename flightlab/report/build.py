"""Build the comparison report: analysis, figures 2-13 and Table 2, into one HTML file."""
from __future__ import annotations

import sys
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

import flightlab
from flightlab.analysis.compare import Analysis, analyse, require_runs
from flightlab.analysis.window import Window
from flightlab.atomic import write_atomic
from flightlab.io.cache import load_cached
from flightlab.report import figures as F

KNOWN_CONTROLLERS = ("bs-smc", "pd")
CONTROLLER_PHRASE = {"bs-smc": "the BS and SM controllers", "pd": "a PD controller"}
PAPER_FIGURES = (
    ("positions", "Position in the x, y and z axes applying {ctrl}."),
    ("velocities", "Velocities of the vehicle during the mission ({ctrl})."),
    ("path", "Trajectory x vs y during the task, applying {ctrl}."),
    ("errors", "Signal of errors during the tracking of the trajectory ({ctrl})."),
    ("attitude", "Attitude of the vehicle during the mission ({ctrl})."),
    ("controls", "Control signals in percent for altitude, pitch, yaw and roll ({ctrl})."),
)
"""The paper's figure sequence per controller: Fig. 2-7 for the first group, 8-13 for the second."""


@dataclass
class FigureSpec:
    """One figure to render: what to draw and how to caption it."""

    key: str
    label: str
    caption: str
    kind: str
    quantity: str = ""
    groups: list[F.Group] = field(default_factory=list)
    data: Any = None


def render(spec: FigureSpec) -> tuple[str, str]:
    """(key, inline SVG) of a figure spec (runs in a worker process)."""
    if spec.kind == "series":
        fig = F.time_series_figure(spec.groups, spec.quantity)
    elif spec.kind == "path":
        fig = F.path_figure(spec.groups)
    elif spec.kind == "iae":
        fig = F.iae_distribution_figure(spec.data)
    else:
        fig = F.replay_pwm_figure(spec.data)
    return spec.key, F.to_svg(fig, salt=spec.key)


def group_order(labels) -> list[str]:
    """BS+SMC first, PD second (the paper's order), other labels after, alphabetically."""
    known = [g for g in KNOWN_CONTROLLERS if g in labels]
    return known + sorted(g for g in labels if g not in KNOWN_CONTROLLERS)


def median_run(frame: pd.DataFrame) -> str:
    """File of the run whose total IAE (x + y + z) is the median (the lower one for even counts)."""
    total = frame[["iae_paper_x", "iae_paper_y", "iae_paper_z"]].sum(axis=1).to_numpy()
    order = np.argsort(total, kind="stable")
    return str(frame["file"].iloc[order[(len(order) - 1) // 2]])


def mappings_used(runs: pd.DataFrame) -> list[str]:
    """The channel mapping files the analysed runs were read with."""
    return sorted({m for m in runs.get("mapping", pd.Series(dtype=object)).dropna()})


@dataclass
class ReportData:
    """Everything the HTML page shows."""

    analysis: Analysis
    groups: list[F.Group]
    figures: list[FigureSpec]
    svgs: dict[str, str]
    replays: dict[str, dict]
    provenance: dict[str, Any]


def collect_groups(analysis: Analysis, root: Path, cache_dir: Path | None, mapping: Path | None = None):
    """Plot tables per group, the representative runs, and the settings the logs carry."""
    groups, settings = [], {}
    flights = {}
    for label in group_order(analysis.runs["group"].unique()):
        frame = analysis.runs[analysis.runs.group == label]
        runs = []
        for name in frame["file"]:
            flight = load_cached(root / name, cache_dir, mapping)
            flights[name] = flight
            runs.append(F.Run(name, F.plot_table(flight.table())))
            sim = {k[len("flightlab_"):]: v for k, v in flight.meta.info.items() if k.startswith("flightlab_")}
            if sim:
                settings.setdefault(label, set()).add(
                    ", ".join(f"{k}={v}" for k, v in sorted(sim.items()) if k not in ("seed", "crashed_at")))
        groups.append(F.Group(label, runs, median_run(frame)))
    return groups, flights, {k: sorted(v) for k, v in settings.items()}


def figure_specs(groups: list[F.Group], runs: pd.DataFrame, replays: dict[str, Any]) -> list[FigureSpec]:
    """Figures 2-13 (six per group), the overlays, the IAE distribution and the replay figures."""
    specs = []
    for gi, group in enumerate(groups):
        ctrl = CONTROLLER_PHRASE.get(group.label, f"controller group {group.label}")
        for k, (quantity, caption) in enumerate(PAPER_FIGURES):
            number = 2 + 6 * gi + k
            kind = "path" if quantity == "path" else "series"
            specs.append(FigureSpec(f"fig-{number}", f"Figure {number}",
                                    caption.format(ctrl=ctrl) + f" Bold: {group.representative} (median IAE); "
                                    f"thin: the other {len(group.runs) - 1} runs.", kind, quantity, [group]))
    if len(groups) > 1:
        for quantity, caption in PAPER_FIGURES:
            kind = "path" if quantity == "path" else "series"
            specs.append(FigureSpec(f"overlay-{quantity}", f"Overlay: {quantity}",
                                    f"{quantity.capitalize()}: the median-IAE run of each controller group.",
                                    kind, quantity, groups))
    if not runs.empty:
        specs.append(FigureSpec("iae-distribution", "IAE across runs",
                                "IAE per axis and run (sum of |e_k| at 100 Hz), box and individual runs per group.",
                                "iae", data=runs[["group", "iae_paper_x", "iae_paper_y", "iae_paper_z"]]))
    for label, result in replays.items():
        specs.append(FigureSpec(f"replay-{label}", f"Replay: {label}",
                                f"Motor PWM of {result['run']}: logged and rebuilt by replaying "
                                f"{result['controller']} offline. {result['note']}.", "replay",
                                data=result["plot"]))
    return specs


@dataclass
class _ReplayPlot:
    table: pd.DataFrame


def replay_groups(groups: list[F.Group], flights: dict) -> dict[str, dict]:
    """Replay each group's representative run with the group's controller (bs-smc for other labels)."""
    from flightlab.analysis.replay import replay

    out = {}
    for group in groups:
        controller = group.label if group.label in KNOWN_CONTROLLERS else "bs-smc"
        try:
            result = replay(flights[group.representative], controller)
        except flightlab.FlightlabError:
            continue
        step = int(round(100 / F.PLOT_RATE_HZ))
        out[group.label] = {"run": group.representative, "controller": controller, "note": result.note,
                            "summary": result.summary(), "plot": _ReplayPlot(result.table.iloc[::step])}
    return out


def default_report_path(folder: str | Path) -> Path:
    """``reports/<folder name>-report.html``, relative to the current folder."""
    return Path("reports") / f"{Path(folder).resolve().name}-report.html"


def build_report(folder: str | Path = "sample_logs", output: str | Path | None = None,
                 manifest: str | Path | None = None, window: Window = Window(),
                 cache_dir: Path | None = None, jobs: int | None = None,
                 progress: Callable[[str, int, int], None] | None = None,
                 command_line: str | None = None, mapping: str | Path | None = None) -> Path:
    """Analyse a folder and write the HTML report.

    Parameters
    ----------
    folder : str or Path
        Logs to compare (searched recursively).
    output : str or Path, optional
        HTML file (default :func:`default_report_path`).
    manifest, window, cache_dir, jobs
        As for :func:`flightlab.analysis.compare.analyse`.
    progress : callable, optional
        ``progress(stage, done, total)`` as the work advances.
    command_line : str, optional
        Shown under provenance (default: this process's arguments).
    mapping : str or Path, optional
        MCAP channel mapping (default: each folder's ``flightlab-mapping.toml``); named under provenance.

    Returns
    -------
    Path
        The report written.

    Raises
    ------
    MissingDataError
        No log in the folder could be analysed.
    """
    from flightlab.report.html import render_html

    root = Path(folder)
    output = Path(output) if output else default_report_path(root)
    step = progress or (lambda *_: None)
    mapping = Path(mapping) if mapping is not None else None
    analysis = require_runs(analyse(root, manifest, window, cache_dir=cache_dir, jobs=jobs, mapping=mapping), root)
    step("analysed", 1, 3)
    groups, flights, settings = collect_groups(analysis, root, cache_dir, mapping) if not analysis.runs.empty else ([], {}, {})
    replays = replay_groups(groups, flights)
    step("replayed", 2, 3)
    specs = figure_specs(groups, analysis.runs, replays)
    svgs: dict[str, str] = {}
    workers = min(jobs or 2, len(specs))
    if workers > 1 and len(specs) > 4:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            for done, (key, svg) in enumerate(pool.map(render, specs), start=1):
                svgs[key] = svg
                step("figures", done, len(specs))
    else:
        for done, spec in enumerate(specs, start=1):
            key, svg = render(spec)
            svgs[key] = svg
            step("figures", done, len(specs))
    provenance = {
        "flightlab_version": flightlab.__version__,
        "generated_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "command_line": command_line if command_line is not None else " ".join(sys.argv),
        "folder": str(root),
        "settings": settings,
        "mappings": mappings_used(analysis.runs),
    }
    data = ReportData(analysis, groups, specs, svgs, replays, provenance)
    html = render_html(data)
    return write_atomic(output, lambda p: p.write_text(html, encoding="utf-8"))
