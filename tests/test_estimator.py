"""The onboard estimator: consistency, covariance, whiteness, delay handling, and what it changes in flight."""
from __future__ import annotations

import numpy as np
import pytest
from scipy import linalg, stats

from flightlab.estimator.attitude import mahony_update
from flightlab.estimator.kalman import fuse_axis, predict_axis, process_noise, transition
from flightlab.estimator.onboard import initial_memory, onboard_step
from flightlab.estimator.params import PX4_DEFAULTS, PX4_PARAMETERS, from_px4, to_px4
from flightlab.sim.runner import simulate
from flightlab.vehicle import GRAVITY

PRM = PX4_DEFAULTS
DT = PRM.dt
GPS_PERIOD = 10
ACC_VAR = PRM.acc_noise ** 2
BIAS_VAR = (PRM.acc_bias_noise * DT) ** 2


def _filter_run(seed: int, steps: int = 6000):
    """One horizontal axis on the filter's own model (matched noise, white GPS, no unmodelled error).

    Returns the estimation errors and covariances after each GPS fusion, and the normalised
    GPS position innovations.
    """
    rng = np.random.default_rng(seed)
    f, g = transition(DT)
    p0 = np.diag([PRM.gps_pos_noise ** 2, PRM.gps_vel_noise ** 2, PRM.acc_bias_init ** 2])
    truth = rng.multivariate_normal(np.zeros(3), p0)
    x, P = np.zeros(3), p0.copy()
    errors, covs, innov = [], [], []
    for k in range(1, steps + 1):
        a_meas = 0.3 * np.sin(0.2 * k * DT)
        w = PRM.acc_noise * rng.standard_normal()
        truth = f @ truth + g * (a_meas - w)
        truth[2] += PRM.acc_bias_noise * DT * rng.standard_normal()
        predict_axis(x, P, a_meas, DT, ACC_VAR, BIAS_VAR)
        if k % GPS_PERIOD == 0:
            z_p = truth[0] + PRM.gps_pos_noise * rng.standard_normal()
            z_v = truth[1] + PRM.gps_vel_noise * rng.standard_normal()
            nu, s = fuse_axis(x, P, 0, z_p, PRM.gps_pos_noise ** 2, 1e9)
            fuse_axis(x, P, 1, z_v, PRM.gps_vel_noise ** 2, 1e9)
            errors.append(truth - x)
            covs.append(P.copy())
            innov.append(nu / np.sqrt(s))
    return np.array(errors), np.array(covs), np.array(innov)


def test_covariance_at_gps_instants_solves_the_lifted_riccati_equation():
    f, _ = transition(DT)
    q = process_noise(DT, PRM.acc_noise, PRM.acc_bias_noise)
    lifted_f = np.linalg.matrix_power(f, GPS_PERIOD)
    lifted_q = sum(np.linalg.matrix_power(f, i) @ q @ np.linalg.matrix_power(f, i).T for i in range(GPS_PERIOD))
    h = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    r = np.diag([PRM.gps_pos_noise ** 2, PRM.gps_vel_noise ** 2])
    prior = linalg.solve_discrete_are(lifted_f.T, h.T, lifted_q, r)
    x, P = np.zeros(3), np.diag([1.0, 1.0, 0.04])
    for k in range(1, 200_001):
        predict_axis(x, P, 0.0, DT, ACC_VAR, BIAS_VAR)
        if k % GPS_PERIOD == 0:
            before = P.copy()
            fuse_axis(x, P, 0, 0.0, r[0, 0], 1e9)
            fuse_axis(x, P, 1, 0.0, r[1, 1], 1e9)
    np.testing.assert_allclose(before, prior, rtol=1e-6)


@pytest.fixture(scope="module")
def monte_carlo():
    return [_filter_run(seed) for seed in range(100)]


def test_nees_within_chi_square_bounds(monte_carlo):
    errors = np.array([e for e, _, _ in monte_carlo])          # (runs, instants, 3)
    covs = np.array([c for _, c, _ in monte_carlo])
    nees = np.einsum("rki,rkij,rkj->rk", errors, np.linalg.inv(covs), errors)
    runs = nees.shape[0]
    mean = nees.mean(axis=0)
    low, high = stats.chi2.ppf([0.025, 0.975], 3 * runs) / runs
    inside = np.mean((mean > low) & (mean < high))
    assert inside > 0.9, f"only {inside:.1%} of GPS instants inside the 95 % band"
    assert 2.85 < nees.mean() < 3.15


def test_innovations_are_white(monte_carlo):
    _, _, innov = monte_carlo[0]
    innov = innov[50:]                                           # after convergence
    assert abs(innov.mean()) < 4 / np.sqrt(len(innov)) and 0.85 < innov.std() < 1.15
    lags = 10
    x = innov - innov.mean()
    acf = np.array([np.dot(x[:-k], x[k:]) / np.dot(x, x) for k in range(1, lags + 1)])
    n = len(x)
    ljung_box = n * (n + 2) * np.sum(acf ** 2 / (n - np.arange(1, lags + 1)))
    assert stats.chi2.sf(ljung_box, lags) > 0.01


def _ramp_error(filter_delay_steps: int, speed: float = 2.0) -> float:
    """Mean present-time north error [m] of the estimator on a vehicle moving at ``speed`` m/s
    north, with GPS samples 11 periods old (PX4's default delay)."""
    prm = PRM._replace(gps_delay_steps=filter_delay_steps)
    mem = initial_memory(prm, (0.0, 0.0, -5.0), (speed, 0.0, 0.0))
    f_body = np.array([0.0, 0.0, -GRAVITY])
    zero = np.zeros(3)
    errors = []
    for k in range(3000):
        t = k * DT
        sample_t = t - 0.11
        gps_pos = np.array([speed * sample_t, 0.0, -5.0])
        gps_vel = np.array([speed, 0.0, 0.0])
        onboard_step(mem, prm, zero, f_body, 0.0, -5.0, k % GPS_PERIOD == 0, gps_pos, gps_vel)
        if k > 1000:
            errors.append(mem.out[0, 0] - speed * t)
    return float(np.mean(errors))


def test_no_lag_bias_on_a_ramp_with_the_gps_delay_handled():
    assert abs(_ramp_error(PRM.gps_delay_steps)) < 0.005
    assert _ramp_error(0) == pytest.approx(-0.22, abs=0.01)   # a filter that ignores the delay lags


def test_mahony_converges_from_a_tilted_start_and_learns_the_gyro_bias():
    q = np.array([np.cos(0.05), np.sin(0.05), 0.0, 0.0])         # 5.7 deg of roll error
    bias = np.zeros(3)
    true_bias = np.array([0.01, -0.005, 0.0])
    f_body = np.array([0.0, 0.0, -GRAVITY])
    for _ in range(60_000):
        mahony_update(q, bias, true_bias, f_body, 0.0, DT, PRM.w_acc, PRM.w_mag, PRM.w_gyro_bias,
                      PRM.gyro_bias_max)
    roll = np.degrees(np.arctan2(2 * (q[0] * q[1] + q[2] * q[3]), 1 - 2 * (q[1] ** 2 + q[2] ** 2)))
    assert abs(roll) < 0.01
    np.testing.assert_allclose(bias, true_bias, atol=1e-4)


def _altitude_channel(result) -> tuple[float, float]:
    """Thrust std [% of full thrust] and altitude-channel chattering [%/s] of a flight."""
    percent = result.control[:, 0] / (4 * result.vehicle.thrust_max) * 100
    return float(percent.std()), float(np.abs(np.diff(percent)).sum() / (result.t[-1] - result.t[0]))


def test_estimator_removes_the_altitude_chattering():
    """Ablation on the earlier sample-log conditions (the tuned set, light turbulence, the paper's sensors, seed 0)."""
    raw = _altitude_channel(simulate("bs-smc", "tuned", seed=0, estimator="raw"))
    ekf = _altitude_channel(simulate("bs-smc", "tuned", seed=0, estimator="ekf"))
    assert raw == pytest.approx((6.5274, 325.28), rel=1e-3)
    assert ekf == pytest.approx((1.2843, 19.446), rel=1e-3)
    assert ekf[0] < raw[0] / 3 and ekf[1] < raw[1] / 10


def test_a_logs_ekf2_parameters_set_the_filter():
    """Each EKF2 or ATT parameter a log has replaces PX4's default (EKF2_GPS_DELAY from ms to filter
    steps); a float32 value reads as it was set; the rest stay; to_px4 inverts it."""
    logged = {"EKF2_BARO_NOISE": np.float32(2.0), "EKF2_GPS_V_NOISE": np.float32(0.4), "EKF2_GPS_DELAY": 200.0,
              "MC_ROLL_P": 6.5}
    params = from_px4(logged)
    assert (params.baro_noise, params.gps_vel_noise, params.gps_delay_steps) == (2.0, 0.4, 20)
    assert params._replace(baro_noise=3.5, gps_vel_noise=0.3, gps_delay_steps=11) == PX4_DEFAULTS
    assert from_px4(to_px4(params)) == params and set(to_px4(params)) == set(PX4_PARAMETERS.values())
    assert to_px4(PX4_DEFAULTS)["EKF2_GPS_DELAY"] == pytest.approx(110.0)
