"""The canonical flight: metadata, streams at their native rates, and an aligned table.

Every reader (ULog, MCAP) produces a :class:`Flight`; everything downstream
(metrics, replay, report) reads only this. Columns are documented in
docs/flight-format.md. Streams are held as numpy columns; pandas is imported only when
a DataFrame is asked for (:attr:`Flight.streams`, :meth:`Flight.table`).
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import pandas as pd

Columns = dict[str, np.ndarray]
"""One stream as numpy columns: name -> samples, ``t`` [s] first."""

CORE_COLUMNS = ("t", "x", "y", "z", "vx", "vy", "vz", "roll", "pitch", "yaw", "p", "q", "r",
                "x_ref", "y_ref", "z_ref", "yaw_ref")
"""Column names other tools rely on; always present in :meth:`Flight.table`."""

STATE_STREAMS = ("position", "attitude", "rates", "truth")
"""Streams that are interpolated linearly onto the grid (continuous states)."""

HELD_STREAMS = ("reference", "thrust_setpoint", "torque_setpoint", "controls", "motors", "pwm",
                "status")
"""Streams held (zero-order) onto the grid: setpoints, commands, modes."""

ANGLE_COLUMNS = frozenset({"roll", "pitch", "yaw", "roll_true", "pitch_true", "yaw_true"})

HOLD_LIMIT_S = 1.0
"""A held value older than this [s] is treated as absent (NaN) on the grid (the reference's
limit is :attr:`FlightMeta.reference_hold_s`, by default the same)."""


@dataclass(frozen=True)
class ModeSegment:
    """A span of constant flight mode.

    Attributes
    ----------
    start, end : float
        Span [s] on the flight's time axis.
    nav_state : int
        PX4 ``vehicle_status.nav_state``.
    name : str
        Its name, e.g. ``POSCTL``.
    """

    start: float
    end: float
    nav_state: int
    name: str


@dataclass
class FlightMeta:
    """What is known about a flight besides its samples.

    Attributes
    ----------
    source : str
        Path of the log file.
    format : str
        ``ulog`` or ``mcap``.
    reader : str
        The parser that read the file: ``fast`` or ``pyulog`` for ULog, ``mcap`` for MCAP.
    sha256 : str
        Hex digest of the file's bytes (of the decompressed bytes for ``.gz``).
    duration_s : float
        Span of the state streams [s] (not the log's last timestamp).
    t0_us : int
        Raw log timestamp [us] of t = 0 (the first state sample).
    vehicle_type : str
        Vehicle type, e.g. ``quadrotor``; ``unknown`` where the log does not say.
    is_quadrotor : bool
        True if the log says quadrotor (MAV_TYPE 2).
    firmware : str or None
        Firmware version, e.g. ``v1.15.1``.
    hardware : str or None
        Flight controller board.
    start_time_utc : str or None
        ISO 8601 UTC time of t = 0 where the log has GPS time.
    controller : str or None
        Controller label where the log says it (a name of :mod:`flightlab.registry`).
    modes : list of ModeSegment
        Flight modes over time.
    reference_segments : list of (float, float)
        Spans [s] with a full position reference.
    output_instance : int or None
        The ``actuator_outputs`` instance taken as motor PWM.
    output_choice : str
        Why that instance was chosen.
    dropouts : int
        Number of logging dropouts.
    dropout_ms : float
        Total duration of the dropouts [ms].
    info : dict
        The log's info fields (strings, numbers), flightlab's own under ``flightlab_*``.
    parameters : dict
        Initial parameter values.
    parameter_defaults : dict
        The firmware's default values (ULog default-parameter messages; empty where absent).
    warnings : list of str
        Problems a user should know before trusting the data.
    mapping : str or None
        The MCAP channel mapping file the flight was read with.
    reference_hold_s : float
        How long [s] a reference sample is held on the grid and bridges gaps between segments.
    """

    source: str
    format: str
    sha256: str
    duration_s: float
    t0_us: int
    reader: str = ""
    vehicle_type: str = "unknown"
    is_quadrotor: bool = False
    firmware: str | None = None
    hardware: str | None = None
    start_time_utc: str | None = None
    controller: str | None = None
    modes: list[ModeSegment] = field(default_factory=list)
    reference_segments: list[tuple[float, float]] = field(default_factory=list)
    output_instance: int | None = None
    output_choice: str = ""
    dropouts: int = 0
    dropout_ms: float = 0.0
    info: dict[str, Any] = field(default_factory=dict)
    parameters: dict[str, Any] = field(default_factory=dict)
    parameter_defaults: dict[str, Any] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    mapping: str | None = None
    reference_hold_s: float = HOLD_LIMIT_S

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready dictionary (without the parameter table)."""
        out = asdict(self)
        out.pop("parameters")
        out.pop("parameter_defaults")
        out["modes"] = [asdict(m) for m in self.modes]
        return out


class Flight:
    """One flight in the paper frame (x North, y East, z up), SI units, time in seconds.

    Parameters
    ----------
    meta : FlightMeta
        Metadata.
    streams : dict of str to DataFrame or to dict of ndarray
        Canonical streams at native rate, each with a ``t`` column [s].
    """

    def __init__(self, meta: FlightMeta, streams: Mapping[str, pd.DataFrame | Mapping[str, np.ndarray]]) -> None:
        self.meta = meta
        self._columns = {name: _as_columns(s) for name, s in streams.items()}
        self._frames: dict[str, pd.DataFrame] | None = None
        self._tables: dict[float, pd.DataFrame] = {}

    def __repr__(self) -> str:
        return (f"Flight({self.meta.source!r}, {self.meta.duration_s:.1f} s, "
                f"streams={sorted(self._columns)})")

    @property
    def streams(self) -> dict[str, pd.DataFrame]:
        """Canonical streams at native rate as DataFrames, each with a ``t`` column [s]."""
        if self._frames is None:
            import pandas as pd

            self._frames = {name: pd.DataFrame(cols) for name, cols in self._columns.items()}
        return self._frames

    @property
    def stream_names(self) -> list[str]:
        """Names of the streams, in reader order."""
        return list(self._columns)

    def columns(self, stream: str) -> Columns:
        """One stream as numpy columns (no pandas needed); do not modify the arrays."""
        return self._columns[stream]

    def _repr_html_(self) -> str:
        from flightlab.notebook import flight_html

        return flight_html(self)

    def to_pandas(self, rate_hz: float = 100.0, stream: str | None = None) -> pd.DataFrame:
        """The aligned table (a copy) or one stream; see :func:`flightlab.notebook.flight_to_pandas`."""
        from flightlab.notebook import flight_to_pandas

        return flight_to_pandas(self, rate_hz, stream)

    def plot(self, kind: str | list[str] = "positions", rate_hz: float = 100.0):
        """A matplotlib figure of the flight; see :func:`flightlab.notebook.flight_plot`."""
        from flightlab.notebook import flight_plot

        return flight_plot(self, kind, rate_hz)

    def stream_rates(self) -> dict[str, float]:
        """Median sample rate [Hz] of each stream (0 for a single sample)."""
        rates = {}
        for name, cols in self._columns.items():
            dt = _median(np.diff(cols["t"])) if len(cols["t"]) > 1 else 0.0
            rates[name] = 1.0 / dt if dt > 0 else 0.0
        return rates

    def table(self, rate_hz: float = 100.0) -> pd.DataFrame:
        """The flight on a uniform time grid.

        States are interpolated linearly (angles unwrapped first); setpoints, commands
        and modes are held from their last sample for at most :data:`HOLD_LIMIT_S`
        (the reference for ``meta.reference_hold_s``).

        Parameters
        ----------
        rate_hz : float
            Grid rate [Hz].

        Returns
        -------
        DataFrame
            Column ``t`` [s] from 0 to the duration, the :data:`CORE_COLUMNS` (NaN where
            the log has no such data) and every other stream's columns.
        """
        if rate_hz not in self._tables:
            self._tables[rate_hz] = _align(self, rate_hz)
        return self._tables[rate_hz]


def _as_columns(stream: pd.DataFrame | Mapping[str, np.ndarray]) -> Columns:
    if isinstance(stream, Mapping):
        return {name: np.asarray(values) for name, values in stream.items()}
    return {name: stream[name].to_numpy() for name in stream.columns}


def _align(flight: Flight, rate_hz: float) -> pd.DataFrame:
    import pandas as pd

    n = int(np.floor(flight.meta.duration_s * rate_hz + 1e-9)) + 1
    grid = np.arange(n) / rate_hz
    columns: dict[str, np.ndarray] = {"t": grid}
    for name in flight.stream_names:
        stream = flight.columns(name)
        t = stream["t"]
        names = [c for c in stream if c != "t"]
        if name in STATE_STREAMS:
            for col in names:
                columns[col] = _interpolate(t, stream[col], grid, col in ANGLE_COLUMNS)
        elif name in HELD_STREAMS:
            limit = flight.meta.reference_hold_s if name == "reference" else HOLD_LIMIT_S
            idx, fresh = _hold_index(t, grid, limit)
            for col in names:
                values = stream[col]
                if values.dtype.kind == "f":
                    held = np.where(fresh, values[idx], np.nan)
                else:
                    held = np.where(fresh, values[idx], 0).astype(values.dtype)
                columns[col] = held
    for col in CORE_COLUMNS:
        columns.setdefault(col, np.full(n, np.nan))
    return pd.DataFrame(columns)


def _interpolate(t: np.ndarray, values: np.ndarray, grid: np.ndarray, is_angle: bool) -> np.ndarray:
    if values.dtype.kind == "b":
        idx, fresh = _hold_index(t, grid)
        return np.where(fresh, values[idx], False)
    values = values.astype(np.float64)
    if len(t) == 0:
        return np.full(len(grid), np.nan)
    if is_angle:
        finite = np.isfinite(values)
        values = values.copy()
        values[finite] = np.unwrap(values[finite])
    out = np.interp(grid, t, values, left=np.nan, right=np.nan)
    if is_angle:
        out = (out + np.pi) % (2 * np.pi) - np.pi
    return out


def _hold_index(t: np.ndarray, grid: np.ndarray, limit_s: float = HOLD_LIMIT_S) -> tuple[np.ndarray, np.ndarray]:
    """Index of the last sample at or before each grid time, and whether it is at most ``limit_s`` old."""
    idx = np.searchsorted(t, grid + 1e-9, side="right") - 1
    valid = idx >= 0
    idx = np.clip(idx, 0, max(len(t) - 1, 0))
    if len(t) == 0:
        return idx, np.zeros(len(grid), dtype=bool)
    fresh = valid & (grid - t[idx] <= limit_s)
    return idx, fresh


def _median(values: np.ndarray) -> float:
    """Median, as ``np.median`` gives it for values without NaN (stream times are finite); ``np.median``
    imports ``numpy.ma``, 20 ms of ``flightlab info``."""
    middle = len(values) // 2
    if len(values) % 2:
        return float(np.partition(values, middle)[middle])
    low, high = np.partition(values, (middle - 1, middle))[middle - 1:middle + 1]
    return float((low + high) / 2)
