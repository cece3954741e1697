"""Campaigns: drawn conditions, paired runs, the battery, events, and bad campaign files."""
from __future__ import annotations

import hashlib
import json
from dataclasses import replace

import numpy as np
import pytest
from typer.testing import CliRunner

from flightlab.campaign.build import run_setup
from flightlab.campaign.draw import component_streams, draw_conditions
from flightlab.campaign.spec import campaign_data, load_campaign, parse_campaign, preset_names
from flightlab.cli import app
from flightlab.mission import get_mission
from flightlab.sim.battery import IDEAL_BATTERY, compensation_scale, pack_state, thrust_factor
from flightlab.sim.runner import simulate
from flightlab.vehicle import Vehicle


def _digest(result) -> str:
    arrays = np.concatenate([result.true, result.seen, result.control, result.motor_thrust], axis=1)
    return hashlib.sha256(np.ascontiguousarray(arrays).tobytes()).hexdigest()[:16]


def test_without_a_campaign_the_earlier_flights_reproduce_exactly():
    """Run 3 of the earlier sample logs (their gains, light turbulence, the paper's sensor errors, no
    estimator), flown without the take-off as they were. BS+SMC's flight changed once, with the
    rigid-body sign of the pitch gyroscopic pre-compensation."""
    earlier = replace(get_mission("paper-smooth"), takeoff=False)
    assert _digest(simulate("bs-smc", "tuned", earlier, seed=3)) == "c59a0a8fb125c3dd"
    assert _digest(simulate("pd", "pd", earlier, seed=3)) == "d0e89fe5a056a5bb"


def test_both_controllers_fly_the_same_drawn_conditions():
    a = simulate("bs-smc", seed=4, campaign="paper-outdoor")
    b = simulate("pd", seed=4, campaign="paper-outdoor")
    assert a.settings["conditions"] == b.settings["conditions"]
    assert a.settings["pair_id"] == b.settings["pair_id"] == "paper-outdoor:4"
    conditions = json.loads(a.settings["conditions"])
    assert 0.5 <= conditions["wind"]["mean_speed"] <= 3.3
    assert conditions != json.loads(simulate("pd", seed=5, campaign="paper-outdoor").settings["conditions"])


def test_each_component_draws_from_its_own_stream():
    """A component's series does not depend on how much another component consumed."""
    plain = component_streams(7)["gps"][1].standard_normal(5)
    streams = component_streams(7)
    streams["imu"][1].standard_normal(10_000)
    streams["wind"][0].uniform(size=3)
    np.testing.assert_array_equal(streams["gps"][1].standard_normal(5), plain)


def test_airframe_draws_are_shared_by_every_run():
    campaign = load_campaign("paper-outdoor")
    spreads = {tuple(draw_conditions(campaign, seed, 73.0)["vehicle"]["motor_spread"]) for seed in range(5)}
    masses = {draw_conditions(campaign, seed, 73.0)["vehicle"]["mass_ratio"] for seed in range(5)}
    assert len(spreads) == 1 and len(masses) == 5


def test_battery_sags_under_load_and_lowers_the_thrust():
    conditions = draw_conditions(load_campaign("paper-outdoor"), 0, 73.0)
    battery = run_setup(conditions, Vehicle()).battery
    hover = np.full(4, Vehicle().hover_thrust)
    rest, _ = pack_state(battery, battery.soc0, np.zeros(4))
    loaded, amps = pack_state(battery, battery.soc0, hover)
    assert 10 < amps < 15                                    # about 170 W at 4S in hover
    assert loaded == pytest.approx(rest - amps * battery.resistance * battery.cells, rel=1e-9)
    assert thrust_factor(battery, loaded) < thrust_factor(battery, rest)
    assert compensation_scale(battery, loaded) == 1.0        # PX4's default: off
    assert compensation_scale(battery._replace(compensate=True), loaded) == pytest.approx(
        4 * 4.05 / loaded)
    ideal, _ = pack_state(IDEAL_BATTERY, 1.0, hover)
    assert thrust_factor(IDEAL_BATTERY, ideal) == 1.0
    flight = simulate("pd", seed=0, campaign="paper-outdoor")
    assert np.all(np.diff(flight.battery[:, 2]) <= 0)       # state of charge only falls
    assert 0.04 < flight.battery[0, 2] - flight.battery[-1, 2] < 0.1


def _campaign_file(tmp_path, body: str):
    path = tmp_path / "c.toml"
    path.write_text(body)
    return path


def test_scheduled_events_change_the_plant(tmp_path):
    base = 'name = "events"\npreflight = 1.0\n'
    calm = _campaign_file(tmp_path, base)
    heavy = tmp_path / "heavy.toml"
    heavy.write_text(base + '[[events]]\ntype = "mass_step"\ntime = 30.0\nratio = 1.2\n')
    before = simulate("pd", campaign=str(calm), estimator="ideal")
    after = simulate("pd", campaign=str(heavy), estimator="ideal")
    late = after.t > 30.5
    assert np.array_equal(before.true[after.t < 30], after.true[after.t < 30])
    assert np.mean(after.true[late, 2] - after.reference[late, 2]) < \
        np.mean(before.true[late, 2] - before.reference[late, 2]) - 0.05   # heavier: sinks below


@pytest.mark.parametrize("body, key", [
    ('[wind]\nmean_sped = 1.0\n', "wind.mean_sped"),
    ('[wind]\nmean_speed = "fast"\n', "wind.mean_speed"),
    ('[baro]\ndrift = { dist = "normal", mean = 0.0, sigma = -1.0 }\n', "baro.drift.sigma"),
    ('[gps]\njitter = { dist = "weibull", k = 1.0 }\n', "gps.jitter.dist"),
    ('[[events]]\ntype = "motor_loss"\ntime = 5.0\nmotor = 7\nshare = 0.5\n', "events[0]"),
    ('[winds]\nmean_speed = 1.0\n', "winds"),
])
def test_bad_campaign_files_give_one_line_naming_the_file_and_key(tmp_path, body, key):
    path = _campaign_file(tmp_path, body)
    result = CliRunner().invoke(app, ["simulate", "--campaign", str(path), "--runs", "1", "-o", str(tmp_path)])
    assert result.exit_code == 2
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and str(path) in lines[0] and key in lines[0], result.output


def test_every_preset_round_trips_through_its_data():
    for name in preset_names():
        campaign = load_campaign(name)
        assert parse_campaign(campaign_data(campaign), campaign.source) == campaign, name


def test_the_gps_vertical_error_is_drawn_last_and_changes_no_other_series():
    """gps.jitter_down: white vertical position noise of its sigma; every other series (and the
    horizontal GPS error) is the one a campaign without it draws."""
    from flightlab.sim.sensors import SensorSpec, sensor_series

    def series(spec):
        return sensor_series(spec, 20000, 0.01, {k: np.random.default_rng(i) for i, k in
                                                  enumerate(("imu", "mag", "gps", "baro"))})

    plain, vertical = series(SensorSpec()), series(replace(SensorSpec(), gps_jitter_down=0.24))
    for name in ("gyro", "accel", "heading", "gps_vel", "baro"):
        np.testing.assert_array_equal(getattr(plain, name), getattr(vertical, name))
    np.testing.assert_array_equal(plain.gps_pos[:, :2], vertical.gps_pos[:, :2])
    assert (plain.gps_pos[:, 2] == 0).all() and np.std(vertical.gps_pos[:, 2]) == pytest.approx(0.24, rel=0.03)
