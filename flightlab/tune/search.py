"""CMA-ES over a controller's free gains, with restarts, an equal budget per free parameter,
and every population's flights run in parallel (a fork pool)."""
from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from flightlab.control.gains import GainSet
from flightlab.errors import ConfigError
from flightlab.tune.objective import (Evaluation, Flight, Objective, delay_violation, fly_once, hover_violation, judge,
                                      underdamped_at_hover)
from flightlab.tune.space import free_parameters, from_search, search_bounds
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
    """

    gains: GainSet
    evaluation: Evaluation
    restart_values: list[float]
    restart_gains: list[GainSet] = field(default_factory=list)
    evaluations: int = 0
    budget_per_restart: int = 0
    agreeing: int = 1
    spread: float = np.nan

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



class Evaluator:
    """Evaluates populations of gain sets: the hover damping check first (no flight), then run 0
    with and without the added delay, then the other runs of the candidates that passed (again
    with and without it), all in one pool."""

    def __init__(self, controller: str, objective: Objective, jobs: int) -> None:
        self.controller, self.objective = controller, objective
        self.options = objective.simulate_options()
        self.delays = (0.0, objective.delay) if objective.delay > 0 else (0.0,)
        self.pool = fork_pool(jobs) if jobs > 1 else None

    def _map(self, tasks):
        if self.pool is None:
            return [_fly(t) for t in tasks]
        return awaited(self.pool.map_async(_fly, tasks, chunksize=1))

    def __call__(self, candidates: list[GainSet]) -> list[Evaluation]:
        deficits = [hover_violation(g, self.objective.min_damping) for g in candidates]
        flown = iter(self._fly_candidates([g for g, v in zip(candidates, deficits) if v == 0.0]))
        return [next(flown) if v == 0.0 else underdamped_at_hover(v, self.objective.min_damping) for v in deficits]

    def _fly_runs(self, candidates: list[GainSet], seeds: list[int]) -> list[list[list[Flight]]]:
        """``out[i][d][r]``: candidate i flown on ``seeds[r]`` with delay ``self.delays[d]``."""
        tasks = [(self.controller, g, seed, self.options, delay) for g in candidates for delay in self.delays
                 for seed in seeds]
        flown, m = self._map(tasks), len(seeds)
        per = len(self.delays) * m
        return [[flown[i * per + d * m:i * per + (d + 1) * m] for d in range(len(self.delays))]
                for i in range(len(candidates))]

    def _fly_candidates(self, candidates: list[GainSet]) -> list[Evaluation]:
        obj = self.objective
        first, rest = obj.seeds[:1], obj.seeds[1:]
        runs = self._fly_runs(candidates, first)
        checked = len(self.delays) > 1
        passed = [i for i, r in enumerate(runs) if not checked or delay_violation(r[1], r[0], obj) == 0.0]
        for i, more in zip(passed, self._fly_runs([candidates[i] for i in passed], rest)):
            for d in range(len(self.delays)):
                runs[i][d] += more[d]
        return [judge(r[0], r[1] if checked else None, obj) for r in runs]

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
         progress: Callable[[int, int, float], None] | None = None) -> TuneResult:
    """Tune ``start``'s free gains (:func:`~flightlab.tune.space.free_parameters`) by CMA-ES.

    The search runs ``restarts`` independent CMA-ES restarts, then more, up to ``max_restarts``,
    until the ``restarts`` best agree within :data:`RESTART_AGREEMENT`: a restart stuck at a worse
    local optimum does not cast doubt on an optimum that the others reach, and the stopping rule
    looks only at the restarts' own values.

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
    done = 0
    try:
        while len(best_per_restart) < restarts or (
                len(best_per_restart) < max_restarts
                and best_spread([b[0] for b in best_per_restart], restarts) > RESTART_AGREEMENT):
            planned = budget * max(restarts, len(best_per_restart) + 1)
            options = {"seed": seed + len(best_per_restart), "bounds": [lower, upper], "maxfevals": budget,
                       "verbose": -9, "verb_log": 0, "verb_disp": 0}
            if popsize:
                options["popsize"] = popsize
            es = cma.CMAEvolutionStrategy(np.zeros(n), SIGMA0, options)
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
            best_per_restart.append(best)
    except BaseException:
        evaluator.close(abandoned=True)
        raise
    evaluator.close()
    values = [b[0] for b in best_per_restart]
    k = int(np.argmin(values))
    return TuneResult(gains=from_search(start, best_per_restart[k][1], name), evaluation=best_per_restart[k][2],
                      restart_values=values, restart_gains=[from_search(start, b[1], name) for b in best_per_restart],
                      evaluations=done, budget_per_restart=budget, agreeing=restarts,
                      spread=best_spread(values, restarts))
