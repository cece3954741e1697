"""CMA-ES over a controller's free gains, with restarts, an equal budget per free parameter,
and every population's flights run in parallel (a fork pool)."""
from __future__ import annotations

import copy
import os
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from flightlab.control.gains import GainSet
from flightlab.errors import ConfigError
from flightlab.tune.delay_margin import margin_of, seed_margin
from flightlab.tune.objective import (INFEASIBLE, Evaluation, Flight, Objective, delay_violation, fly_once,
                                      hover_violation, judge, prepared, underdamped_at_hover)
from flightlab.tune.space import BoundHit, bound_hits, free_parameters, from_search, search_bounds, widen
from flightlab.workers import awaited, fork_pool, stop_pool

SIGMA0 = 0.5
"""Initial CMA-ES step size on the log-gain scale (a factor of about 1.65)."""

RESTART_AGREEMENT = 0.02
"""Restarts agree when their best objectives lie within 2 % of the best."""


@dataclass
class TuneResult:
    """The outcome of :func:`tune`.

    Attributes
    ----------
    gains : GainSet
        The best gain set over all restarts.
    evaluation : Evaluation
        Its evaluation.
    restart_values : list of float
        Best objective of each restart, in the order run.
    restart_gains : list of GainSet
    evaluations : int
        Gain sets evaluated in all.
    budget_per_restart : int
        Evaluations per restart (the budget per free parameter times their number).
    agreeing : int
        How many of the best restarts must agree (the ``restarts`` asked for).
    spread : float
        (worst - best) / best over the ``agreeing`` best restarts' objectives.
    final : list of Evaluation
        Each restart's best judged again on the objective's ``final_runs`` (empty: not judged).
    margins : list of float
        Each restart's best's delay margin by bisection [s] (empty: not checked).
    widened : list of (int, BoundHit)
        Each widening of the box: the restart it happened in and the gain at the bound.
    continuations : int
        Searches run on after a widening (each with the budget of a restart).
    at_bound : list of BoundHit
        The result's gains still within 2 % of a bound of the final box (at the cap).
    lower, upper : list of float
        The final box (log of gain over start gain).
    """

    gains: GainSet
    evaluation: Evaluation
    restart_values: list[float]
    restart_gains: list[GainSet] = field(default_factory=list)
    evaluations: int = 0
    budget_per_restart: int = 0
    agreeing: int = 1
    spread: float = np.nan
    final: list[Evaluation] = field(default_factory=list)
    margins: list[float] = field(default_factory=list)
    widened: list[tuple[int, BoundHit]] = field(default_factory=list)
    continuations: int = 0
    at_bound: list[BoundHit] = field(default_factory=list)
    lower: list[float] = field(default_factory=list)
    upper: list[float] = field(default_factory=list)

    @property
    def restarts_agree(self) -> bool:
        """Whether at least two restarts must agree, the best is feasible and the ``agreeing``
        best restarts lie within :data:`RESTART_AGREEMENT` of it."""
        return bool(self.agreeing > 1 and self.evaluation.feasible and self.spread <= RESTART_AGREEMENT)


def best_spread(values: list[float], k: int) -> float:
    """(worst - best) / best over the ``k`` smallest of ``values``."""
    best = sorted(values)[:k]
    return float((best[-1] - best[0]) / best[0])


def _fly(task):
    return fly_once(*task)


def _margin(task):
    controller, gains, seed, options = task
    return seed_margin(controller, gains, prepared(seed, options))


Plan = list[tuple[int, int, float]]
"""Flights to fly per candidate: (index into the objective's conditions, seed, added delay [s])."""


class Evaluator:
    """Evaluates populations of gain sets: the hover damping check first (no flight), then run 0
    of the campaign with and without the added delay, then the other runs and the scenarios of
    the candidates that passed (with the delay again on every run for the ``iae-ratio`` check),
    all in one pool."""

    def __init__(self, controller: str, objective: Objective, jobs: int) -> None:
        self.controller, self.objective = controller, objective
        self.pool = fork_pool(jobs) if jobs > 1 else None

    @property
    def options(self) -> list[dict]:
        """The simulate options of each of the objective's conditions (campaign, then scenarios)."""
        return [self.objective.simulate_options(c) for c in self.objective.conditions]

    def _map(self, work, tasks):
        if self.pool is None:
            return [work(t) for t in tasks]
        return awaited(self.pool.map_async(work, tasks, chunksize=1))

    def judged_on(self, objective: Objective) -> Evaluator:
        """This evaluator (its pool) with another objective."""
        other = copy.copy(self)
        other.objective = objective
        return other

    def margins(self, candidates: list[GainSet]) -> list[float]:
        """Each candidate's delay margin by bisection [s] over the objective's ``margin_seeds``
        seeds of its campaign (:mod:`flightlab.tune.delay_margin`), flown in the pool."""
        obj = self.objective
        seeds = [obj.first_seed + i for i in range(obj.margin_seeds)]
        campaign = self.options[0]
        tasks = [(self.controller, g, seed, campaign) for g in candidates for seed in seeds]
        found, m = self._map(_margin, tasks), len(seeds)
        return [margin_of(found[i * m:(i + 1) * m]) for i in range(len(candidates))]

    def __call__(self, candidates: list[GainSet]) -> list[Evaluation]:
        deficits = [hover_violation(g, self.objective.min_damping) for g in candidates]
        flown = iter(self._fly_candidates([g for g, v in zip(candidates, deficits) if v == 0.0]))
        return [next(flown) if v == 0.0 else underdamped_at_hover(v, self.objective.min_damping) for v in deficits]

    def plans(self) -> tuple[Plan, Plan]:
        """The flights of a candidate before and after its run 0 passed the delay check."""
        obj = self.objective
        first, *others = obj.seeds
        before = [(0, first, 0.0)] + ([(0, first, obj.delay)] if obj.delay > 0 else [])
        after = [(0, s, 0.0) for s in others] + [(c, s, 0.0) for c in range(1, len(obj.conditions)) for s in obj.seeds]
        if obj.delay > 0 and obj.delay_check == "iae-ratio":
            after += [(0, s, obj.delay) for s in others]
        return before, after

    def _fly_plan(self, candidates: list[GainSet], plan: Plan) -> list[dict]:
        """Per candidate, each flight of ``plan`` by its (condition, seed, delay)."""
        options = self.options
        tasks = [(self.controller, g, seed, options[c], delay, self.objective.spectra)
                 for g in candidates for c, seed, delay in plan]
        flown, m = self._map(_fly, tasks), len(plan)
        return [dict(zip(plan, flown[i * m:(i + 1) * m])) for i in range(len(candidates))]

    def _split(self, flights: dict) -> tuple[list[Flight], list[Flight] | None]:
        """The nominal flights (the campaign's seeds, then each scenario's) and the delayed ones
        (None without a delay check), in the order :func:`judge` pairs them."""
        obj = self.objective
        nominal = [flights[(c, s, 0.0)] for c in range(len(obj.conditions)) for s in obj.seeds
                   if (c, s, 0.0) in flights]
        late = [flights[(0, s, obj.delay)] for s in obj.seeds if (0, s, obj.delay) in flights]
        return nominal, late if obj.delay > 0 else None

    def _fly_candidates(self, candidates: list[GainSet]) -> list[Evaluation]:
        before, after = self.plans()
        runs = self._fly_plan(candidates, before)
        passed = []
        for i, r in enumerate(runs):
            nominal, late = self._split(r)
            if delay_violation(late, nominal, self.objective) == 0.0:
                passed.append(i)
        for i, more in zip(passed, self._fly_plan([candidates[i] for i in passed], after)):
            runs[i].update(more)
        return [judge(*self._split(r), self.objective) for r in runs]

    def close(self, abandoned: bool = False) -> None:
        """Stop the worker processes: when they are idle, or at once if the search is ``abandoned``."""
        if self.pool and abandoned:
            stop_pool(self.pool)
        elif self.pool:
            self.pool.close()
            self.pool.join()


def tune(start: GainSet, objective: Objective, evals_per_parameter: int = 60, restarts: int = 3,
         seed: int = 1, jobs: int | None = None, popsize: int | None = None,
         max_restarts: int | None = None,
         progress: Callable[[int, int, float], None] | None = None,
         stage: Callable[[str], None] | None = None) -> TuneResult:
    """Tune ``start``'s free gains (:func:`~flightlab.tune.space.free_parameters`) by CMA-ES.

    The search runs ``restarts`` independent CMA-ES restarts, then more, up to ``max_restarts``,
    until the ``restarts`` best agree within :data:`RESTART_AGREEMENT`: a restart stuck at a worse
    local optimum does not cast doubt on an optimum that the others reach, and the stopping rule
    looks only at the restarts' own values. A restart whose best has a gain within 2 % of a bound
    of the box widens that side (:func:`~flightlab.tune.space.widen`, up to the objective's
    ``max_box`` x the start) and searches on from its best point with another budget, until no
    gain is at a bound it can widen; the box stays widened for the restarts after it. Each restart's best is then judged again
    (:func:`judge_again`) where the objective asks for it, and the result is the best of those.

    Parameters
    ----------
    start : GainSet
        Starting gain set; it fixes the controller and every gain that is not searched.
    objective : Objective
    evals_per_parameter : int
        Evaluation budget per free parameter and restart (the same for every controller).
    restarts : int
        Restarts that must agree (seeds ``seed``, ``seed + 1``, ...).
    seed : int
        Seed of the first restart's CMA-ES (>= 1); with the objective's seeds, the result is
        deterministic.
    jobs : int, optional
        Worker processes (default: the number of CPUs).
    popsize : int, optional
        CMA-ES population (default: 4 + 3 ln n).
    max_restarts : int, optional
        Most restarts to run (default: ``restarts``, no extra restart).
    progress : callable, optional
        ``progress(evaluations_done, evaluations_planned, best_value)`` after each population.
    stage : callable, optional
        ``stage(text)`` when the search ends and each restart's best is judged again.
    """
    import cma

    max_restarts = max(restarts, max_restarts or restarts)
    if restarts < 1 or evals_per_parameter < 1 or seed < 1:
        raise ConfigError(None, "tuning needs restarts >= 1, evals-per-parameter >= 1 and seed >= 1")
    n = len(free_parameters(start))
    budget = evals_per_parameter * n
    lower, upper = search_bounds(start)
    evaluator = Evaluator(start.controller, objective, jobs or os.cpu_count() or 1)
    name = f"{start.name}-tuned"
    best_per_restart: list[tuple[float, np.ndarray, Evaluation]] = []
    widened: list[tuple[int, BoundHit]] = []
    done = continuations = 0

    def search(x0: np.ndarray, restart: int) -> tuple[float, np.ndarray, Evaluation]:
        nonlocal done
        planned = budget * (max(restarts, restart + 1) + continuations)
        options = {"seed": seed + restart, "bounds": [lower, upper], "maxfevals": budget,
                   "verbose": -9, "verb_log": 0, "verb_disp": 0}
        if popsize:
            options["popsize"] = popsize
        es = cma.CMAEvolutionStrategy(x0, SIGMA0, options)
        best: tuple[float, np.ndarray, Evaluation] | None = None
        used = 0
        while used < budget:
            points = es.ask()[:budget - used]
            evaluations = evaluator([from_search(start, x, name) for x in points])
            values = [e.value for e in evaluations]
            if len(points) == es.popsize:
                es.tell(points, values)
            for x, e in zip(points, evaluations):
                if best is None or e.value < best[0]:
                    best = (e.value, np.array(x), e)
            used += len(points)
            done += len(points)
            if progress:
                progress(done, planned, min(b[0] for b in best_per_restart + [best]))
        return best

    try:
        while len(best_per_restart) < restarts or (
                len(best_per_restart) < max_restarts
                and best_spread([b[0] for b in best_per_restart], restarts) > RESTART_AGREEMENT):
            restart = len(best_per_restart)
            best = search(np.zeros(n), restart)
            while best[2].feasible:   # a gain at a bound of the box: widen that side and search on from the best
                lower, upper, grown = widen(bound_hits(best[1], lower, upper), lower, upper, objective.max_box)
                if not grown:
                    break
                widened += [(restart, hit) for hit in grown]
                continuations += 1
                further = search(best[1], restart)
                best = further if further[0] < best[0] else best
            best_per_restart.append(best)
        values = [b[0] for b in best_per_restart]
        gains = [from_search(start, b[1], name) for b in best_per_restart]
        if stage and (objective.final_runs or objective.min_margin > 0):
            stage(f"judging each restart's best on {max(objective.runs, objective.final_runs)} seeds"
                  + (" and bisecting its delay margin" if objective.min_margin > 0 else ""))
        final, margins = judge_again(evaluator, gains, objective, [b[2] for b in best_per_restart])
    except BaseException:
        evaluator.close(abandoned=True)
        raise
    evaluator.close()
    ranked = [e.value for e in final] if final else values
    k = int(np.argmin(ranked))
    return TuneResult(gains=gains[k], evaluation=final[k] if final else best_per_restart[k][2],
                      restart_values=values, restart_gains=gains, evaluations=done, budget_per_restart=budget,
                      agreeing=restarts, spread=best_spread(values, restarts), final=final, margins=margins,
                      widened=widened, continuations=continuations, at_bound=bound_hits(best_per_restart[k][1], lower, upper),
                      lower=list(lower), upper=list(upper))


def judge_again(evaluator: Evaluator, gains: list[GainSet], objective: Objective,
                searched: list[Evaluation]) -> tuple[list[Evaluation], list[float]]:
    """Each restart's best judged on the objective's ``final_runs`` (at least its ``runs``) and,
    where still feasible, its delay margin by bisection, where the objective asks for them: a
    best whose margin is below ``min_margin`` is infeasible, at :data:`INFEASIBLE` times 2 plus
    its shortfall over ``min_margin`` (2 to 3). Returns (evaluations, margins [s], NaN where not
    bisected), each empty where not asked for. ``searched`` holds the search's own evaluations,
    which stand where the final runs are no more than the search's."""
    if not objective.final_runs and not objective.min_margin > 0:
        return [], []
    runs = max(objective.runs, objective.final_runs)
    final = evaluator.judged_on(replace(objective, runs=runs))(gains) if runs > objective.runs else list(searched)
    if not objective.min_margin > 0:
        return final, []
    feasible = [i for i, e in enumerate(final) if e.feasible]
    margins = [float("nan")] * len(gains)
    for i, margin in zip(feasible, evaluator.margins([gains[i] for i in feasible])):
        margins[i] = margin
        if margin < objective.min_margin - 1e-9:
            short = (objective.min_margin - margin) / objective.min_margin
            final[i] = replace(final[i], value=INFEASIBLE * (2.0 + short), feasible=False,
                               reason=f"delay margin {1000 * margin:.0f} ms < {1000 * objective.min_margin:.0f} ms")
    return final, margins
