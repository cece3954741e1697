"""The evaluation window of every metric: the whole flight, the span with a reference outside
PX4's take-off modes, or [start, end].

Light on purpose (no numpy or pandas at import): the command line parses ``--window`` with it
before any heavy module is loaded.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from collections.abc import Sequence
from typing import TYPE_CHECKING

from flightlab.errors import ConfigError

if TYPE_CHECKING:
    import numpy as np
    import pandas as pd

    from flightlab.flight import ModeSegment

TAKEOFF_MODES = frozenset({"AUTO_TAKEOFF", "AUTO_VTOL_TAKEOFF"})
"""Flight modes (:data:`flightlab.io.px4.NAV_STATES` names) the ``reference`` window leaves out:
the span starts after take-off."""


@dataclass(frozen=True)
class Window:
    """Evaluation window: ``whole`` flight, the span with a position ``reference`` outside the
    take-off modes, or [start, end] [s]."""

    kind: str = "reference"
    start: float | None = None
    end: float | None = None

    @classmethod
    def parse(cls, text: str) -> Window:
        """``whole``, ``reference`` or ``START:END`` (seconds; either side may be empty)."""
        if text in ("whole", "reference"):
            return cls(text)
        try:
            a, b = text.split(":")
            start, end = (float(a) if a else None), (float(b) if b else None)
        except ValueError:
            raise ConfigError(None, f"window {text!r}: use whole, reference or START:END in seconds") from None
        if any(v is not None and not math.isfinite(v) for v in (start, end)):
            raise ConfigError(None, f"window {text!r}: START and END must be finite")
        if start is not None and end is not None and end <= start:
            raise ConfigError(None, f"window {text!r}: END must be after START")
        return cls("span", start, end)

    def describe(self) -> str:
        """One-line statement of the window, for reports."""
        if self.kind == "whole":
            return "the whole flight"
        if self.kind == "reference":
            return "the span where a full position reference exists, outside PX4's take-off modes"
        return f"t = {self.start if self.start is not None else 'start'} to {self.end if self.end is not None else 'end'} s"

    def mask(self, table: pd.DataFrame, modes: Sequence[ModeSegment] = ()) -> np.ndarray:
        """Boolean mask of the table rows inside the window.

        Parameters
        ----------
        table : DataFrame
            A flight's table (:meth:`flightlab.flight.Flight.table`).
        modes : sequence of ModeSegment
            Its flight modes (:attr:`flightlab.flight.FlightMeta.modes`): the ``reference``
            window leaves out the spans of :data:`TAKEOFF_MODES`.
        """
        import numpy as np

        t = table["t"].to_numpy()
        if self.kind == "whole":
            return np.ones(len(t), dtype=bool)
        if self.kind == "reference":
            inside = np.isfinite(table[["x_ref", "y_ref", "z_ref"]].to_numpy()).all(axis=1)
            for mode in modes:
                if mode.name in TAKEOFF_MODES:   # a mode still on at the end of the log ends with it
                    before_end = t <= mode.end if len(t) and mode.end >= t[-1] else t < mode.end
                    inside &= ~((t >= mode.start) & before_end)
            return inside
        lo = -np.inf if self.start is None else self.start
        hi = np.inf if self.end is None else self.end
        return (t >= lo) & (t <= hi)
