"""Build the comparison report: analysis, figures 2-13 and Table 2, into one HTML file."""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

import flightlab
from flightlab.analysis.analyse import Analysis, analyse, require_runs
from flightlab.analysis.batch import indexed_hashes
from flightlab.analysis.task import TaskSettings, load_entry, settings_and_engine
from flightlab.atomic import write_atomic
from flightlab.engine import Engine
from flightlab.errors import ConfigError
from flightlab.registry import controller_for, ordered
from flightlab.report.charts import Book
from flightlab.report.comparison import FigureSpec, figure_specs, fill_book, replay_source
from flightlab.report.page import Site, provenance
from flightlab.report.runs import GroupPlot, RunPlot
from flightlab.sources import Listing, resolve_source, source_name

REPORT_MODES = ("auto", "comparison", "fleet")
"""``auto``: the fleet report above :data:`flightlab.report.fleet_page.FLEET_THRESHOLD` logs, else the
comparison report."""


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
    groups: list[GroupPlot]
    figures: list[FigureSpec]
    replays: dict[str, dict]
    provenance: dict[str, Any]


def _sim_settings(flight) -> str:
    sim = {k[len("flightlab_"):]: v for k, v in flight.meta.info.items() if k.startswith("flightlab_")}
    return ", ".join(f"{k}={v}" for k, v in sorted(sim.items()) if k not in ("seed", "crashed_at"))


def _replay(flight, label: str, name: str, book: Book, settings: TaskSettings) -> dict | None:
    """Replay a representative run with its group's controller (:func:`~flightlab.registry.controller_for`:
    the fallback controller for other labels), from the cache where it was replayed before."""
    from flightlab.analysis.replay_cache import cached_replay

    controller = controller_for(label)
    try:
        result = cached_replay(flight, controller, settings.cache_dir)
    except flightlab.FlightlabError:
        return None
    source = replay_source(book, label, result.table)
    return {"run": name, "controller": controller, "note": result.note, "summary": result.summary(),
            "source": source}


def collect_groups(analysis: Analysis, listing: Listing, task_settings: TaskSettings, book: Book):
    """Decimated plot data per group, the representatives' replays, and the settings the logs carry.

    One flight is held at a time: each is reduced to its plot columns (and replayed if it is
    its group's representative) before the next is read.
    """
    entries = {entry.name: entry for entry in listing.entries}
    known = indexed_hashes(listing, task_settings)
    groups, settings, replays = [], {}, {}
    for label in ordered(analysis.runs["group"].unique()):
        frame = analysis.runs[analysis.runs.group == label]
        group = GroupPlot(label, median_run(frame))
        for name in frame["file"]:
            flight, _ = load_entry(entries[name], task_settings, known.get(name))
            group.runs.append(RunPlot.from_table(name, flight.table(), bold=name == group.representative))
            if setting := _sim_settings(flight):
                settings.setdefault(label, set()).add(setting)
            if name == group.representative and (result := _replay(flight, label, name, book, task_settings)):
                replays[label] = result
        groups.append(group)
    return groups, replays, {k: sorted(v) for k, v in settings.items()}


def default_report_path(folder: str | Path) -> Path:
    """``reports/<folder name>-report.html``, relative to the current folder (for a URL: its last part)."""
    return Path("reports") / f"{source_name(folder)}-report.html"


def build_report(source: str | Path | Listing = "sample_logs", output: str | Path | None = None,
                 manifest: str | Path | None = None, *, settings: TaskSettings | None = None,
                 engine: Engine | str | None = None, mode: str = "auto",
                 progress: Callable[[str, int, int], None] | None = None, command_line: str | None = None,
                 interactive: bool = True, site: Site | None = None, **overrides: Any) -> Path:
    """Analyse a SOURCE and write the HTML report: the comparison report, or the fleet report for many logs.

    Parameters
    ----------
    source : str, Path or Listing
        Logs to compare: a folder (searched recursively), glob, manifest or URL
        (:func:`flightlab.sources.resolve_source`).
    output : str or Path, optional
        HTML file (default :func:`default_report_path`).
    manifest, settings, engine
        As for :func:`flightlab.analysis.analyse.analyse`; ``settings.mapping`` is named under provenance.
    mode : {"auto", "comparison", "fleet"}
        Report kind (:data:`REPORT_MODES`).
    progress : callable, optional
        ``progress(stage, done, total)`` as the work advances.
    command_line : str, optional
        Shown under provenance (default: this process's arguments).
    interactive : bool
        Bokeh figures (zoom, pan, hover); False: static SVG figures and no script at all.
    site : Site, optional
        The page's place in a site of pages (``flightlab report DIR --pages``).
    **overrides
        Fields of ``settings`` to replace (``cache_dir=path``, ``jobs=1``, ...), as for ``analyse``.

    Returns
    -------
    Path
        The report written.

    Raises
    ------
    MissingDataError
        No log in the folder could be analysed.
    ConfigError
        An unknown ``mode``, invalid settings, or a SOURCE that cannot be resolved.
    """
    from flightlab.report.fleet_page import FLEET_THRESHOLD, build_fleet_report
    from flightlab.report.html import comparison_page

    if mode not in REPORT_MODES:
        raise ConfigError(None, f"unknown report mode {mode!r} (use {', '.join(REPORT_MODES)})")
    settings, engine = settings_and_engine(settings, engine, overrides)
    listing = source if isinstance(source, Listing) else resolve_source(source, manifest)
    output = Path(output) if output else default_report_path(listing.root)
    if mode == "fleet" or (mode == "auto" and len(listing.entries) > FLEET_THRESHOLD):
        return build_fleet_report(listing, output, settings=settings, engine=engine, progress=progress,
                                  command_line=command_line, interactive=interactive, site=site)
    step = progress or (lambda *_: None)
    analysis = require_runs(analyse(listing, settings=settings, engine=engine), listing.root)
    step("analysed", 1, 3)
    book = Book()
    groups, replays, sim_settings = collect_groups(analysis, listing, settings, book) \
        if not analysis.runs.empty else ([], {}, {})
    step("replayed", 2, 3)
    fill_book(book, groups)
    specs = figure_specs(book, groups, analysis.runs, replays)
    data = ReportData(analysis, groups, specs, replays, provenance(command_line) | {
        "folder": listing.root, "settings": sim_settings, "mappings": mappings_used(analysis.runs)})
    html = comparison_page(data, book, interactive, lambda done, total: step("figures", done, total), site)
    step("figures", len(specs), len(specs))
    return write_atomic(output, lambda p: p.write_text(html, encoding="utf-8"))
