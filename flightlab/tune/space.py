"""The free gains of each controller, searched on a log scale around a starting gain set."""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from flightlab.control.gains import GainSet
from flightlab.registry import SIMULATED, controller

SEARCH_FACTOR = 10.0
"""Each gain is searched within [start / SEARCH_FACTOR, start * SEARCH_FACTOR]."""


@dataclass(frozen=True)
class FreeParameter:
    """One searched gain and the gain-set fields it sets (several when tied, e.g. x and y)."""

    name: str
    paths: tuple[str, ...]


FREE_PARAMETERS = {c: tuple(FreeParameter(name, paths) for name, paths in controller(c).free_gains)
                   for c in SIMULATED}
"""Per controller: the registry's ``free_gains`` (x and y chains tied, the vehicle being
symmetric; yaw gains, limits, the SMC exponent, eps and the guards stay as in the starting set)."""


def _get(obj, path: str) -> float:
    for part in path.split("."):
        obj = getattr(obj, part)
    return float(obj)


def _set(obj, parts: list[str], value: float):
    head, *rest = parts
    return replace(obj, **{head: value if not rest else _set(getattr(obj, head), rest, value)})


def start_values(gains: GainSet) -> np.ndarray:
    """The free gains of ``gains``, in :data:`FREE_PARAMETERS` order."""
    return np.array([_get(gains, p.paths[0]) for p in FREE_PARAMETERS[gains.controller]])


def with_values(start: GainSet, values, name: str) -> GainSet:
    """``start`` with the free gains set to ``values`` (in :data:`FREE_PARAMETERS` order)."""
    gains = replace(start, name=name, source=f"tuned from {start.name}")
    for param, value in zip(FREE_PARAMETERS[start.controller], values):
        for path in param.paths:
            gains = _set(gains, path.split("."), float(value))
    return gains


def from_search(start: GainSet, x, name: str) -> GainSet:
    """The gain set at search point ``x``: gain = start gain * exp(x) per free parameter."""
    return with_values(start, start_values(start) * np.exp(np.asarray(x, dtype=float)), name)


def search_bounds(controller: str) -> tuple[list[float], list[float]]:
    """Lower and upper bounds of the search point (log of gain over start gain)."""
    n = len(FREE_PARAMETERS[controller])
    return [-math.log(SEARCH_FACTOR)] * n, [math.log(SEARCH_FACTOR)] * n
