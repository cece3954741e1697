"""A simulated log calibrated back recovers the simulator's own noise, delay and thrust parameters."""
from __future__ import annotations

import pytest

from flightlab.calibrate.identify import calibrate_log
from flightlab.calibrate.thrust import NOMINAL_EFFECTIVENESS
from flightlab.io.simlog import write_sim_log
from flightlab.sim.runner import fly_run, prepare_run

TRUTH = {"imu.gyro_density": 2e-4, "imu.accel_density": 4e-3, "imu.gyro_bias_walk": 1e-5,
         "imu.accel_bias_walk": 1e-4, "baro.noise": 0.2, "gps.delay": 0.15, "vehicle.mass_ratio": 1.1,
         "vehicle.motor_tau": 0.05, "vehicle.inertia_ratio": 1.0}
"""Conditions of the simulated flight, by campaign key; the GPS delay differs from EKF2_GPS_DELAY (0.11 s)."""

CAMPAIGN = f"""
name = "roundtrip"
preflight = 20.0
[vehicle]
mass_ratio = {TRUTH['vehicle.mass_ratio']}
motor_tau = {TRUTH['vehicle.motor_tau']}
[gps]
delay = {TRUTH['gps.delay']}
bias = 0.0
[baro]
noise = {TRUTH['baro.noise']}
[imu]
gyro_density = {TRUTH['imu.gyro_density']}
accel_density = {TRUTH['imu.accel_density']}
gyro_bias_walk = {TRUTH['imu.gyro_bias_walk']}
accel_bias_walk = {TRUTH['imu.accel_bias_walk']}
"""


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory):
    folder = tmp_path_factory.mktemp("roundtrip")
    campaign = folder / "roundtrip.toml"
    campaign.write_text(CAMPAIGN)
    result = fly_run("bs-smc", None, prepare_run(campaign=str(campaign), seed=0), keep_sensors=True)
    return calibrate_log(write_sim_log(result, folder / "roundtrip.ulg"))


def test_simulated_log_is_labelled_and_has_a_disarmed_rest(calibrated):
    assert calibrated.simulated
    rest = [s for s in calibrated.segments if s.kind == "rest"]
    assert rest and rest[0].duration == pytest.approx(20.0, abs=0.1)


WALKS = {"imu.gyro_bias_walk": "gyro bias random walk", "imu.accel_bias_walk": "accelerometer bias random walk"}
"""A 20 s rest may only bound a random walk: then the bound (key None) holds the truth."""


@pytest.mark.parametrize("key", sorted(TRUTH))
def test_each_parameter_within_its_interval(calibrated, key):
    q = next(q for q in calibrated.quantities if q.key == key or q.name == WALKS.get(key))
    assert q.ci[0] <= TRUTH[key] <= q.ci[1], (q.name, q.value, q.ci)


def test_point_estimates_close(calibrated):
    by = {q.key: q.value for q in calibrated.quantities if q.key}
    for key in ("imu.gyro_density", "imu.accel_density", "baro.noise", "vehicle.mass_ratio"):
        assert by[key] == pytest.approx(TRUTH[key], rel=0.05), key
    assert by["gps.delay"] == pytest.approx(TRUTH["gps.delay"], abs=0.03)
    assert by["vehicle.motor_tau"] == pytest.approx(TRUTH["vehicle.motor_tau"], rel=0.15)


def test_rotational_model_explains_held_out_blocks(calibrated):
    by = {q.name: q.value for q in calibrated.quantities}
    assert by["roll held-out free-run R^2"] >= 0.8 and by["pitch held-out free-run R^2"] >= 0.8
    assert by["roll torque effectiveness"] == pytest.approx(NOMINAL_EFFECTIVENESS[0], rel=0.05)
