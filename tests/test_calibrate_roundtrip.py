"""A simulated log calibrated back recovers the simulator's own noise, delay and thrust parameters."""
from __future__ import annotations

import numpy as np
import pytest

from flightlab.calibrate.identify import calibrate_log
from flightlab.calibrate.thrust import NOMINAL_EFFECTIVENESS
from flightlab.io.simlog import write_sim_log
from flightlab.sim.runner import fly_run, prepare_run

TRUTH = {"imu.gyro_density": 2e-4, "imu.accel_density": 4e-3, "imu.gyro_bias_walk": 1e-5,
         "imu.accel_bias_walk": 1e-4, "baro.noise": 0.2, "gps.delay": 0.15, "vehicle.mass_ratio": 1.1,
         "vehicle.motor_tau": 0.05, "vehicle.inertia_ratio": 1.0, "gps.jitter": 0.3, "gps.velocity_noise": 0.05,
         "gps.velocity_noise_down": 0.08}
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
jitter = {TRUTH['gps.jitter']}
velocity_noise = {TRUTH['gps.velocity_noise']}
velocity_noise_down = {TRUTH['gps.velocity_noise_down']}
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
    """An upper bound (the GPS noise from innovations, which hold the filter's own uncertainty
    too) holds the truth below its interval's top; every other value holds it inside."""
    q = next(q for q in calibrated.quantities if q.key == key or q.name == WALKS.get(key))
    low = 0.0 if q.bound == "<=" else q.ci[0]
    assert low <= TRUTH[key] <= q.ci[1], (q.name, q.value, q.ci)


def test_a_calibration_log_states_its_filter_and_innovation_variances(calibrated):
    """The log's EKF2 parameters are the filter's; each logged variance is the filter's own
    prediction variance plus its assumed observation noise, so never below that noise."""
    from flightlab.estimator.params import PX4_DEFAULTS, to_px4
    from flightlab.io.ulog.topics import read_topics

    raw = read_topics(calibrated.log, ["estimator_innovation_variances"])
    for name, value in to_px4(PX4_DEFAULTS).items():
        assert raw.parameters[name] == pytest.approx(value, rel=1e-6), name
    var = raw.table("estimator_innovation_variances")
    fused = np.asarray(var["gps_hpos[0]"]) > 0
    assert fused.mean() > 0.9
    assert np.all(np.asarray(var["gps_hpos[0]"])[fused] >= PX4_DEFAULTS.gps_pos_noise ** 2 * (1 - 1e-6))
    assert np.all(np.asarray(var["baro_vpos"])[fused] >= PX4_DEFAULTS.baro_noise ** 2 * (1 - 1e-6))


def test_the_gps_noise_bounds_from_the_logged_innovations_are_tight(calibrated):
    """The simulated log carries the estimator's innovations and the filter's EKF2 parameters: the
    innovation RMS bounds each GPS noise within 30 % above it."""
    by = {q.key: q for q in calibrated.quantities if q.key}
    for key in ("gps.jitter", "gps.velocity_noise", "gps.velocity_noise_down"):
        assert by[key].bound == "<=" and TRUTH[key] <= by[key].value <= 1.3 * TRUTH[key], (key, by[key].value)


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
