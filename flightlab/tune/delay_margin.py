"""Delay margin of a gain set by bisection on the added loop delay, flown in the simulator.

For each seed the run is flown without added delay, then with delays chosen by bisection on
[0, :data:`MAX_DELAY`] to :data:`TOLERANCE`. A delay is *unstable* when the run crashes, or when
the power of the true body rates (p, q, r summed) in :data:`OSCILLATION_BAND_HZ` exceeds
:data:`GROWTH` times its value without the delay: an attitude oscillation grown from the delay,
not a tracking cost. Stability need not be monotone in the delay, so the delay
``margin - TOLERANCE`` is checked again; if it fails, the bisection runs again below it. The
margin of the gain set is the smallest over the seeds.

The simulator adds the delay in whole physics steps (:data:`flightlab.sim.runner.PHYSICS_HZ`:
1 ms), so each delay the bisection tries is rounded to the millisecond.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from flightlab.analysis.spectrum import band_power
from flightlab.control.gains import GainSet
from flightlab.sim.runner import PHYSICS_HZ, RunConditions, fly_run, prepare_run

MAX_DELAY = 0.2
"""Upper end of the bisection [s]."""

TOLERANCE = 0.002
"""Width at which the bisection stops [s]."""

OSCILLATION_BAND_HZ = (1.0, 10.0)
"""Band of the body-rate power the criterion watches [Hz]."""

GROWTH = 4.0
"""A delay is unstable when the body-rate power in the band exceeds this many times its value without delay."""


def bisect_margin(stable: Callable[[float], bool], low: float = 0.0, high: float = MAX_DELAY,
                  tolerance: float = TOLERANCE) -> float:
    """The largest delay [s] at which ``stable`` holds, by bisection on [low, high].

    ``stable(low)`` is taken to hold (the undelayed loop); if ``stable(high)`` holds, ``high`` is
    the margin. After the bisection the delay ``margin - tolerance`` is checked again: if it fails
    (stability not monotone in the delay), the bisection runs again on [low, margin - tolerance].
    """
    if stable(high):
        return high
    while True:
        lo, hi = low, high
        while hi - lo > tolerance:
            mid = 0.5 * (lo + hi)
            if stable(mid):
                lo = mid
            else:
                hi = mid
        check = lo - tolerance
        if check <= low or stable(check):
            return lo
        high = check


def power_growth(delayed: float, reference: float) -> float:
    """How many times the body-rate power of a delayed run exceeds the same run's without the
    delay (a delay is unstable above :data:`GROWTH`)."""
    return delayed / max(reference, 1e-12)


def body_rate_power(result) -> float:
    """Power of the true body rates p, q, r (summed) in :data:`OSCILLATION_BAND_HZ` [rad^2/s^2]."""
    t = result.t
    if len(t) < 16:
        return float("inf")
    return float(sum(band_power(t, result.true[:, i], *OSCILLATION_BAND_HZ) for i in (9, 10, 11)))


@dataclass(frozen=True)
class SeedMargin:
    """The delay margin of one seed: ``margin`` [s], ``reference_power`` (body-rate power without
    added delay [rad^2/s^2]), ``flights`` (delayed runs flown) and ``flies_without_delay`` (False:
    the run crashed without added delay, so its margin is 0 and no delay was tried)."""

    seed: int
    margin: float
    reference_power: float
    flights: int
    flies_without_delay: bool = True


def seed_margin(controller: str, gains: str | GainSet | None, run: RunConditions) -> SeedMargin:
    """:func:`bisect_margin` of one prepared run (the criterion of the module docstring)."""
    plain = fly_run(controller, gains, run)
    reference = body_rate_power(plain)
    if plain.crashed_at is not None:
        return SeedMargin(run.seed, 0.0, reference, 0, False)
    flown: dict[int, bool] = {}

    def stable(delay: float) -> bool:
        steps = int(round(delay * PHYSICS_HZ))
        if steps == 0:
            return True
        if steps not in flown:
            result = fly_run(controller, gains, run, steps / PHYSICS_HZ)
            flown[steps] = result.crashed_at is None and power_growth(body_rate_power(result), reference) <= GROWTH
        return flown[steps]

    margin = bisect_margin(stable)
    return SeedMargin(run.seed, round(int(round(margin * PHYSICS_HZ)) / PHYSICS_HZ, 6), reference, len(flown))


def delay_margin(controller: str, gains: str | GainSet | None, seeds, **conditions) -> list[SeedMargin]:
    """:func:`seed_margin` of each seed, its run prepared by :func:`flightlab.sim.runner.prepare_run`
    with ``conditions`` (``campaign``, ``mission`` ...); the gain set's margin is the smallest."""
    return [seed_margin(controller, gains, prepare_run(seed=int(seed), **conditions)) for seed in seeds]


def margin_of(margins: list[SeedMargin]) -> float:
    """The gain set's delay margin [s]: the smallest over the seeds."""
    return float(np.min([m.margin for m in margins]))
