"""The tuning objective: one closed-loop cost and one set of constraints for every controller.

For a gain set, over the runs i = 0 .. N-1 flown with seeds ``first_seed + i`` (common random
numbers: every candidate meets the same drawn conditions and noise), on the campaign and on each
of its disturbance ``scenarios`` (the same seeds on each):

    J = mean over runs and scenarios [ IAE_x + IAE_y + IAE_z (sum of abs(e_k) at 100 Hz) ]
        + w * mean [ chattering ]                                          [IAE units]

IAE, chattering and motor power over the analysis's window: from the end of the take-off
(:attr:`flightlab.sim.runner.SimResult.mission_span`) to the end of the mission; the saturation
share, the flown share and the body-rate power of the delay check over the whole flight.

Two protocols are named in :data:`PROTOCOLS`. ``v2`` (the fair presets of docs/tuning.md): the
true-state IAE, chattering as :func:`flightlab.analysis.metrics.chattering_index` (total
variation per second of each Fig. 7 channel's percent signal: collective thrust over 4 T_max,
each torque over its full differential authority, summed [%/s]), the campaign alone, and the
delay check below on every run. ``v3``: the estimated-state IAE (what the controller can act on),
chattering as the motor-command power in 10-50 Hz
(:func:`flightlab.analysis.control_metrics.command_chattering`, mean over the motors [%^2]), the
five disturbance scenarios, one pass/fail flight with 60 ms of added delay in the search, and the
delay margin by bisection (:mod:`flightlab.tune.delay_margin`) as a constraint on each restart's
best, whose result is judged again on 20 seeds.

Constraints: no run crashes; the share of control periods with a motor command at 0 or at T_max
stays at or below a bound; every pole of the linearised hover loops (x and z,
:func:`flightlab.control.linear.hover_poles`) has a damping ratio of at least ``min_damping``
(0.3: a second-order mode overshoots at most 37 %); and with an added loop delay (``delay``) the
run still completes and is judged stable by ``delay_check``: ``iae-ratio``, a true position error
at most ``delay_iae_ratio`` times the true-state IAE of the same run without it, on every run
(one run is not enough: a BS+SMC set that rode out 40 ms on run 0 crashed with it on three of
the other four, its attitude oscillating to the tilt limits under bang-bang thrust); or
``oscillation``, the body-rate power in 1-10 Hz at most 4 times that of the run without the delay
(the criterion of the delay-margin bisection), on run 0. An infeasible gain set costs
:data:`INFEASIBLE` times 1 plus its crash and saturation violation (up to 2), times 2 plus its
worst run's delay violation (2 to 4; when run 0 fails, the other runs are not flown), or times 4
plus its damping deficit (4 to 5; not flown at all), so that the search is led back towards the
feasible region; a restart's best whose margin by bisection falls short of ``min_margin`` costs
times 2 plus the shortfall's share of it (2 to 3; :func:`flightlab.tune.search.judge_again`).
The damping check exists because the search finds cascades whose attitude loop is barely faster
than the position loop: unstable (a right-half-plane pole) or barely stable (damping 0.003) at
hover, they fly the mission in a pitch limit cycle of 15-20 deg held by the tilt limit with a
competitive IAE, which no flight-level cost rules out.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from functools import lru_cache

import numpy as np

from flightlab.analysis.control_metrics import command_chattering
from flightlab.analysis.metrics import chattering_index
from flightlab.control.gains import GainSet
from flightlab.errors import ConfigError
from flightlab.mission import Mission, get_mission
from flightlab.sim.runner import CONTROL_HZ, RunConditions, fly_run, prepare_run
from flightlab.tune.delay_margin import GROWTH, body_rate_power, power_growth
from flightlab.tune.space import MAX_SEARCH_FACTOR
from flightlab.vehicle import motor_pwm

INFEASIBLE = 1.0e6
"""Cost of an infeasible gain set, per unit of violation (far above any feasible cost)."""

FIRST_SEED = 1000
"""Tuning seeds start here; sample_logs/ and every reported number use seeds 0-9."""

STATES = ("true", "estimated")
"""Whose tracking error the IAE is of: the true state, or the estimate the controller saw."""

CHATTERING = {"variation": "%/s", "spectral": "%^2"}
"""Chattering measures and their units: the summed total variation per second of the four Fig. 7
channels, or the mean motor-command power in 10-50 Hz."""

SCENARIOS = ("payload-step", "motor-loss", "strong-gust", "crosswind", "delay-60ms")
"""The disturbance scenarios of the campaign presets (docs/simulator.md) that protocol v3 flies."""

SCENARIO_BASE = "paper-outdoor"
"""The campaign every scenario preset is built on (its ``base``)."""

DELAY_CHECKS = ("iae-ratio", "oscillation")
"""How a run flown with the added delay is judged (module docstring)."""

OSCILLATION_SPAN = 1000.0
"""Body-rate power growth beyond the bound at which the ``oscillation`` check's violation reaches
its cap: candidates oscillating 10x or 100x beyond the bound still differ, so the search is led
towards a stable delay response."""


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
        w on chattering [IAE per unit of the ``chattering`` measure: %/s or %^2].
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
        One of :data:`flightlab.sim.runner.ESTIMATORS` (None: ``simulate``'s default).
    mission : str or Mission
    state : str
        Whose tracking error the IAE is of (:data:`STATES`).
    chattering : str
        The chattering measure (:data:`CHATTERING`); w is in IAE per its unit.
    scenarios : tuple of str
        Campaigns flown besides ``campaign`` on the same seeds (disturbance scenarios), each
        weighted as the campaign.
    delay_check : str
        How the delayed flights are judged (:data:`DELAY_CHECKS`): ``iae-ratio`` on every run of
        the campaign, ``oscillation`` on run 0.
    final_runs : int
        Runs of the campaign and scenarios each restart's best is judged on again after the
        search (0: none; the search's own evaluation stands).
    min_margin : float
        Smallest delay margin by bisection [s] a restart's best must have (0: not checked).
    margin_seeds : int
        Seeds of that bisection (``first_seed`` on).
    max_box : float
        How far the search box may widen, x the start gain (every protocol:
        :data:`~flightlab.tune.space.MAX_SEARCH_FACTOR`; ``SEARCH_FACTOR``: not at all).
    protocol : str
        The name of the protocol these values start from (:data:`PROTOCOLS`), for provenance.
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
    state: str = "true"
    chattering: str = "variation"
    scenarios: tuple[str, ...] = ()
    delay_check: str = "iae-ratio"
    final_runs: int = 0
    min_margin: float = 0.0
    margin_seeds: int = 5
    max_box: float = MAX_SEARCH_FACTOR
    protocol: str = "v2"

    def __post_init__(self) -> None:
        for value, allowed, what in ((self.state, STATES, "state"), (self.chattering, CHATTERING, "chattering"),
                                     (self.delay_check, DELAY_CHECKS, "delay check")):
            if value not in allowed:
                raise ConfigError(None, f"unknown {what} {value!r} (use {', '.join(allowed)})")
        if self.scenarios and self.campaign != SCENARIO_BASE:
            raise ConfigError(None, f"the disturbance scenarios are {SCENARIO_BASE} with one disturbance each: tuning "
                                    f"on campaign {self.campaign or 'none'} with them would mix two campaigns "
                                    "(use --protocol v2, which flies the campaign alone)")

    @property
    def seeds(self) -> list[int]:
        """The common random numbers: seeds of runs 0 .. N-1."""
        return [self.first_seed + i for i in range(self.runs)]

    @property
    def spectra(self) -> bool:
        """Whether the objective reads the flights' motor or body-rate power."""
        return self.chattering == "spectral" or self.delay_check == "oscillation"

    @property
    def conditions(self) -> tuple[str | None, ...]:
        """The campaign, then each scenario: what every candidate is flown on."""
        return (self.campaign, *self.scenarios)

    def simulate_options(self, campaign: str | None = None) -> dict:
        """Keyword arguments of :func:`flightlab.sim.runner.simulate` for these conditions, on
        ``campaign`` (default: the objective's own campaign)."""
        options = {"mission": self.mission}
        campaign = campaign or self.campaign
        if campaign is not None:
            options["campaign"] = campaign
        if self.estimator is not None:
            options["estimator"] = self.estimator
        return options

    def record(self) -> dict:
        """The objective as plain data, for provenance."""
        out = asdict(self)
        out["mission"] = self.mission if isinstance(self.mission, str) else self.mission.name
        out["seeds"] = self.seeds
        out["scenarios"] = list(self.scenarios)
        return out



PROTOCOLS = {
    "v2": Objective(),
    "v3": Objective(weight=1000.0, delay=0.06, state="estimated", chattering="spectral", scenarios=SCENARIOS,
                    delay_check="oscillation", final_runs=20, min_margin=0.06, protocol="v3"),
}
"""The named tuning protocols (module docstring). v3's weight, chosen before any v3 result: 1 %^2
of motor power in 10-50 Hz (a ripple of 1.4 % of the PWM range on every motor) costs 1000 cm s,
the IAE of a mean error of 13.7 cm over the 73 s mission (14.9 cm over the 67 s after take-off)."""


@dataclass(frozen=True)
class Flight:
    """What the objective needs from one simulated flight.

    Attributes
    ----------
    flown : float
        Share of the mission flown (1: no crash).
    iae : tuple of float
        True-state IAE x, y, z [cm s].
    chattering : float
        Summed total variation per second of the Fig. 7 channels [%/s].
    saturated : int
        Control periods with a motor command at 0 or T_max.
    periods : int
        Control periods flown.
    iae_estimated : tuple of float
        IAE x, y, z of the estimate the controller saw [cm s].
    motor_power : float
        Mean motor-command power in 10-50 Hz [%^2].
    rate_power : float
        True body-rate power in 1-10 Hz [rad^2/s^2] (:func:`~flightlab.tune.delay_margin.body_rate_power`).
    condition : str
        The campaign or scenario flown.
    """

    flown: float
    iae: tuple[float, float, float]
    chattering: float
    saturated: int
    periods: int
    iae_estimated: tuple[float, float, float] = (np.nan, np.nan, np.nan)
    motor_power: float = np.nan
    rate_power: float = np.nan
    condition: str = ""

    def tracking(self, state: str) -> tuple[float, float, float]:
        """IAE x, y, z of ``state`` (:data:`STATES`)."""
        return self.iae if state == "true" else self.iae_estimated

    def chatter(self, measure: str) -> float:
        """Chattering by ``measure`` (:data:`CHATTERING`)."""
        return self.chattering if measure == "variation" else self.motor_power


@lru_cache(maxsize=128)   # v3 judges each restart's best on 20 seeds x 6 conditions
def _prepared(seed: int, options: tuple) -> RunConditions:
    return prepare_run(seed=seed, **dict(options))


def prepared(seed: int, options: dict) -> RunConditions:
    """Run ``seed``'s conditions under ``options`` (:meth:`Objective.simulate_options`), drawn once
    per process: every candidate flies the same ones."""
    return _prepared(seed, tuple(sorted(options.items())))


def fly_once(controller: str, gains: GainSet, seed: int, options: dict, delay: float = 0.0,
             spectra: bool = True) -> Flight:
    """Fly one run and reduce it to a :class:`Flight` (runs in a worker process); ``spectra``
    False leaves out the motor and body-rate powers (NaN), which protocol v2 does not use."""
    result = fly_run(controller, gains, prepared(seed, options), delay)
    n = len(result.t)
    mission = options["mission"]
    total = int(round((mission if isinstance(mission, Mission) else get_mission(mission)).duration * CONTROL_HZ)) + 1
    span = result.mission_span
    m = int(span.sum())
    error = np.abs(result.true[span, :3] - result.reference[span, :3])
    seen_error = np.abs(result.seen[span, :3] - result.reference[span, :3])
    vehicle = result.vehicle
    rp_max, yaw_max = vehicle.max_torques()
    scale = 100.0 / np.array([4.0 * vehicle.thrust_max, rp_max, rp_max, yaw_max])
    duration = max(m / CONTROL_HZ, 1e-9)
    chattering = (sum(chattering_index(result.control[span, i] * scale[i], duration) for i in range(4))
                  if m > 1 else 0.0)
    motors = result.motor_thrust
    saturated = int(np.sum(np.any((motors <= 0.0) | (motors >= vehicle.thrust_max), axis=1)))
    power = (command_chattering(result.t[span], motor_pwm(motors[span], vehicle))["chatter_motors"]
             if spectra and m >= 16 else np.nan)
    return Flight(flown=1.0 if result.crashed_at is None else n / total,
                  iae=tuple(float(v) for v in error.sum(axis=0)), chattering=float(chattering),
                  saturated=saturated, periods=n, iae_estimated=tuple(float(v) for v in seen_error.sum(axis=0)),
                  motor_power=float(power), rate_power=body_rate_power(result) if spectra else np.nan,
                  condition=str(options.get("campaign") or "explicit conditions"))


@dataclass(frozen=True)
class Evaluation:
    """The objective's verdict on one gain set.

    Attributes
    ----------
    value : float
        J if feasible, else INFEASIBLE (1 + violation).
    feasible : bool
    iae : tuple of float
        Mean IAE per axis x, y, z over the runs and scenarios, of the objective's ``state`` (NaN
        if not flown).
    chattering : float
        Mean chattering, in the objective's measure (:data:`CHATTERING`).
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
    """0 when every delayed run is stable, else how far the worst one is from it: in (0, 1] for a
    ratio above the bound (of the true-state IAE, its excess over the bound; or of the body-rate
    power for the ``oscillation`` check, on a log scale reaching 1 at :data:`OSCILLATION_SPAN`
    times the bound), 1 plus the unflown share (up to 2) for a crash. ``checks[i]`` is run i
    flown with the added delay, ``nominals[i]`` the same run without it."""
    if checks is None:
        return 0.0
    worst = 0.0
    for check, nominal in zip(checks, nominals):
        if check.flown < 1.0 or nominal.flown < 1.0:
            worst = max(worst, 2.0 - check.flown * nominal.flown)
            continue
        if objective.delay_check == "oscillation":   # power grows by orders of magnitude: a log scale
            ratio = power_growth(check.rate_power, nominal.rate_power)
            over = math.log(ratio / GROWTH) / math.log(OSCILLATION_SPAN) if ratio > GROWTH else 0.0
        else:
            over = sum(check.iae) / max(sum(nominal.iae), 1e-9) / objective.delay_iae_ratio - 1.0
        worst = max(worst, min(1.0, max(0.0, over)))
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
    """The :class:`Evaluation` of a gain set from its nominal flights (the campaign's runs first,
    then each scenario's) and the runs flown with the added delay (None: no delay check; they pair
    with the first nominal flights); when run 0 failed the check, the others were not flown."""
    late = delay_violation(checks, flights, objective)
    stable = None if checks is None else late == 0.0
    nan3 = (np.nan, np.nan, np.nan)
    if late > 0.0:
        return Evaluation(INFEASIBLE * (2.0 + late), False, nan3, np.nan, np.nan, False,
                          f"unstable with {1000 * objective.delay:.0f} ms of added loop delay")
    crashed = sum(1.0 - f.flown for f in flights) / len(flights)
    share = sum(f.saturated for f in flights) / max(sum(f.periods for f in flights), 1)
    over = max(0.0, share - objective.max_saturation) / max(objective.max_saturation, 1e-9)
    iae = tuple(float(np.mean([f.tracking(objective.state)[k] for f in flights])) for k in range(3))
    chattering = float(np.mean([f.chatter(objective.chattering) for f in flights]))
    where = sorted({f.condition for f in flights if f.flown < 1.0})
    reasons = [text for bad, text in ((crashed > 0, f"a run crashed ({', '.join(where)})"),
                                      (over > 0, f"saturation share {share:.3f} > {objective.max_saturation}")) if bad]
    if reasons:
        violation = min(crashed + over, 1.0)
        return Evaluation(INFEASIBLE * (1.0 + violation), False, iae, chattering, share, stable, "; ".join(reasons))
    return Evaluation(sum(iae) + objective.weight * chattering, True, iae, chattering, share, stable, "")
