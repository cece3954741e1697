"""Disturbance scenarios and airframes: what each scenario does to the plant, measured on the
flight, and how runs are spread over airframes."""
from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from flightlab.campaign.build import plant_schedule_arrays, run_setup
from flightlab.campaign.draw import draw_conditions
from flightlab.campaign.spec import load_campaign
from flightlab.cli import app
from flightlab.sim.dynamics import motor_wrench, physics_parameters
from flightlab.sim.loop import _command, _motors_now
from flightlab.sim.runner import simulate
from flightlab.sim.wind import wind_field
from flightlab.vehicle import Vehicle

SCENARIOS = ("payload-step", "motor-loss", "strong-gust", "crosswind", "delay-60ms")


def _window(result, start: float, stop: float) -> np.ndarray:
    return (result.t >= start) & (result.t < stop)


@pytest.mark.parametrize("name", SCENARIOS)
def test_a_scenario_is_the_paper_outdoor_days_plus_its_disturbance(name):
    """Same airframe, days and noise as paper-outdoor; the scenario and its event (time and size)
    are in the conditions every log carries."""
    base = draw_conditions(load_campaign("paper-outdoor"), 3, 73.0)
    drawn = draw_conditions(load_campaign(name), 3, 73.0)
    assert drawn["scenario"] == drawn["campaign"] == name
    differ = {k for k in base if base[k] != drawn[k]} | (set(drawn) - set(base))
    assert differ == ({"campaign", "scenario", "wind", "gusts"} if name == "crosswind"
                      else {"campaign", "scenario", "events"})
    if name != "crosswind":
        assert drawn["events"][0]["time"] == 30.0


def test_payload_step_raises_the_hover_thrust_by_a_fifth():
    """The thrust the rotors produce (the command times the battery's (V / V_ref)^2) rises by
    20 %; the command by more, since the heavier vehicle draws more current and sags the pack."""
    plain = simulate("pd", seed=0, campaign="paper-outdoor")
    heavy = simulate("pd", seed=0, campaign="payload-step")
    assert heavy.crashed_at is None and heavy.settings["scenario"] == "payload-step"
    before = _window(heavy, 0.0, 30.0)
    np.testing.assert_array_equal(heavy.control[before], plain.control[before])
    battery = run_setup(draw_conditions(load_campaign("payload-step"), 0, 73.0), Vehicle()).battery
    steady = _window(heavy, 35.0, 55.0)             # on the arc, the step's transient over
    produced = [r.control[steady, 0] * (r.battery[steady, 0] / (battery.v_ref * battery.cells)) ** 2
                for r in (heavy, plain)]
    assert produced[0].mean() / produced[1].mean() == pytest.approx(1.2, abs=0.005)
    assert heavy.control[steady, 0].mean() / plain.control[steady, 0].mean() > 1.21


def test_motor_loss_raises_that_motors_command(tmp_path):
    """Motor 1 at 90 % from 30 s: its command rises by 1 / 0.9 while its thrust stays what the
    vehicle needs; the other motors' commands barely move. (The shipped scenario, 80 %,
    overturns both controllers, which have no integral action, within half a second.)"""
    path = tmp_path / "loss.toml"
    path.write_text('name = "loss"\nbase = "paper-outdoor"\n'
                    '[[events]]\ntype = "motor_loss"\ntime = 30.0\nmotor = 1\nshare = 0.1\n')
    plain = simulate("pd", seed=0, campaign="paper-outdoor")
    weak = simulate("pd", seed=0, campaign=str(path))
    steady = _window(weak, 35.0, 55.0)
    rise = weak.motor_thrust[steady].mean(axis=0) / plain.motor_thrust[steady].mean(axis=0)
    assert rise[0] == pytest.approx(1.0 / 0.9, abs=0.03)
    assert np.all(np.abs(rise[1:] - 1.0) < 0.03)
    assert simulate("pd", seed=0, campaign="motor-loss").crashed_at == pytest.approx(30.4, abs=0.3)


def test_strong_gust_is_the_specified_one_cosine():
    """The scenario's wind minus the paper-outdoor day's: 6 (1 - cos(2 pi (t - 30) / 3)) / 2 m/s
    from the North-East, zero outside 30-33 s."""
    t = np.arange(7301) / 100.0
    conditions = {name: draw_conditions(load_campaign(name), 5, 73.0) for name in ("paper-outdoor", "strong-gust")}
    wind = {name: wind_field(run_setup(c, Vehicle()).wind, t, np.random.default_rng(1))
            for name, c in conditions.items()}
    gust = wind["strong-gust"] - wind["paper-outdoor"]
    phase = np.clip((t - 30.0) / 3.0, 0.0, 1.0)
    shape = 3.0 * (1.0 - np.cos(2 * np.pi * phase))
    np.testing.assert_allclose(gust[:, 0], -shape * np.cos(np.pi / 4), atol=1e-12)
    np.testing.assert_allclose(gust[:, 1], -shape * np.sin(np.pi / 4), atol=1e-12)
    np.testing.assert_array_equal(gust[:, 2], 0.0)
    assert np.hypot(gust[3150, 0], gust[3150, 1]) == pytest.approx(6.0)


def test_crosswind_is_a_steady_six_metres_per_second_from_the_north():
    for seed in (0, 7):
        setup = run_setup(draw_conditions(load_campaign("crosswind"), seed, 73.0), Vehicle())
        np.testing.assert_allclose(setup.wind.mean, (-6.0, 0.0, 0.0), atol=1e-12)


def test_delay_event_lags_the_motor_command_by_sixty_milliseconds():
    """The loop's command ring (queued here once per period; the loop queues every physics step):
    before 30 s the motors get the command of the same period, after it the one computed six
    periods (60 ms) before; before the flight the hover command."""
    t = np.arange(7301) / 100.0
    setup = run_setup(draw_conditions(load_campaign("delay-60ms"), 0, 73.0), Vehicle())
    delay = plant_schedule_arrays(setup, t)[2]
    assert delay[t < 30.0].max() == 0 and delay[t >= 30.0].min() == delay.max() == 6
    vehicle = Vehicle()
    ring = delay.max() + 1
    hover = np.full(4, vehicle.hover_thrust)
    pending = np.tile(hover, (ring, 1))
    applied = np.zeros((len(t), 4))
    sent = np.zeros((len(t), 4))
    cmd, thrust = np.zeros(4), np.zeros(4)
    for k in range(len(t)):
        total = 4 * vehicle.hover_thrust * (1.0 + 0.1 * np.sin(k / 7.0))   # a command that varies
        _command.py_func(np.array([total, 0.0, 0.0, 0.0]), 1.0, vehicle.lever, vehicle.yaw_per_newton,
                         vehicle.thrust_max, cmd)
        _motors_now.py_func(cmd, 1.0, np.ones(4), pending, k, delay[k], thrust)   # one queue step per period
        sent[k], applied[k] = cmd, thrust
    late = np.flatnonzero(t >= 30.0)
    np.testing.assert_array_equal(applied[late], sent[late - 6])
    np.testing.assert_array_equal(applied[t < 30.0], sent[t < 30.0])
    plain = simulate("pd", seed=0, campaign="paper-outdoor")
    delayed = simulate("pd", seed=0, campaign="delay-60ms")
    n = len(delayed.t)
    before, after = _window(delayed, 0.0, 30.0), _window(delayed, 30.1, 31.0)
    np.testing.assert_array_equal(delayed.true[before], plain.true[:n][before])
    assert not np.array_equal(delayed.true[after], plain.true[:n][after])


def test_a_forward_centre_of_gravity_pitches_the_nose_down():
    """Thrust acting 5 mm behind and 3 mm left of the centre of gravity: pitch torque -T d_fwd, roll +T d_right."""
    params = physics_parameters(Vehicle(), (0.005, 0.003))
    s = np.zeros(17)
    s[13:17] = 3.0
    thrust, roll, pitch, yaw = motor_wrench.py_func(s, params)
    assert (thrust, yaw) == (12.0, 0.0)
    assert roll == pytest.approx(12.0 * 0.003) and pitch == pytest.approx(-12.0 * 0.005)


def test_runs_are_spread_over_the_airframes():
    """Run seed s flies airframe s mod 5: its mass, inertia, motor spread and centre of gravity
    are that airframe's; the battery and the day are the run's own."""
    campaign = load_campaign("paper-outdoor-airframes")
    drawn = [draw_conditions(campaign, seed, 73.0) for seed in range(10)]
    assert [d["airframe"] for d in drawn] == [s % 5 for s in range(10)]
    for key in ("mass_ratio", "inertia_ratio", "motor_spread", "cg_offset"):
        assert drawn[1]["vehicle"][key] == drawn[6]["vehicle"][key]
        assert len({json.dumps(d["vehicle"][key]) for d in drawn[:5]}) == 5
    assert drawn[1]["battery"] != drawn[6]["battery"] and drawn[1]["wind"] != drawn[6]["wind"]
    assert "airframe" not in draw_conditions(load_campaign("paper-outdoor"), 1, 73.0)


def test_the_airframe_and_scenario_are_in_the_log(tmp_path):
    result = CliRunner().invoke(app, ["simulate", "--campaign", "paper-outdoor-airframes", "--runs", "2",
                                      "--seed", "3", "-c", "pd", "-o", str(tmp_path)])
    assert result.exit_code == 0, result.output
    import flightlab

    info = flightlab.load(tmp_path / "pd_paper-outdoor-airframes_run01.ulg").meta.info
    assert int(info["flightlab_airframe"]) == 4
    assert json.loads(info["flightlab_conditions"])["airframe"] == 4


@pytest.mark.parametrize("body, key", [
    ('base = "paper-outdor"\n', "base"),
    ('base = "c.toml"\n', "base"),
    ('[[events]]\ntype = "delay"\ntime = 5.0\ndelay = -0.01\n', "events[0].delay"),
    ('airframes = 0\n', "airframes"),
    ('[vehicle]\nmass_ratio = { dist = "normal", mean = 1.0, sigma = 0.1, scope = "fleet" }\n',
     "vehicle.mass_ratio.scope"),
])
def test_bad_scenario_files_give_one_line_naming_the_file_and_key(tmp_path, body, key):
    path = tmp_path / "c.toml"
    path.write_text(body)
    result = CliRunner().invoke(app, ["simulate", "--campaign", str(path), "--runs", "1", "-o", str(tmp_path)])
    assert result.exit_code == 2
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and str(path) in lines[0] and key in lines[0], result.output


def test_a_crashed_run_leaves_table2_and_takes_its_pair_out_of_the_tests():
    """Its IAE covers only the span before the crash: Table 2 counts it as crashed, and the
    tests compare the whole pairs that are left, still paired."""
    from flightlab.analysis.analyse import complete_pairs, crash_note, table2

    rng = np.random.default_rng(0)
    rows = []
    for group in ("bs-smc", "pd"):
        for seed in range(6):
            rows.append({"group": group, "pair_key": "flightlab_pair_id", "pair_id": f"c:{seed}", "conditions": None,
                         "scenario": None, "crashed_at": 30.4 if (group, seed) == ("pd", 2) else None,
                         **{f"iae_paper_{a}": float(rng.uniform(100, 200)) for a in "xyz"},
                         **{f"mean_abs_{a}": 0.1 for a in "xyz"}})
    runs = pd.DataFrame(rows)
    compared = complete_pairs(runs)
    assert sorted(compared["pair_id"].unique()) == ["c:0", "c:1", "c:3", "c:4", "c:5"]
    assert len(compared) == 10
    t2 = table2(runs)
    assert t2.loc["pd", "runs"] == 5 and t2.loc["pd", "crashed"] == 1 and t2.loc["bs-smc", "crashed"] == 0
    flown = runs[runs["crashed_at"].isna() & (runs["group"] == "pd")]
    assert t2.loc["pd", "iae_x"] == pytest.approx(flown["iae_paper_x"].mean())
    assert crash_note(t2).startswith("Crashed before the end of the mission: bs-smc 0 of 6, pd 1 of 6 runs")
    assert crash_note(table2(runs.assign(crashed_at=None))) is None


def test_the_gps_error_free_reading_removes_the_gps_error_and_the_static_torque_only():
    """The same days as paper-outdoor, run for run: only the GPS position error (bias and jitter)
    and the motor spread are 0 (the bias's time constant, drawn after them from the GPS stream,
    shapes a bias that is now 0)."""
    for seed in range(3):
        base = draw_conditions(load_campaign("paper-outdoor"), seed, 73.0)
        clean = draw_conditions(load_campaign("gps-error-free"), seed, 73.0)
        assert clean["scenario"] == clean["campaign"] == "gps-error-free"
        assert {k for k in base if base[k] != clean[k]} == {"campaign", "vehicle", "gps"}
        assert clean["vehicle"] == {**base["vehicle"], "motor_spread": [0.0] * 4}
        assert clean["gps"] == {**base["gps"], "jitter": 0.0, "bias": 0.0, "bias_tau": clean["gps"]["bias_tau"]}


def test_a_run_that_crashes_in_its_take_off_is_counted_not_skipped(tmp_path):
    """Airframe 2 of paper-outdoor-airframes overturns BS+SMC 3.3 s into run 17, inside the
    take-off: its log holds no sample of the evaluation window, yet it is a crashed run of its
    group (Table 2's crashed column), not a skipped file, and its pair leaves the tests."""
    from flightlab.analysis.analyse import analyse

    result = CliRunner().invoke(app, ["simulate", "--campaign", "paper-outdoor-airframes", "--estimator", "ekf", "--runs", "1", "--seed", "17",
                                      "-o", str(tmp_path)])
    assert result.exit_code == 0 and "crashed at t = 3.30 s" in result.output, result.output
    a = analyse(tmp_path)
    assert a.skipped == [] and len(a.runs) == 2
    crashed = a.runs[a.runs["group"] == "bs-smc"].iloc[0]
    assert crashed["crashed_at"] == pytest.approx(3.3) and crashed["window_s"] == 0.0
    assert a.table2.loc["bs-smc", "crashed"] == 1 and a.table2.loc["pd", "crashed"] == 0
