"""The free gains of each controller, searched on a log scale around a starting gain set."""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from flightlab.control.gains import INTEGRAL_GAINS, GainSet, with_integral
from flightlab.registry import SIMULATED, controller

SEARCH_FACTOR = 10.0
"""Each gain is searched within [start / SEARCH_FACTOR, start * SEARCH_FACTOR] at first."""

MAX_SEARCH_FACTOR = 100.0
"""The tuning protocols widen the box, by SEARCH_FACTOR at a time, up to [start / 100, start * 100]
(:attr:`flightlab.tune.objective.Objective.max_box`): a gain found at this cap is a finding, not
a tuned value."""

NEAR_BOUND = 0.02
"""A gain within 2 % of a bound of its box (a ratio) is at that bound."""


@dataclass(frozen=True)
class FreeParameter:
    """One searched gain and the gain-set fields it sets (several when tied, e.g. x and y)."""

    name: str
    paths: tuple[str, ...]


FREE_PARAMETERS = {c: tuple(FreeParameter(name, paths) for name, paths in controller(c).free_gains)
                   for c in SIMULATED}
"""Per controller: the registry's ``free_gains`` (x and y chains tied, the vehicle being
symmetric; yaw gains, limits, the SMC exponent, eps and the guards stay as in the starting set)."""

INTEGRAL_START = 0.5
"""Where the search of an integral gain that the starting set leaves at 0 starts [1/s]: the
centre, on the log scale, of 0.05-5 1/s (an integral corner 0.008-0.8 Hz, below the loops' own
poles of 0.2-1 Hz)."""


def free_parameters(start: GainSet) -> tuple[FreeParameter, ...]:
    """The gains searched from ``start``: :data:`FREE_PARAMETERS`; for a set with its integral action
    on, its integral gains alone (:data:`flightlab.control.gains.INTEGRAL_GAINS`), every other gain
    held, so that the set with and without integral action flies the same laws."""
    if start.integral == "on":
        return tuple(FreeParameter(f"{section}.{name}", (f"{section}.{name}",))
                     for section, name in INTEGRAL_GAINS[start.controller])
    return FREE_PARAMETERS[start.controller]


def integral_start(gains: GainSet) -> GainSet:
    """``gains`` with integral action on (:func:`~flightlab.control.gains.with_integral`), each
    integral gain it leaves at 0 set to :data:`INTEGRAL_START`: where tuning its integral gains starts."""
    for section, name in INTEGRAL_GAINS.get(gains.controller, ()):
        if _get(gains, f"{section}.{name}") == 0.0:
            gains = _set(gains, [section, name], INTEGRAL_START)
    return with_integral(gains)


def _get(obj, path: str) -> float:
    for part in path.split("."):
        obj = getattr(obj, part)
    return float(obj)


def _set(obj, parts: list[str], value: float):
    head, *rest = parts
    return replace(obj, **{head: value if not rest else _set(getattr(obj, head), rest, value)})


def start_values(gains: GainSet) -> np.ndarray:
    """The free gains of ``gains``, in :func:`free_parameters` order."""
    return np.array([_get(gains, p.paths[0]) for p in free_parameters(gains)])


def with_values(start: GainSet, values, name: str) -> GainSet:
    """``start`` with the free gains set to ``values`` (in :func:`free_parameters` order)."""
    gains = replace(start, name=name, source=f"tuned from {start.name}")
    for param, value in zip(free_parameters(start), values):
        for path in param.paths:
            gains = _set(gains, path.split("."), float(value))
    return gains


def from_search(start: GainSet, x, name: str) -> GainSet:
    """The gain set at search point ``x``: gain = start gain * exp(x) per free parameter."""
    return with_values(start, start_values(start) * np.exp(np.asarray(x, dtype=float)), name)


def search_bounds(start: GainSet) -> tuple[list[float], list[float]]:
    """Lower and upper bounds of the search point (log of gain over start gain)."""
    n = len(free_parameters(start))
    return [-math.log(SEARCH_FACTOR)] * n, [math.log(SEARCH_FACTOR)] * n


@dataclass(frozen=True)
class BoundHit:
    """A free gain found at a bound of its box: ``index`` (in :func:`free_parameters` order),
    ``side`` (-1 lower, +1 upper) and ``factor``, the box's extent on that side (x start)."""

    index: int
    side: int
    factor: float


def bound_hits(x, lower, upper) -> list[BoundHit]:
    """The coordinates of the search point ``x`` within :data:`NEAR_BOUND` of a bound."""
    near = math.log(1.0 + NEAR_BOUND)
    hits = []
    for i, (xi, lo, hi) in enumerate(zip(x, lower, upper)):
        if xi <= lo + near:
            hits.append(BoundHit(i, -1, math.exp(-lo)))
        elif xi >= hi - near:
            hits.append(BoundHit(i, +1, math.exp(hi)))
    return hits


def widen(hits: list[BoundHit], lower: list[float], upper: list[float],
          cap_factor: float = MAX_SEARCH_FACTOR) -> tuple[list[float], list[float], list[BoundHit]]:
    """The box with each hit side that is below ``cap_factor`` (x start) widened by
    :data:`SEARCH_FACTOR` (to the cap at most), and the hits widened (the others are at the cap)."""
    lower, upper, grown = list(lower), list(upper), []
    cap = math.log(cap_factor)
    for hit in hits:
        bounds = lower if hit.side < 0 else upper
        extent = abs(bounds[hit.index])
        if extent < cap - 1e-9:
            bounds[hit.index] = hit.side * min(cap, extent + math.log(SEARCH_FACTOR))
            grown.append(hit)
    return lower, upper, grown
