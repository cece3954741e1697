"""Per-run plot data for the comparison report: decimated columns, not whole flights.

A run is reduced to the columns the figures draw, each cut to its min/max envelope per pixel
column, so the memory a report needs grows with the figure size, not with the length or the
number of logs.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from flightlab.report.decimate import PLOT_COLUMNS, SPREAD_COLUMNS, envelope, envelope_time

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

PATH_COLUMNS = ("x", "y", "x_ref", "y_ref")
PATH_POINTS = PLOT_COLUMNS
"""Points kept of the x-y path (evenly spaced in time: a path has no time axis to bin on)."""


def plot_columns(table: pd.DataFrame) -> dict[str, np.ndarray]:
    """Every column the figures use, at the table's full rate [SI units; angles in degrees, controls in %]."""
    n = len(table)

    def col(name):
        return table[name].to_numpy(dtype=np.float64) if name in table else np.full(n, np.nan)

    out = {"t": table["t"].to_numpy(dtype=np.float64)}
    for name in ("x", "y", "z", "vx", "vy", "vz", "x_ref", "y_ref", "z_ref", "vx_ref", "vy_ref", "vz_ref"):
        out[name] = col(name)
    for axis in "xyz":
        out[f"e_{axis}"] = out[axis] - out[f"{axis}_ref"]
    for angle in ("roll", "pitch", "yaw"):
        out[f"{angle}_deg"] = np.degrees(col(angle))
    for channel, name in (("altitude", "thrust_sp"), ("pitch", "torque_sp_y"), ("yaw", "torque_sp_z"),
                          ("roll", "torque_sp_x")):
        out[f"pct_{channel}"] = 100.0 * col(name)
    return out


def decimate_columns(columns: dict[str, np.ndarray], columns_px: int = PLOT_COLUMNS) -> dict[str, np.ndarray]:
    """The min/max envelope of every column against the shared time column ``t``."""
    out = {"t": envelope_time(columns["t"], columns_px)}
    for name, values in columns.items():
        if name != "t":
            out[name] = envelope(values, columns_px)
    return {k: v.astype(np.float32) for k, v in out.items()}


def path_columns(columns: dict[str, np.ndarray], points: int = PATH_POINTS) -> dict[str, np.ndarray]:
    """The x-y path and its reference at no more than ``points`` samples."""
    step = max(int(np.ceil(len(columns["t"]) / points)), 1)
    return {k: np.asarray(columns[k][::step], dtype=np.float32) for k in PATH_COLUMNS}


@dataclass
class RunPlot:
    """One run as the figures need it: decimated time series and the thinned path.

    ``series`` and ``path`` are at the detail of a bold line, ``spread`` and ``spread_path`` at
    that of a thin one; a group keeps the bold ones only for its representative.
    """

    name: str
    series: dict[str, np.ndarray] | None
    path: dict[str, np.ndarray] | None
    spread: dict[str, np.ndarray]
    spread_path: dict[str, np.ndarray]

    @classmethod
    def from_table(cls, name: str, table: pd.DataFrame, bold: bool, decimate: bool = True) -> RunPlot:
        """Plot data of a run; ``decimate=False`` keeps every sample (for comparisons)."""
        full = plot_columns(table)
        if not decimate:
            series = {k: v.astype(np.float32) for k, v in full.items()}
            path = {k: series[k] for k in PATH_COLUMNS}
            return cls(name, series, path, series, path)
        return cls(name, decimate_columns(full) if bold else None, path_columns(full) if bold else None,
                   decimate_columns(full, SPREAD_COLUMNS), path_columns(full, 2 * SPREAD_COLUMNS))


@dataclass
class GroupPlot:
    """The runs of one controller group and its representative (median-IAE) run."""

    label: str
    representative: str
    runs: list[RunPlot] = field(default_factory=list)

    def rep(self) -> RunPlot:
        return next(r for r in self.runs if r.name == self.representative)

    def others(self) -> list[RunPlot]:
        return [r for r in self.runs if r.name != self.representative]


def joined(parts: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """Sources concatenated with a NaN row between them: many lines drawn as one broken line."""
    if not parts:
        return {}
    names = list(parts[0])
    out = {}
    for name in names:
        pieces = []
        for part in parts:
            pieces.extend([part[name], np.full(1, np.nan, dtype=np.float32)])
        out[name] = np.concatenate(pieces[:-1])
    return out
