"""Tuning protocol v3: estimated-state IAE, motor-command power, scenarios, the oscillation delay
check, the box widened at a bound, each restart's best judged again with its delay margin."""
from __future__ import annotations

import math
import tomllib
from dataclasses import replace
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import flightlab
from flightlab.analysis.control_metrics import controller_metrics
from flightlab.analysis.metrics import flight_metrics
from flightlab.cli import app
from flightlab.control.gains import load_gains
from flightlab.io.simlog import write_sim_ulog
from flightlab.mission import get_mission
from flightlab.sim.runner import simulate
from flightlab.tune import search
from flightlab.tune.objective import (INFEASIBLE, PROTOCOLS, SCENARIOS, Evaluation, Flight, Objective, delay_violation,
                                      fly_once, judge)
from flightlab.tune.search import Evaluator, tune
from flightlab.tune.space import MAX_SEARCH_FACTOR, SEARCH_FACTOR, bound_hits, search_bounds, start_values, widen
from tuned_headers import header_of, margin_holds, objective_of, result_holds, steps_hold

V3 = PROTOCOLS["v3"]


def _flight(flown=1.0, iae=(1.0, 2.0, 3.0), seen=(4.0, 5.0, 6.0), power=0.5, rate_power=1.0, condition="c"):
    return Flight(flown=flown, iae=iae, chattering=10.0, saturated=0, periods=100, iae_estimated=seen,
                  motor_power=power, rate_power=rate_power, condition=condition)


def test_v3_flies_the_estimated_state_motor_power_and_the_five_scenarios():
    assert (V3.state, V3.chattering, V3.scenarios, V3.delay, V3.delay_check) == (
        "estimated", "spectral", SCENARIOS, 0.06, "oscillation")
    assert (V3.final_runs, V3.min_margin, V3.runs, V3.first_seed, V3.max_box) == (20, 0.06, 5, 1000, 100.0)
    assert V3.conditions == ("paper-outdoor", "payload-step", "motor-loss", "strong-gust", "crosswind", "delay-60ms")
    for scenario in SCENARIOS:   # each a disturbance on the campaign the protocol flies
        text = (resources.files("flightlab.campaign") / f"presets/{scenario}.toml").read_text()
        assert tomllib.loads(text)["base"] == V3.campaign, scenario
    assert PROTOCOLS["v2"] == Objective() and Objective().max_box == MAX_SEARCH_FACTOR   # both widen the box
    with pytest.raises(flightlab.errors.ConfigError, match="unknown state 'measured'"):
        Objective(state="measured")
    with pytest.raises(flightlab.errors.ConfigError, match="would mix two campaigns"):
        replace(V3, campaign="crosswind")


def test_the_search_flies_run_0_with_the_delay_then_the_rest_and_every_scenario():
    before, after = Evaluator("pd", V3, jobs=1).plans()
    assert before == [(0, 1000, 0.0), (0, 1000, 0.06)]
    assert sorted(after) == sorted([(0, s, 0.0) for s in range(1001, 1005)]
                                   + [(c, s, 0.0) for c in range(1, 6) for s in range(1000, 1005)])
    v2_before, v2_after = Evaluator("pd", PROTOCOLS["v2"], jobs=1).plans()   # the delay on every run
    assert v2_before == [(0, 1000, 0.0), (0, 1000, 0.04)]
    assert sorted(v2_after) == sorted([(0, s, d) for s in range(1001, 1005) for d in (0.0, 0.04)])


@pytest.mark.parametrize("check", ["oscillation", "iae-ratio"])
def test_each_delayed_run_is_judged_against_its_own_seeds_nominal_run(check):
    """Every flight of the plan labelled by its (condition, seed, delay): the nominal flights come
    campaign first, seed by seed, then each scenario; each delayed flight pairs with its seed's."""
    evaluator = Evaluator("pd", replace(V3, delay_check=check), jobs=1)
    before, after = evaluator.plans()
    flights = {key: _flight(condition=f"{key[0]}:{key[1]}:{key[2]}") for key in before + after}
    nominal, late = evaluator._split(flights)
    assert [f.condition for f in nominal] == [f"{c}:{s}:0.0" for c in range(6) for s in range(1000, 1005)]
    seeds = range(1000, 1005) if check == "iae-ratio" else range(1000, 1001)
    assert [f.condition for f in late] == [f"0:{s}:0.06" for s in seeds]
    assert all(a.condition.split(":")[:2] == b.condition.split(":")[:2] for a, b in zip(late, nominal))


def test_judge_averages_runs_and_scenarios_in_the_objectives_measures():
    flights = [_flight(seen=(1.0, 1.0, 1.0), power=0.2), _flight(seen=(3.0, 3.0, 3.0), power=0.4)]
    ev = judge(flights, None, V3)
    assert ev.feasible and ev.iae == (2.0, 2.0, 2.0) and ev.chattering == pytest.approx(0.3)
    assert ev.value == pytest.approx(6.0 + 1000 * 0.3)
    v2 = judge(flights, None, PROTOCOLS["v2"])
    assert v2.iae == (1.0, 2.0, 3.0) and v2.value == pytest.approx(6.0 + 3.0 * 10.0)
    crashed = judge(flights + [_flight(flown=0.4, condition="motor-loss")], None, V3)
    assert not crashed.feasible and crashed.reason == "a run crashed (motor-loss)"
    assert crashed.value == pytest.approx(INFEASIBLE * (1 + 0.6 / 3))


def test_the_oscillation_check_bounds_the_body_rate_power_growth():
    nominal = [_flight(rate_power=2.0)]
    assert delay_violation([_flight(rate_power=8.0)], nominal, V3) == 0.0          # 4x: the bound
    assert delay_violation([_flight(rate_power=80.0)], nominal, V3) == pytest.approx(1 / 3)   # 10x the bound
    assert delay_violation([_flight(rate_power=800.0)], nominal, V3) == pytest.approx(2 / 3)
    assert delay_violation([_flight(rate_power=1e6)], nominal, V3) == 1.0
    assert delay_violation([_flight(flown=0.3)], nominal, V3) == pytest.approx(1.7)


def test_v3_flight_terms_match_the_log_metrics(tmp_path):
    """The estimated-state IAE and the motor-command power as analysis computes them from the written log."""
    gains = load_gains("fair-pd")
    flight = fly_once("pd", gains, 3, {"mission": "paper-smooth", "campaign": "paper-outdoor"})
    result = simulate("pd", gains, seed=3, mission="paper-smooth", campaign="paper-outdoor")
    log = flightlab.load(write_sim_ulog(result, tmp_path / "r.ulg"))
    metrics, control = flight_metrics(log), controller_metrics(log)
    for k, axis in enumerate("xyz"):
        assert flight.iae_estimated[k] == pytest.approx(metrics[f"iae_paper_{axis}"], rel=0.01)
    assert flight.motor_power == pytest.approx(control["chatter_motors"], rel=0.05)
    assert flight.condition == "paper-outdoor" and flight.rate_power > 0


def test_a_gain_at_a_bound_is_found_and_its_side_widened_to_the_cap():
    lower, upper = search_bounds(load_gains("fair-pd"))
    near = math.log(1.019)
    hits = bound_hits([lower[0] + near, 0.0, upper[2] - near, 0.0, 0.0, upper[5] - 0.03], lower, upper)
    assert [(h.index, h.side, h.factor) for h in hits] == [(0, -1, pytest.approx(10.0)), (2, 1, pytest.approx(10.0))]
    lo, up, grown = widen(hits, lower, upper)
    assert grown == hits and lo[0] == pytest.approx(-math.log(MAX_SEARCH_FACTOR)) and up[2] == pytest.approx(math.log(100))
    assert lo[1:] == lower[1:] and up[:2] == upper[:2]
    again, capped = bound_hits([lo[0], 0, 0, 0, 0, 0], lo, up), widen(bound_hits([lo[0], 0, 0, 0, 0, 0], lo, up), lo, up)
    assert again[0].factor == pytest.approx(100.0) and capped[2] == [] and capped[0] == lo   # at the cap: not widened


class _Bowl:
    """An evaluator whose objective is (log gain ratio - optimum)^2 per free gain: no flight."""

    def __init__(self, optimum, margins=None):
        self.optimum, self._margins, self.objective = np.asarray(optimum), margins, Objective(delay=0.0)

    def __call__(self, candidates):
        start = start_values(load_gains("fair-pd"))
        out = []
        for g in candidates:
            x = np.log(start_values(g) / start)
            value = 1.0 + float(np.sum((x - self.optimum) ** 2))
            out.append(Evaluation(value, True, (value, 0.0, 0.0), 0.0, 0.0, None, ""))
        return out

    def judged_on(self, objective):
        return self

    def margins(self, candidates):
        return self._margins or [0.1] * len(candidates)

    def close(self, abandoned=False):
        pass


@pytest.mark.parametrize("factor, widened, capped", [(30.0, True, False), (1000.0, True, True), (3.0, False, False)])
def test_the_search_widens_its_box_and_reports_a_gain_at_the_cap(monkeypatch, factor, widened, capped):
    optimum = [math.log(factor), 0.0, 0.0, 0.0, 0.0, 0.0]
    monkeypatch.setattr(search, "Evaluator", lambda controller, objective, jobs: _Bowl(optimum))
    result = tune(load_gains("fair-pd"), Objective(delay=0.0, max_box=MAX_SEARCH_FACTOR), evals_per_parameter=40,
                  restarts=1, seed=2, jobs=1)
    found = start_values(result.gains)[0] / start_values(load_gains("fair-pd"))[0]
    assert bool(result.widened) is widened and bool(result.at_bound) is capped
    assert result.continuations == (1 if widened else 0)
    assert result.evaluations == 240 * (1 + result.continuations)
    if capped:
        assert found == pytest.approx(MAX_SEARCH_FACTOR, rel=0.02) and result.at_bound[0].index == 0
    else:
        assert found == pytest.approx(factor, rel=0.1)
    if widened:
        assert [(r, h.index, h.side) for r, h in result.widened] == [(0, 0, 1)]
        assert result.upper[0] == pytest.approx(math.log(MAX_SEARCH_FACTOR))
    else:
        assert result.upper[0] == pytest.approx(math.log(SEARCH_FACTOR))


def test_a_best_below_the_margin_is_infeasible_and_the_best_feasible_restart_wins(monkeypatch):
    """Restart 1 finds the better objective, but its delay margin is below the bound."""
    monkeypatch.setattr(search, "Evaluator", lambda controller, objective, jobs: _Bowl([0.5] * 6, [0.04, 0.07]))
    objective = replace(Objective(delay=0.0), min_margin=0.06)
    result = tune(load_gains("fair-pd"), objective, evals_per_parameter=2, restarts=2, seed=1, jobs=1, popsize=4)
    assert result.margins == [0.04, 0.07]   # both feasible on the final runs, so both bisected
    assert not result.final[0].feasible and result.final[0].reason == "delay margin 40 ms < 60 ms"
    assert result.final[0].value == pytest.approx((2 + 2 / 6) * INFEASIBLE) and result.final[1].feasible
    assert result.evaluation == result.final[1] and result.gains == result.restart_gains[1]


def test_an_unknown_protocol_is_a_one_line_error(tmp_path):
    bad = CliRunner().invoke(app, ["tune", "pd", "-o", str(tmp_path / "g.toml"), "--protocol", "v9"])
    assert bad.exit_code == 2 and "unknown protocol 'v9' (use v2, v3)" in bad.output and "Traceback" not in bad.output


def test_a_v3_tuning_states_its_protocol_in_the_header(tmp_path):
    """One evaluation per free gain, every candidate refused by the hover damping bound (nothing
    flown): the header names the protocol, the v3 objective, the scenarios, the margin
    constraint, the final runs and the box."""
    out = tmp_path / "pd-v3.toml"
    result = CliRunner().invoke(app, ["tune", "pd", "-o", str(out), "--runs", "1", "--evals-per-parameter", "1",
                                      "--restarts", "1", "--max-restarts", "1", "--jobs", "2", "--min-damping", "1.0"])
    assert result.exit_code == 1, result.output   # every candidate underdamped at hover: nothing flown
    text = out.read_text()
    for words in ("Protocol v3 (docs/tuning.md).", "of the estimated-state IAE x + y + z", "+ 1000 x mean motor-command power in 10-50 Hz [%^2]",
                  "stable with 60 ms of added loop delay on run 0", "delay margin by bisection >= 60 ms (seeds 1000-1004)",
                  "scenarios payload-step, motor-loss, strong-gust, crosswind, delay-60ms",
                  "Box widened (a gain within 2 % of a bound): none.", "Result on seeds 1000-1019: objective",
                  "Restarts' best judged again on seeds 1000-1019", "delay margins by bisection: not bisected"):
        assert words in text, words


def test_a_box_capped_at_x10_is_kept(monkeypatch):
    """The same bowl with its optimum outside the x10 box: with ``max_box`` 10 (``tune --max-box 10``)
    the search ends on the bound, unwidened."""
    monkeypatch.setattr(search, "Evaluator", lambda controller, objective, jobs: _Bowl([math.log(30.0)] + [0.0] * 5))
    result = tune(load_gains("fair-pd"), Objective(delay=0.0, max_box=SEARCH_FACTOR), evals_per_parameter=40,
                  restarts=1, seed=2, jobs=1)
    assert result.widened == [] and result.continuations == 0 and result.upper[0] == pytest.approx(math.log(10.0))
    assert [(h.index, h.side) for h in result.at_bound] == [(0, 1)]


EXAMPLE = Path(__file__).resolve().parent.parent / "docs" / "examples" / "px4-v3-feasible.toml"


def test_the_feasible_px4_set_of_protocol_v3_holds_its_claims():
    """The one feasible px4 set two v3 searches found: its result on the 20 seeds of the campaign
    and the five scenarios, its delay margin by bisection (>= 60 ms) and its step response, flown
    again."""
    header = header_of(EXAMPLE.read_text())
    gains = load_gains(str(EXAMPLE))
    assert "Protocol v3 (docs/tuning.md)." not in header   # written before headers named it: the rest is v3's
    assert replace(objective_of(header), protocol="v3") == V3
    assert "before the take-off" in header   # flown, as then, on the paper mission without it
    earlier = replace(get_mission(V3.mission), takeoff=False)
    result_holds(gains, header, "Re-evaluated with the flown vehicle's hover thrust", mission=earlier)
    margin_holds(gains, header, mission=earlier)
    steps_hold(gains, header)
