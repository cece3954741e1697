"""Report figures (matplotlib, headless, one stylesheet).

A *quantity* is a list of panels (column, reference column, axis label). One function,
:func:`time_series_figure`, draws any quantity either for one controller group (its
representative run bold, every other run thin) or for several groups overlaid (the
representative run of each). The x-y path, the IAE distribution and the replay get their own.
"""
from __future__ import annotations

import io
import re
from dataclasses import dataclass
from importlib import resources

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

STYLE = str(resources.files("flightlab.report").joinpath("flightlab.mplstyle"))

QUANTITIES: dict[str, list[tuple[str, str | None, str]]] = {
    "positions": [("x", "x_ref", "x [m]"), ("y", "y_ref", "y [m]"), ("z", "z_ref", "z [m]")],
    "velocities": [("vx", "vx_ref", "vx [m/s]"), ("vy", "vy_ref", "vy [m/s]"), ("vz", "vz_ref", "vz [m/s]")],
    "errors": [("e_x", None, "x error [m]"), ("e_y", None, "y error [m]"), ("e_z", None, "z error [m]")],
    "attitude": [("roll_deg", None, "roll [deg]"), ("pitch_deg", None, "pitch [deg]"),
                 ("yaw_deg", None, "yaw [deg]")],
    "controls": [("pct_altitude", None, "altitude [%]"), ("pct_pitch", None, "pitch [%]"),
                 ("pct_yaw", None, "yaw [%]"), ("pct_roll", None, "roll [%]")],
}
"""The paper's time-series figures: positions (Fig. 2/8), velocities (3/9), errors (5/11),
attitude (6/12) and the four control signals in percent (7/13)."""

PLOT_RATE_HZ = 10.0
"""Rate the representative run is drawn at [Hz] (keeps the SVG small)."""

SPREAD_STEP = 2
"""The other runs are drawn at PLOT_RATE_HZ / SPREAD_STEP."""

_NUMBER = re.compile(r"-?\d+\.\d+")


@dataclass
class Run:
    """One run prepared for plotting: its name and its table with the plotted columns."""

    name: str
    table: pd.DataFrame


@dataclass
class Group:
    """The runs of one controller group and the name of its representative (median-IAE) run."""

    label: str
    runs: list[Run]
    representative: str

    def rep(self) -> Run:
        return next(r for r in self.runs if r.name == self.representative)


def plot_table(table: pd.DataFrame, source_rate: float = 100.0) -> pd.DataFrame:
    """The columns the figures use, decimated to :data:`PLOT_RATE_HZ`."""
    step = max(int(round(source_rate / PLOT_RATE_HZ)), 1)
    t = table.iloc[::step]
    out = pd.DataFrame({"t": t["t"].to_numpy()})
    for col in ("x", "y", "z", "vx", "vy", "vz", "x_ref", "y_ref", "z_ref", "vx_ref", "vy_ref", "vz_ref"):
        out[col] = t[col].to_numpy() if col in t else np.nan
    for axis in "xyz":
        out[f"e_{axis}"] = out[axis] - out[f"{axis}_ref"]
    for angle in ("roll", "pitch", "yaw"):
        out[f"{angle}_deg"] = np.degrees(t[angle].to_numpy())
    for channel, col in (("altitude", "thrust_sp"), ("pitch", "torque_sp_y"), ("yaw", "torque_sp_z"),
                         ("roll", "torque_sp_x")):
        out[f"pct_{channel}"] = 100.0 * t[col].to_numpy() if col in t else np.nan
    return out


def _new(rows: int, figsize=None):
    with plt.style.context(STYLE):
        fig, axes = plt.subplots(rows, 1, sharex=True, figsize=figsize or (8.0, 1.8 * rows + 0.6))
    return fig, np.atleast_1d(axes)


def time_series_figure(groups: list[Group], quantity: str):
    """A quantity over time [s]: one group (representative bold, other runs thin) or an overlay."""
    panels = QUANTITIES[quantity]
    with plt.style.context(STYLE):
        fig, axes = _new(len(panels))
        overlay = len(groups) > 1
        for gi, group in enumerate(groups):
            color = f"C{gi}"
            if not overlay:
                for run in group.runs:
                    if run.name != group.representative:
                        thin = run.table.iloc[::SPREAD_STEP]
                        for ax, (col, _, _) in zip(axes, panels):
                            ax.plot(thin["t"], thin[col], color="0.75", lw=0.5, zorder=1)
            rep = group.rep()
            for k, (ax, (col, ref, label)) in enumerate(zip(axes, panels)):
                name = f"{group.label}: {rep.name}" + ("" if overlay else " (median IAE)")
                ax.plot(rep.table["t"], rep.table[col], color=color, zorder=3, label=name if k == 0 else None)
                if ref and (gi == 0) and rep.table[ref].notna().any():
                    ax.plot(rep.table["t"], rep.table[ref], color="black", lw=0.9, ls="--", zorder=2,
                            label="reference" if k == 0 else None)
                ax.set_ylabel(label)
        if not overlay and len(groups[0].runs) > 1:
            axes[0].plot([], [], color="0.75", lw=0.5, label=f"other runs ({len(groups[0].runs) - 1})")
        axes[0].legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), ncols=3)
        axes[-1].set_xlabel("time [s]")
    return fig


def path_figure(groups: list[Group]):
    """The x-y path [m] against the reference path (Fig. 4/10)."""
    with plt.style.context(STYLE):
        fig, ax = plt.subplots(figsize=(6.0, 5.4))
        overlay = len(groups) > 1
        for gi, group in enumerate(groups):
            if not overlay:
                for run in group.runs:
                    if run.name != group.representative:
                        thin = run.table.iloc[::SPREAD_STEP]
                        ax.plot(thin["y"], thin["x"], color="0.75", lw=0.5)
            rep = group.rep()
            ax.plot(rep.table["y"], rep.table["x"], color=f"C{gi}", label=f"{group.label}: {rep.name}")
        rep = groups[0].rep().table
        ax.plot(rep["y_ref"], rep["x_ref"], color="black", ls="--", lw=0.9, label="reference")
        ax.set_xlabel("y (East) [m]")
        ax.set_ylabel("x (North) [m]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.legend(loc="best")
    return fig


def iae_distribution_figure(runs: pd.DataFrame):
    """IAE per axis across runs (paper convention), one box and strip per group."""
    groups = sorted(runs["group"].unique())
    with plt.style.context(STYLE):
        fig, axes = plt.subplots(1, 3, figsize=(8.0, 3.2))
        rng = np.random.default_rng(0)
        for ax, axis in zip(axes, "xyz"):
            data = [runs.loc[runs.group == g, f"iae_paper_{axis}"].to_numpy() for g in groups]
            ax.boxplot(data, widths=0.5, showfliers=False)
            for i, values in enumerate(data, start=1):
                ax.scatter(i + rng.uniform(-0.12, 0.12, len(values)), values, s=10, color=f"C{i - 1}", zorder=3)
            ax.set_xticks(range(1, len(groups) + 1), groups)
            ax.set_title(f"IAE {axis}")
            ax.set_ylabel("IAE [cm s]")
    return fig


def replay_pwm_figure(result, title: str = ""):
    """Reconstructed vs logged PWM per motor [us] over time [s]; returns the Figure."""
    table = result.table
    with plt.style.context(STYLE):
        fig, axes = _new(4, figsize=(8.0, 6.4))
        for i, ax in enumerate(axes, start=1):
            if f"pwm_logged_{i}" in table:
                ax.plot(table["t"], table[f"pwm_logged_{i}"], lw=1.6, color="0.6", label="logged")
            ax.plot(table["t"], table[f"pwm_{i}"], lw=0.7, color="C0", label="replayed")
            ax.set_ylabel(f"motor {i} [us]")
        axes[0].legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), ncols=2)
        axes[-1].set_xlabel("time [s]")
        if title:
            fig.suptitle(title, fontsize=9)
    return fig


def to_svg(fig, salt: str) -> str:
    """The figure as an inline ``<svg>`` element (no XML prolog); ids salted to stay unique."""
    buf = io.StringIO()
    with plt.rc_context({"svg.hashsalt": salt}):
        fig.savefig(buf, format="svg")
    plt.close(fig)
    text = buf.getvalue()
    text = text[text.index("<svg"):]
    # path data to 0.1 pt: invisible at any zoom a report is read at, and a third of the size
    return re.sub(r'(?<= d=")[^"]*', lambda m: _NUMBER.sub(lambda n: f"{float(n.group()):.1f}", m.group()), text)
