"""Notebook helpers: compact HTML summaries, DataFrames and matplotlib figures.

:class:`~flightlab.flight.Flight` and :class:`~flightlab.analysis.compare.Analysis` expose these
as ``_repr_html_`` (Jupyter's rich display), ``to_pandas()`` and ``plot()``. Figures are plain
``matplotlib.figure.Figure`` objects (no pyplot state, no backend change), styled like the
report; Jupyter displays a returned figure, ``fig.savefig`` writes it. matplotlib is imported
only when a figure is drawn.
"""
from __future__ import annotations

from html import escape
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from flightlab.paper import PUBLISHED, TABLE_AXES

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from flightlab.analysis.compare import Analysis
    from flightlab.flight import Flight

PANELS: dict[str, list[tuple[str, str | None, str]]] = {
    "positions": [("x", "x_ref", "x (North) [m]"), ("y", "y_ref", "y (East) [m]"), ("z", "z_ref", "z (up) [m]")],
    "velocities": [("vx", "vx_ref", "vx [m/s]"), ("vy", "vy_ref", "vy [m/s]"), ("vz", "vz_ref", "vz [m/s]")],
    "attitude": [("roll", None, "roll [deg]"), ("pitch", None, "pitch [deg]"), ("yaw", "yaw_ref", "yaw [deg]")],
    "errors": [("e_x", None, "x error [m]"), ("e_y", None, "y error [m]"), ("e_z", None, "z error [m]")],
}
"""Flight plot kinds: (column, reference column, axis label) per panel; ``path`` draws x against y."""

ANGLES = frozenset({"roll", "pitch", "yaw", "yaw_ref"})
TABLE_STYLE = "border-collapse:collapse;font-size:90%"
CELL = "padding:1px 8px;text-align:left;vertical-align:top"


def _style() -> str:
    return str(resources.files("flightlab.report").joinpath("flightlab.mplstyle"))


def _rows(rows: list[tuple[str, str]]) -> str:
    body = "".join(f"<tr><th style='{CELL}'>{escape(k)}</th><td style='{CELL}'>{v}</td></tr>" for k, v in rows)
    return f"<table style='{TABLE_STYLE}'>{body}</table>"


def flight_html(flight: Flight) -> str:
    """A compact HTML summary of a flight: source, vehicle, duration, streams, segments, warnings."""
    m = flight.meta
    rates = flight.stream_rates()
    rows = [("format", escape(m.format)), ("vehicle", escape(m.vehicle_type + (f" ({m.hardware})" if m.hardware else ""))),
            ("firmware", escape(m.firmware or "unknown")), ("duration", f"{m.duration_s:.2f} s")]
    if m.controller:
        rows.append(("controller", escape(m.controller)))
    if m.mapping:
        rows.append(("mapping", f"<code>{escape(m.mapping)}</code>"))
    rows.append(("streams", ", ".join(f"{escape(n)} {len(df)} @ {rates[n]:.0f} Hz"
                                      for n, df in sorted(flight.streams.items()))))
    rows.append(("setpoints", escape(", ".join(f"{a:.1f}-{b:.1f} s" for a, b in m.reference_segments) or "none")))
    if m.warnings:
        rows.append(("warnings", "<ul style='margin:0;padding-left:1.2em'>"
                     + "".join(f"<li>{escape(w)}</li>" for w in m.warnings) + "</ul>"))
    return f"<div><b>Flight</b> <code>{escape(Path(m.source).name)}</code>{_rows(rows)}</div>"


def flight_to_pandas(flight: Flight, rate_hz: float = 100.0, stream: str | None = None):
    """The aligned table at ``rate_hz`` [Hz] (a copy), or one stream at its native rate.

    Parameters
    ----------
    rate_hz : float
        Grid rate of the aligned table [Hz].
    stream : str, optional
        A stream name (``position``, ``attitude`` ...): that stream's samples instead.
    """
    if stream is not None:
        if stream not in flight.streams:
            from flightlab.errors import MissingDataError

            raise MissingDataError(flight.meta.source, f"no {stream!r} stream (streams: {', '.join(sorted(flight.streams))})")
        return flight.streams[stream].copy()
    return flight.table(rate_hz).copy()


def flight_plot(flight: Flight, kind: str | list[str] = "positions", rate_hz: float = 100.0) -> Figure:
    """A figure of one flight.

    Parameters
    ----------
    kind : str or list of str
        ``positions``, ``velocities``, ``attitude`` (degrees), ``errors`` (position minus
        reference), ``path`` (x North against y East), or a list of table columns, one panel each.
    rate_hz : float
        Grid rate the table is drawn from [Hz].

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib import style
    from matplotlib.figure import Figure

    from flightlab.errors import ConfigError

    table = flight_to_pandas(flight, rate_hz)
    for axis in "xyz":
        table[f"e_{axis}"] = table[axis] - table[f"{axis}_ref"]
    if isinstance(kind, str) and kind not in PANELS and kind != "path":
        raise ConfigError(None, f"unknown plot kind {kind!r} (positions, velocities, attitude, errors, path, "
                                "or a list of columns)")
    panels = [(c, None, c) for c in kind] if not isinstance(kind, str) else PANELS.get(kind, [])
    missing = [c for c, _, _ in panels if c not in table]
    if missing:
        raise ConfigError(None, f"no column {missing[0]!r} in the flight table")
    title = Path(flight.meta.source).name
    with style.context(_style()):
        if kind == "path":
            fig = Figure(figsize=(5.5, 5.0), layout="constrained")
            ax = fig.add_subplot()
            ax.plot(table["y"], table["x"], label="flown")
            if np.isfinite(table["x_ref"]).any():
                ax.plot(table["y_ref"], table["x_ref"], "--", label="reference")
            ax.set(xlabel="y (East) [m]", ylabel="x (North) [m]", title=title, aspect="equal")
            ax.legend()
            return fig
        fig = Figure(figsize=(7.0, 1.9 * len(panels) + 0.6), layout="constrained")
        axes = fig.subplots(len(panels), 1, sharex=True, squeeze=False)[:, 0]
        for ax, (column, reference, label) in zip(axes, panels):
            scale = 180 / np.pi if column in ANGLES and not isinstance(kind, list) else 1.0
            ax.plot(table["t"], table[column] * scale, label=column)
            if reference and np.isfinite(table[reference]).any():
                ax.plot(table["t"], table[reference] * scale, "--", label=reference)
                ax.legend(loc="upper right")
            ax.set_ylabel(label)
        axes[0].set_title(title)
        axes[-1].set_xlabel("t [s]")
    return fig


def analysis_html(analysis: Analysis) -> str:
    """A compact HTML summary of an analysis: runs per group, Table 2 beside the published values, skips."""
    t2 = analysis.table2
    head = "".join(f"<th style='{CELL}'>IAE {a}</th>" for a in TABLE_AXES) + "".join(
        f"<th style='{CELL}'>sigma {a} [m]</th>" for a in TABLE_AXES)
    body = ""
    for group in t2.index:
        published = PUBLISHED.get(group, {})
        cells = "".join(
            f"<td style='{CELL}'>{t2.loc[group, f'iae_{a}']:.1f} ± {t2.loc[group, f'ci95_{a}']:.1f}"
            + (f" <i>({published[f'iae_{a}']:.1f})</i>" if published else "") + "</td>" for a in TABLE_AXES)
        cells += "".join(f"<td style='{CELL}'>{t2.loc[group, f'sigma_{a}']:.3f}</td>" for a in TABLE_AXES)
        body += f"<tr><th style='{CELL}'>{escape(str(group))} ({int(t2.loc[group, 'runs'])} runs)</th>{cells}</tr>"
    table = (f"<table style='{TABLE_STYLE}'><tr><th style='{CELL}'>group</th>{head}</tr>{body}</table>"
             if body else "<p>no run could be analysed</p>")
    skipped = "".join(f"<li><code>{escape(f)}</code>: {escape(r)}</li>" for f, r in analysis.skipped)
    note = ("<p style='font-size:85%'>IAE: sum of |e<sub>k</sub>| at 100 Hz over "
            f"{escape(analysis.window.describe())}; ± 95 % confidence half-width; published values in italics.</p>")
    return (f"<div><b>Analysis</b> of {len(analysis.runs)} runs{table}{note}"
            + (f"<details><summary>{len(analysis.skipped)} skipped</summary><ul>{skipped}</ul></details>"
               if skipped else "") + "</div>")


def analysis_plot(analysis: Analysis, metric: str = "iae_paper") -> Figure:
    """Per-axis distribution of a metric across runs, one box and the individual runs per group.

    Parameters
    ----------
    metric : str
        Prefix of the per-axis run columns: ``iae_paper`` (default), ``iae``, ``rmse``, ``mean_abs`` ...
    """
    from matplotlib import style
    from matplotlib.figure import Figure

    from flightlab.errors import ConfigError

    runs = analysis.runs
    columns = [f"{metric}_{a}" for a in TABLE_AXES]
    if runs.empty or any(c not in runs for c in columns):
        raise ConfigError(None, f"no per-axis metric {metric!r} in the analysed runs")
    groups = sorted(runs["group"].unique())
    with style.context(_style()):
        fig = Figure(figsize=(8.0, 3.2), layout="constrained")
        axes = fig.subplots(1, len(columns), squeeze=False)[0]
        for ax, column, axis in zip(axes, columns, TABLE_AXES):
            values = [runs.loc[runs["group"] == g, column].to_numpy() for g in groups]
            ax.boxplot(values, showfliers=False)
            ax.set_xticks(range(1, len(groups) + 1), groups)
            for k, v in enumerate(values, start=1):
                ax.plot(np.full(len(v), k) + np.linspace(-0.08, 0.08, len(v)), v, "o", ms=3, alpha=0.7)
            ax.set_title(f"{metric} {axis}")
    return fig
