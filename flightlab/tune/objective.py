"""The tuning objective: one closed-loop cost and one set of constraints for every controller.

For a gain set, over the runs i = 0 .. N-1 flown with seeds ``first_seed + i`` (common random
numbers: every candidate meets the same drawn conditions and noise):

    J = mean_i [ IAE_x + IAE_y + IAE_z (true state, sum of abs(e_k) at 100 Hz) ]
        + w * mean_i [ chattering of the four Fig. 7 channels, summed ]      [IAE units]

where chattering is :func:`flightlab.analysis.metrics.chattering_index` (total variation per
second of each channel's percent signal: collective thrust over 4 T_max, each torque over its
full differential authority), w is in IAE units per %/s. Constraints: no run crashes; the share
of control periods with a motor command at 0 or at T_max stays at or below a bound; every pole
of the linearised hover loops (x and z, :func:`flightlab.control.linear.hover_poles`) has a
damping ratio of at least ``min_damping`` (0.3: a second-order mode overshoots at most 37 %); and
with an added loop delay (40 ms by default) every run still completes with a true position error
at most ``delay_iae_ratio`` times the true-state IAE of the same run without it (delay margin,
checked by simulation with the estimator and the sensor delays in the loop, on every run: one run
is not enough, a BS+SMC set that rode out the delay on run 0 crashed with it on three of the
other four, its attitude oscillating to the tilt limits under bang-bang thrust). An infeasible
gain set costs :data:`INFEASIBLE` times 1 plus its crash and saturation violation (up to 2),
times 2 plus its worst run's delay violation (2 to 4; when run 0 fails, the other runs are not
flown), or times 4 plus its damping deficit (4 to 5; not flown at all), so that the search is
led back towards the feasible region.
The damping check exists because the search finds cascades whose attitude loop is barely faster
than the position loop: unstable (a right-half-plane pole) or barely stable (damping 0.003) at
hover, they fly the mission in a pitch limit cycle of 15-20 deg held by the tilt limit with a
competitive IAE, which no flight-level cost rules out.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from functools import lru_cache

import numpy as np

from flightlab.analysis.metrics import chattering_index
from flightlab.control.gains import GainSet
from flightlab.mission import Mission, get_mission
from flightlab.sim.runner import CONTROL_HZ, RunConditions, fly_run, prepare_run

INFEASIBLE = 1.0e6
"""Cost of an infeasible gain set, per unit of violation (far above any feasible cost)."""

FIRST_SEED = 1000
"""Tuning seeds start here; sample_logs/ and every reported number use seeds 0-9."""


@dataclass(frozen=True)
class Objective:
    """What a gain set is judged by (see the module docstring).

    Attributes
    ----------
    runs : int
        N, runs per evaluation.
    first_seed : int
        Seed of run 0.
    weight : float
        w [IAE per %/s] on chattering.
    max_saturation : float
        Bound of the motor saturation share (0-1).
    min_damping : float
        Smallest damping ratio allowed of a linearised hover pole (real poles count as 1).
    delay : float
        Added loop delay of the stability check [s] (0: no check).
    delay_iae_ratio : float
        Largest ratio of the delayed run's true-state IAE (x + y + z) to the same run's without
        the delay that still counts as stable.
    campaign : str or None
        Campaign name or TOML file (None: ``simulate``'s explicit conditions).
    estimator : str or None
        ``ekf``, ``ideal`` or ``raw`` (None: ``simulate``'s default).
    mission : str or Mission
    """

    runs: int = 5
    first_seed: int = FIRST_SEED
    weight: float = 3.0
    max_saturation: float = 0.05
    min_damping: float = 0.3
    delay: float = 0.04
    delay_iae_ratio: float = 1.5
    campaign: str | None = "paper-outdoor"
    estimator: str | None = None
    mission: str | Mission = "paper-smooth"

    @property
    def seeds(self) -> list[int]:
        """The common random numbers: seeds of runs 0 .. N-1."""
        return [self.first_seed + i for i in range(self.runs)]

    def simulate_options(self) -> dict:
        """Keyword arguments of :func:`flightlab.sim.runner.simulate` for these conditions."""
        options = {"mission": self.mission}
        if self.campaign is not None:
            options["campaign"] = self.campaign
        if self.estimator is not None:
            options["estimator"] = self.estimator
        return options

    def record(self) -> dict:
        """The objective as plain data, for provenance."""
        out = asdict(self)
        out["mission"] = self.mission if isinstance(self.mission, str) else self.mission.name
        out["seeds"] = self.seeds
        return out


@dataclass(frozen=True)
class Flight:
    """What the objective needs from one simulated flight."""

    flown: float
    iae: tuple[float, float, float]
    chattering: float
    saturated: int
    periods: int


@lru_cache(maxsize=32)
def _prepared(seed: int, options: tuple) -> RunConditions:
    """Run ``seed``'s conditions, drawn once per process: every candidate flies the same ones."""
    return prepare_run(seed=seed, **dict(options))


def fly_once(controller: str, gains: GainSet, seed: int, options: dict, delay: float = 0.0) -> Flight:
    """Fly one run and reduce it to a :class:`Flight` (runs in a worker process)."""
    result = fly_run(controller, gains, _prepared(seed, tuple(sorted(options.items()))), delay)
    n = len(result.t)
    mission = options["mission"]
    total = int(round((mission if isinstance(mission, Mission) else get_mission(mission)).duration * CONTROL_HZ)) + 1
    error = np.abs(result.true[:, :3] - result.reference[:, :3])
    vehicle = result.vehicle
    rp_max, yaw_max = vehicle.max_torques()
    scale = 100.0 / np.array([4.0 * vehicle.thrust_max, rp_max, rp_max, yaw_max])
    duration = max(n / CONTROL_HZ, 1e-9)
    chattering = sum(chattering_index(result.control[:, i] * scale[i], duration) for i in range(4)) if n > 1 else 0.0
    motors = result.motor_thrust
    saturated = int(np.sum(np.any((motors <= 0.0) | (motors >= vehicle.thrust_max), axis=1)))
    return Flight(flown=1.0 if result.crashed_at is None else n / total,
                  iae=tuple(float(v) for v in error.sum(axis=0)), chattering=float(chattering),
                  saturated=saturated, periods=n)


@dataclass(frozen=True)
class Evaluation:
    """The objective's verdict on one gain set.

    Attributes
    ----------
    value : float
        J if feasible, else INFEASIBLE (1 + violation).
    feasible : bool
    iae : tuple of float
        Mean true-state IAE per axis x, y, z over the runs (NaN if not flown).
    chattering : float
        Mean summed chattering [%/s].
    saturation : float
        Motor saturation share over all runs.
    delay_stable : bool or None
        The delay check (None: not run).
    reason : str
        Why it is infeasible ("" if feasible).
    """

    value: float
    feasible: bool
    iae: tuple[float, float, float]
    chattering: float
    saturation: float
    delay_stable: bool | None
    reason: str


def delay_violation(checks: list[Flight] | None, nominals: list[Flight], objective: Objective) -> float:
    """0 when every delayed run is stable, else how far the worst one is from it: in (0, 1] for
    an IAE ratio above the bound, 1 plus the unflown share (up to 2) for a crash. ``checks[i]``
    is run i flown with the added delay, ``nominals[i]`` the same run without it."""
    if checks is None:
        return 0.0
    worst = 0.0
    for check, nominal in zip(checks, nominals):
        if check.flown < 1.0 or nominal.flown < 1.0:
            worst = max(worst, 2.0 - check.flown * nominal.flown)
            continue
        ratio = sum(check.iae) / max(sum(nominal.iae), 1e-9)
        worst = max(worst, min(1.0, max(0.0, ratio / objective.delay_iae_ratio - 1.0)))
    return worst


def damping_ratios(poles: np.ndarray) -> np.ndarray:
    """Damping ratio -Re(p)/abs(p) of each pole (1 for a stable real pole, negative if unstable)."""
    return -poles.real / np.maximum(np.abs(poles), 1e-12)


def hover_violation(gains: GainSet, min_damping: float) -> float:
    """How far the least damped linearised hover pole (x and z loops) is below ``min_damping``:
    0 when every pole is damped enough, else the deficit of its damping ratio, capped at 1. A loop
    whose law has no linearisation (sign(S) without a boundary layer) is not checked."""
    from flightlab.control.linear import hover_poles

    poles = np.concatenate(list(hover_poles(gains).values()))
    poles = poles[np.isfinite(poles)]
    if not len(poles):
        return 0.0
    deficit = min_damping - float(damping_ratios(poles).min())
    return 0.0 if deficit <= 0.0 else min(1.0, deficit)


def underdamped_at_hover(violation: float, min_damping: float) -> Evaluation:
    """The :class:`Evaluation` of a gain set with a hover pole damped less than ``min_damping`` (not flown)."""
    nan3 = (np.nan, np.nan, np.nan)
    return Evaluation(INFEASIBLE * (4.0 + violation), False, nan3, np.nan, np.nan, None,
                      f"a linearised hover pole has a damping ratio below {min_damping:g}")


def judge(flights: list[Flight], checks: list[Flight] | None, objective: Objective) -> Evaluation:
    """The :class:`Evaluation` of a gain set from its nominal flights and the same runs flown with
    the added delay (None: no delay check); when run 0 failed the check, the others were not flown."""
    late = delay_violation(checks, flights, objective)
    stable = None if checks is None else late == 0.0
    nan3 = (np.nan, np.nan, np.nan)
    if late > 0.0:
        return Evaluation(INFEASIBLE * (2.0 + late), False, nan3, np.nan, np.nan, False,
                          f"unstable with {1000 * objective.delay:.0f} ms of added loop delay")
    crashed = sum(1.0 - f.flown for f in flights) / len(flights)
    share = sum(f.saturated for f in flights) / max(sum(f.periods for f in flights), 1)
    over = max(0.0, share - objective.max_saturation) / max(objective.max_saturation, 1e-9)
    iae = tuple(float(np.mean([f.iae[k] for f in flights])) for k in range(3))
    chattering = float(np.mean([f.chattering for f in flights]))
    reasons = [text for bad, text in ((crashed > 0, "a run crashed"),
                                      (over > 0, f"saturation share {share:.3f} > {objective.max_saturation}")) if bad]
    if reasons:
        violation = min(crashed + over, 1.0)
        return Evaluation(INFEASIBLE * (1.0 + violation), False, iae, chattering, share, stable, "; ".join(reasons))
    return Evaluation(sum(iae) + objective.weight * chattering, True, iae, chattering, share, stable, "")
