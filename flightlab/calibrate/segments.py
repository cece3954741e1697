"""Segments of a PX4 log: at rest on the ground, hover, manoeuvres.

On the ground is ``vehicle_land_detected.landed``; a rest is a landed stretch, ``rest`` when
disarmed (``vehicle_status.arming_state`` != 2: motors stopped) and ``rest-armed`` when the
motors idle. In the air, hover is a speed below 0.5 m/s (``vehicle_local_position``), anything
else a manoeuvre. Each state is held from its sample to the next.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flightlab.io.ulog.topics import RawTopics

ARMED = 2
"""``vehicle_status.arming_state`` when armed."""

HOVER_SPEED = 0.5
"""Speed below which an airborne vehicle hovers [m/s]."""

GRID = 0.05
"""Step of the state grid [s]."""

MIN_LENGTH = {"rest": 2.0, "rest-armed": 2.0, "hover": 2.0, "manoeuvre": 1.0}
"""Shortest segment kept, per kind [s]."""


@dataclass(frozen=True)
class Segment:
    """A stretch of one kind, in log time (seconds since boot)."""

    kind: str
    start: float
    end: float
    log: str

    @property
    def duration(self) -> float:
        """Length [s]."""
        return self.end - self.start

    def label(self) -> str:
        """``LOG kind START-END s``."""
        return f"{Path(self.log).name} {self.kind} {self.start:.1f}-{self.end:.1f} s"

    def mask(self, t: np.ndarray) -> np.ndarray:
        """Which of the times ``t`` [s] fall in the segment."""
        return (t >= self.start) & (t < self.end)


def seconds(table: dict[str, np.ndarray]) -> np.ndarray:
    """A topic's timestamps [s since boot]."""
    return table["timestamp"].astype(np.float64) * 1e-6


def held(t: np.ndarray, table: dict[str, np.ndarray], field: str) -> np.ndarray:
    """``field`` of ``table`` held from each sample to the next, at the times ``t`` (before the first: the first)."""
    i = np.clip(np.searchsorted(seconds(table), t, side="right") - 1, 0, None)
    return np.asarray(table[field])[i]


def find_segments(raw: RawTopics) -> list[Segment]:
    """Rest, hover and manoeuvre segments of a log; empty without ``vehicle_land_detected``."""
    land, imu = raw.table("vehicle_land_detected"), raw.table("sensor_combined")
    if land is None or imu is None:
        return []
    t_imu = seconds(imu)
    t = np.arange(t_imu[0], t_imu[-1], GRID)
    landed = held(t, land, "landed").astype(bool)
    status = raw.table("vehicle_status")
    armed = held(t, status, "arming_state") == ARMED if status is not None else np.ones(len(t), bool)
    lpos = raw.table("vehicle_local_position")
    if lpos is not None:
        speed = np.sqrt(sum(held(t, lpos, k).astype(np.float64) ** 2 for k in ("vx", "vy", "vz")))
    else:
        speed = np.full(len(t), np.inf)
    kind = np.where(landed, np.where(armed, "rest-armed", "rest"),
                    np.where(speed < HOVER_SPEED, "hover", "manoeuvre"))
    cuts = np.flatnonzero(kind[1:] != kind[:-1]) + 1
    out = []
    for a, b in zip(np.r_[0, cuts], np.r_[cuts, len(t)]):
        seg = Segment(str(kind[a]), float(t[a]), float(t[b - 1] + GRID), raw.source)
        if seg.duration >= MIN_LENGTH[seg.kind]:
            out.append(seg)
    return out


def longest(segments: list[Segment], *kinds: str) -> Segment | None:
    """The longest segment of the first of ``kinds`` that has one."""
    for kind in kinds:
        found = [s for s in segments if s.kind == kind]
        if found:
            return max(found, key=lambda s: s.duration)
    return None
