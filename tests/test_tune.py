"""flightlab tune: the objective's pieces, the delay check, determinism of a short tune, the TOML."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import flightlab
from flightlab.analysis.metrics import flight_metrics
from flightlab.cli import app
from flightlab.control.gains import load_gains
from flightlab.mission import Mission
from flightlab.io.simlog import write_sim_ulog
from flightlab.sim.runner import simulate
from flightlab.tune.objective import INFEASIBLE, Objective, damping_ratios, delay_violation, fly_once, hover_violation
from flightlab.tune.search import best_spread, tune
from flightlab.tune.space import FREE_PARAMETERS, from_search, start_values, with_values


def _hold(t):
    zero = np.zeros_like(t)
    return np.stack([zero, zero, zero + 5], -1), np.zeros((len(t), 3)), np.zeros((len(t), 3))


def _step(t):
    zero = np.zeros_like(t)
    return np.stack([zero + 1, zero - 1, zero + 6], -1), np.zeros((len(t), 3)), np.zeros((len(t), 3))


SHORT = Mission("short-step", (_hold, _step), (2.0,), 8.0)
DATA = Path(__file__).parent / "data"


def test_free_parameters_round_trip():
    for name in ("tuned", "pd"):
        start = load_gains(name)
        values = start_values(start)
        assert len(values) == len(FREE_PARAMETERS[start.controller]) == (9 if name == "tuned" else 6)
        assert from_search(start, np.zeros(len(values)), "same") == with_values(start, values, "same")
        doubled = start_values(from_search(start, np.full(len(values), np.log(2.0)), "x2"))
        np.testing.assert_allclose(doubled, 2 * values)
    tied = from_search(load_gains("tuned"), [0.1] + [0.0] * 8, "t").backstepping
    assert tied.x.alpha1 == tied.y.alpha1 == pytest.approx(0.537 * np.exp(0.1))


def test_objective_terms_match_the_log_metrics(tmp_path):
    """IAE of the true state and chattering as analysis computes them from the written log."""
    gains = load_gains("tuned")
    flight = fly_once("bs-smc", gains, 3, {"mission": "paper-smooth"})
    result = simulate("bs-smc", gains, seed=3, mission="paper-smooth")
    metrics = flight_metrics(flightlab.load(write_sim_ulog(result, tmp_path / "r.ulg")))
    chattering = sum(metrics[f"chattering_{c}"] for c in ("altitude", "pitch", "yaw", "roll"))
    assert flight.flown == 1.0 and flight.chattering == pytest.approx(chattering, rel=2e-3)
    for k, axis in enumerate("xyz"):   # the log holds the true state at 50 Hz, interpolated
        assert flight.iae[k] == pytest.approx(metrics[f"true_iae_paper_{axis}"], rel=0.01)


def test_a_prepared_run_is_not_changed_by_flying_it():
    """The tuner draws each seed's conditions once and flies every candidate on them: a prepared
    run flown by another gain set in between still flies exactly as a fresh :func:`simulate`."""
    from flightlab.sim.runner import fly_run, prepare_run

    run = prepare_run(mission=SHORT, seed=1001, campaign="paper-outdoor")
    fly_run("pd", load_gains("pd"), run, control_delay=0.04)
    again = fly_run("bs-smc", load_gains("tuned"), run)
    fresh = simulate("bs-smc", load_gains("tuned"), mission=SHORT, seed=1001, campaign="paper-outdoor")
    assert again.settings == fresh.settings
    for name in ("true", "seen", "control", "motor_thrust", "battery"):
        np.testing.assert_array_equal(getattr(again, name), getattr(fresh, name), err_msg=name)


def test_delay_check_by_simulation():
    """Both shipped sets lose the 40 ms check on the campaign; the PD passes with 20 ms."""
    from flightlab.tune.search import Evaluator

    for name, delay, stable in (("tuned", 0.04, False), ("pd", 0.04, False), ("pd", 0.02, True)):
        gains = load_gains(name)
        evaluator = Evaluator(gains.controller, Objective(runs=1, delay=delay, mission=SHORT), jobs=1)
        (ev,) = evaluator([gains])
        assert ev.delay_stable is stable and ev.feasible is stable
        assert (ev.value >= 2 * INFEASIBLE) is (not stable)


def test_the_delay_check_covers_every_run():
    """A set that rides out 40 ms of delay on run 0 but crashes with it on a later run is infeasible."""
    from flightlab.tune.search import Evaluator

    gains = load_gains(str(DATA / "bs-smc-one-run-delay-check.toml"))
    objective = Objective(runs=5, delay=0.04)
    assert fly_once("bs-smc", gains, 1000, objective.simulate_options(), 0.04).flown == 1.0
    crashed = [s for s in (1001, 1002, 1003, 1004) if fly_once("bs-smc", gains, s, objective.simulate_options(), 0.04).flown < 1.0]
    assert crashed == [1003]
    (ev,) = Evaluator("bs-smc", objective, jobs=2)([gains])
    assert not ev.feasible and ev.delay_stable is False and 2 * INFEASIBLE < ev.value <= 4 * INFEASIBLE
    flights = [fly_once("bs-smc", gains, s, objective.simulate_options()) for s in objective.seeds]
    late = [fly_once("bs-smc", gains, s, objective.simulate_options(), 0.04) for s in objective.seeds]
    assert delay_violation(late[:1], flights[:1], objective) == 0.0   # run 0 alone would pass
    assert delay_violation(late, flights, objective) == pytest.approx(2.0 - late[3].flown)   # the worst run


def test_restarts_continue_until_the_best_agree():
    """Extra restarts run only while the asked-for number of best restarts disagree."""
    assert best_spread([10.0, 12.0, 10.1, 10.15], 3) == pytest.approx(0.015)
    assert best_spread([10.0, 12.0, 10.1], 3) == pytest.approx(0.2)
    objective = Objective(runs=1, delay=0.0, mission=SHORT)
    result = tune(load_gains("pd"), objective, evals_per_parameter=1, restarts=2, seed=3, jobs=1, popsize=3,
                  max_restarts=4)
    n = len(result.restart_values)
    assert 2 <= n <= 4 and result.agreeing == 2 and result.evaluations == n * 6
    for k in range(2, n):   # every extra restart was run because the best two before it disagreed
        assert best_spread(result.restart_values[:k], 2) > 0.02
    assert result.restarts_agree is (best_spread(result.restart_values, 2) <= 0.02)
    assert n == 4 or result.restarts_agree


def test_a_cascade_underdamped_at_hover_is_infeasible_without_flying():
    """An outer loop as fast as the attitude loop: a right-half-plane hover pole, and in the
    simulator a limit cycle of about 15 deg of pitch held by the tilt limit."""
    from flightlab.control.linear import hover_poles
    from flightlab.tune.search import Evaluator

    pd = load_gains("pd")
    # kp_xy, kd_xy, kp_z, kd_z, kp_att, kd_att
    fast_outer = with_values(pd, [10.5, 18.0, 13.4, 1.13, 65.5, 18.4], "fast-outer")
    poles = np.concatenate(list(hover_poles(fast_outer).values()))
    assert poles.real.max() == pytest.approx(0.22, abs=0.01)
    worst = poles[poles.real.argmax()]
    assert damping_ratios(poles).min() == pytest.approx(-worst.real / abs(worst)) and worst.imag != 0
    assert hover_violation(fast_outer, 0.3) == pytest.approx(0.3 - damping_ratios(poles).min())
    assert hover_violation(pd, 0.3) == 0.0 and hover_violation(pd, 0.95) == pytest.approx(0.95 - 0.924, abs=1e-3)
    flight = simulate("pd", fast_outer, mission=SHORT, wind="none", noise="none")
    assert np.degrees(flight.true[flight.t > 5, 7].std()) > 5
    (ev,) = Evaluator("pd", Objective(runs=1, delay=0.0, mission=SHORT), jobs=1)([fast_outer])
    assert not ev.feasible and 4 * INFEASIBLE < ev.value < 5 * INFEASIBLE and ev.delay_stable is None


def test_the_damping_check_skips_only_a_loop_without_linearisation():
    """Table 1's altitude law (sign(S), no boundary layer) has no linearisation; its x loop still counts."""
    paper = load_gains("paper")
    assert hover_violation(paper, 0.3) == pytest.approx(0.3 - 0.22 / abs(complex(-0.22, 4.16)), abs=2e-3)


def test_short_tune_is_deterministic_and_writes_a_gain_file(tmp_path):
    objective = Objective(runs=2, delay=0.02, mission=SHORT)
    start = load_gains("pd")
    one = tune(start, objective, evals_per_parameter=1, restarts=2, seed=7, jobs=2, popsize=3)
    two = tune(start, objective, evals_per_parameter=1, restarts=2, seed=7, jobs=1, popsize=3)
    assert one.gains == two.gains and one.restart_values == two.restart_values
    assert one.evaluations == 2 * 6 and one.budget_per_restart == 6
    assert one.evaluation.value == min(one.restart_values)
    out = tmp_path / "pd-test.toml"
    result = CliRunner().invoke(app, ["tune", "pd", "--out", str(out), "--protocol", "v2", "--runs", "1", "--delay", "0.02",
                                      "--evals-per-parameter", "1", "--restarts", "1", "--seed", "7",
                                      "--jobs", "1", "--mission", "paper-smooth", "--gains", "pd"])
    assert result.exit_code == 0, result.output
    written = load_gains(str(out))
    assert written.name == "pd-test" and written.controller == "pd"
    text = out.read_text()
    for word in ("Protocol v2 (docs/tuning.md). Objective: mean over the runs of the true-state IAE", "seeds 1000-1000",
                 "campaign paper-outdoor",
                 "Linearised hover poles [1/s] (rigid body, no motor lag or delay): x loop -",
                 "6 evaluations per restart x 1 restarts = 6", "Result: objective",
                 "every linearised hover pole damped at least 0.3", "Step response (full simulator"):
        assert word in text
    assert "wrote" in result.output and "restarts:" in result.output and "hover poles: x -" in result.output


def test_a_tuning_with_no_feasible_result_writes_it_and_exits_1(tmp_path):
    """No PD set has every hover pole critically damped: every candidate is infeasible (without
    flying), the best is written for inspection with feasible False, and the exit code says so."""
    out = tmp_path / "none.toml"
    result = CliRunner().invoke(app, ["tune", "pd", "--out", str(out), "--protocol", "v2", "--runs", "1", "--min-damping", "1.0",
                                      "--evals-per-parameter", "1", "--restarts", "1", "--max-restarts", "1",
                                      "--jobs", "1", "--campaign", "none"])
    assert result.exit_code == 1, result.output
    assert "no feasible gain set found: a linearised hover pole has a damping ratio below 1" in result.stderr
    assert "feasible False" in out.read_text()


@pytest.mark.parametrize("args, message", [
    (["lqr", "-o", "g.toml"], "unknown controller 'lqr'"),
    (["pd", "-o", "g.txt"], "unsupported output type (use .toml)"),
    (["pd", "-o", "g.toml", "--gains", "tuned"], "gain set is for bs-smc, not pd"),
])
def test_tune_usage_errors_are_one_line(tmp_path, args, message):
    args = [str(tmp_path / a) if a.startswith("g.") else a for a in args]
    result = CliRunner().invoke(app, ["tune", *args])
    assert result.exit_code == 2 and message in result.output and "Traceback" not in result.output
