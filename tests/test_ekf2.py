"""The joint error-state filter (flightlab.estimator.ekf2) on synthetic sensor streams: bias and
tilt convergence, consistency (NEES, normalised innovations), the delayed horizon, the output
predictor, the covariance prediction, and the layout the controllers read.

Timing of the streams, as the simulator drives the estimator: call ``k`` gets the mean IMU sample
over ``[k dt, (k + 1) dt]`` and the barometer and heading at ``(k + 1) dt``; a GPS sample that
arrives at call ``k`` was taken at ``(k + 1 - D) dt``. The initial state is the state at time 0,
so after call ``k`` the horizon is at ``(k + 1 - D) dt`` and the output at ``(k + 1) dt``.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pytest
from scipy import stats

from flightlab.estimator.ekf2 import (E_ACC_BIAS, E_ATT, E_GYRO_BIAS, E_POS, E_VEL, N_ERR, S_ACC_BIAS, S_GYRO_BIAS,
                                      S_POS, S_QUAT, S_VEL, Ekf2Memory, ekf2_initial_memory, ekf2_step)
from flightlab.estimator.kalman import P_BIAS, P_POS, P_VEL
from flightlab.estimator.onboard import estimate_as_paper_state, initial_memory
from flightlab.estimator.params import PX4_DEFAULTS
from flightlab.vehicle import GRAVITY

PRM = PX4_DEFAULTS
DT = PRM.dt
D = PRM.gps_delay_steps
GPS_PERIOD = 10
HOVER_FORCE = np.array([0.0, 0.0, -GRAVITY])
MC_PRM = PRM._replace(gyro_bias_init=0.02, acc_bias_init=0.05)
"""The Monte Carlo filter: PX4's noise, with initial bias uncertainties whose draws stay well
inside the bias clamps (EKF2_GYR_B_LIM, EKF2_ABL_LIM), so the truth is what the filter assumes."""


# ---- quaternion helpers (w, x, y, z; body to NED) -------------------------------------------------

def _qmul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def _rotvec_quat(r):
    angle = np.linalg.norm(r)
    if angle < 1e-15:
        return np.array([1.0, 0.0, 0.0, 0.0])
    return np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * np.asarray(r) / angle])


def _attitude_error(q_true, q_est):
    """NED rotation vector dtheta with q_true = dq(dtheta) * q_est [rad] (small-angle)."""
    e = _qmul(q_true, q_est * np.array([1.0, -1.0, -1.0, -1.0]))
    return 2.0 * e[1:] * np.sign(e[0])


def _euler_quat(roll, pitch, yaw):
    cr, sr, cp, sp, cy, sy = (np.cos(roll / 2), np.sin(roll / 2), np.cos(pitch / 2), np.sin(pitch / 2),
                              np.cos(yaw / 2), np.sin(yaw / 2))
    return np.array([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy])


# ---- sensor streams --------------------------------------------------------------------------------

class Streams(NamedTuple):
    """One call's inputs per row (GPS already delayed: the sample that arrives at that call)."""

    rate: np.ndarray       # (n, 3) rad/s
    force: np.ndarray      # (n, 3) m/s^2
    heading: np.ndarray    # (n,) rad
    baro: np.ndarray       # (n,) m, down
    gps_new: np.ndarray    # (n,) bool
    gps_pos: np.ndarray    # (n, 3) m
    gps_vel: np.ndarray    # (n, 3) m/s


class Record(NamedTuple):
    state: np.ndarray        # (n, 16) horizon nominal state after each call
    P: np.ndarray            # (n, 15, 15)
    q: np.ndarray            # (n, 4) output attitude
    out: np.ndarray          # (n, 3, 3)
    innovations: np.ndarray  # (n, 6, 2)


def _fly(mem, prm, s: Streams) -> Record:
    n = len(s.baro)
    rec = Record(np.empty((n, 16)), np.empty((n, N_ERR, N_ERR)), np.empty((n, 4)), np.empty((n, 3, 3)),
                 np.empty((n, 6, 2)))
    for k in range(n):
        ekf2_step(mem, prm, s.rate[k], s.force[k], s.heading[k], s.baro[k], bool(s.gps_new[k]), s.gps_pos[k],
                  s.gps_vel[k])
        rec.state[k] = mem.state
        rec.P[k] = mem.P
        rec.q[k] = mem.q
        rec.out[k] = mem.out
        rec.innovations[k] = mem.innovations
    return rec


class Truth(NamedTuple):
    q: np.ndarray    # (n, 4) at the end of each call's interval, (k + 1) dt
    vel: np.ndarray  # (n, 3)
    pos: np.ndarray  # (n, 3)
    rate: np.ndarray   # (n, 3) mean body rate over the interval
    force: np.ndarray  # (n, 3) mean specific force over the interval


def _at_rest(n: int, position=(0.0, 0.0, -1.0), q=(1.0, 0.0, 0.0, 0.0)) -> Truth:
    q = np.asarray(q, float)
    force = np.array([0.0, 0.0, 0.0])
    w, x, y, z = q
    # R^T [0, 0, -g]
    force[:] = -GRAVITY * np.array([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)])
    return Truth(np.tile(q, (n, 1)), np.zeros((n, 3)), np.tile(position, (n, 1)), np.zeros((n, 3)),
                 np.tile(force, (n, 1)))


def _circle(n: int, speed: float = 3.0, turn: float = 0.3, down: float = -10.0) -> Truth:
    """Level flight at ``speed`` m/s turning right at ``turn`` rad/s from north, starting at the
    origin: body rate (0, 0, turn), specific force (0, speed turn, -g), both constant."""
    psi = turn * (np.arange(n) + 1) * DT
    zero = np.zeros(n)
    q = np.stack([np.cos(psi / 2), zero, zero, np.sin(psi / 2)], -1)
    vel = np.stack([speed * np.cos(psi), speed * np.sin(psi), zero], -1)
    pos = np.stack([speed / turn * np.sin(psi), speed / turn * (1 - np.cos(psi)), zero + down], -1)
    return Truth(q, vel, pos, np.tile([0.0, 0.0, turn], (n, 1)), np.tile([0.0, speed * turn, -GRAVITY], (n, 1)))


def _yaw(q):
    w, x, y, z = q.T
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def _sense(truth: Truth, rng, *, gyro_bias=np.zeros(3), acc_bias=np.zeros(3), gyro_noise=0.0, acc_noise=0.0,
           heading_noise=0.0, baro_noise=0.0, gps_pos_noise=0.0, gps_vel_noise=0.0, gyro_walk=0.0, acc_walk=0.0,
           delay: int = D, gps: bool = True) -> Streams:
    """Measurements of ``truth``: constant biases plus optional random walks [per sqrt(s) rates
    as the filter's bias noises], white noise per call; GPS every GPS_PERIOD calls, ``delay`` old."""
    n = len(truth.pos)
    gb = gyro_bias + np.cumsum(gyro_walk * DT * rng.standard_normal((n, 3)), axis=0)
    ab = acc_bias + np.cumsum(acc_walk * DT * rng.standard_normal((n, 3)), axis=0)
    rate = truth.rate + gb + gyro_noise * rng.standard_normal((n, 3))
    force = truth.force + ab + acc_noise * rng.standard_normal((n, 3))
    heading = _yaw(truth.q) + heading_noise * rng.standard_normal(n)
    baro = truth.pos[:, 2] + baro_noise * rng.standard_normal(n)
    gp = truth.pos + gps_pos_noise * rng.standard_normal((n, 3))
    gv = truth.vel + gps_vel_noise * rng.standard_normal((n, 3))
    k = np.arange(n)
    gps_new = (k % GPS_PERIOD == 0) & (k >= delay) & gps
    taken = np.maximum(k - delay, 0)
    return Streams(rate, force, heading, baro, gps_new, gp[taken], gv[taken])


# ---- (a), (b): at rest --------------------------------------------------------------------------

def test_at_rest_it_levels_and_learns_the_gyro_bias():
    """30 s at rest, PX4-level IMU noise, a gyro bias of 1.1 deg/s (x, y, z) and an accelerometer bias:
    attitude within 1 deg, gyro bias within 1e-3 rad/s (and within 4 sigma of its own variance),
    covariance shrinks."""
    n = 3000
    truth = _at_rest(n)
    gyro_bias = np.array([0.01, -0.02, 0.005])
    rng = np.random.default_rng(1)
    streams = _sense(truth, rng, gyro_bias=gyro_bias, acc_bias=np.array([0.05, -0.05, 0.1]),
                     gyro_noise=PRM.gyro_noise, acc_noise=PRM.acc_noise, heading_noise=0.05, baro_noise=0.5,
                     gps_pos_noise=0.3, gps_vel_noise=0.1)
    mem = ekf2_initial_memory(PRM, truth.pos[0])
    p0 = np.diag(mem.P).copy()
    rec = _fly(mem, PRM, streams)
    angle = np.degrees(np.linalg.norm(_attitude_error(truth.q[-1], mem.q)))
    assert angle < 1.0
    bias_err = mem.gyro_bias - gyro_bias
    sigma = np.sqrt(np.diag(mem.P)[E_GYRO_BIAS:E_GYRO_BIAS + 3])
    assert np.all(np.abs(bias_err) < 1e-3), bias_err
    assert np.all(np.abs(bias_err) < 4 * sigma), (bias_err, sigma)
    shrunk = np.diag(mem.P) / p0
    assert np.all(shrunk[E_ATT:E_POS + 3] < 0.2) and np.all(shrunk[E_GYRO_BIAS:E_GYRO_BIAS + 3] < 0.01)
    assert shrunk[E_ACC_BIAS + 2] < 0.01          # the vertical accelerometer bias is observable at rest
    assert np.all(np.linalg.eigvalsh(rec.P[-1]) > 0) and np.array_equal(rec.P[-1], rec.P[-1].T)


@pytest.mark.parametrize("gps", [True, False])
def test_a_tilt_error_is_removed_through_gps_velocity(gps):
    """Start 5 deg off in roll and 3 deg in pitch, at rest, no sensor noise: with GPS the tilt
    goes below 0.3 deg in 20 s (specific force x tilt error -> velocity error -> GPS velocity
    innovation; what is left, 4 % of it, the filter took for a horizontal accelerometer bias, which
    at rest it cannot tell from tilt). Without GPS most of it stays: there is no
    accelerometer-as-gravity correction, only the barometer's weak second-order view of it."""
    n = 2000
    truth = _at_rest(n)
    mem = ekf2_initial_memory(PRM, truth.pos[0], q=_euler_quat(np.radians(5.0), np.radians(3.0), 0.0))
    rec = _fly(mem, PRM, _sense(truth, np.random.default_rng(0), gps=gps))
    tilt = np.degrees(np.linalg.norm(_attitude_error(truth.q[-1], mem.q)[:2]))
    if gps:
        assert tilt < 0.3
        assert np.abs(rec.innovations[:300, 2:4, 0]).max() > 0.05   # it was seen as a velocity error
    else:
        assert tilt > 4.0
        assert np.all(rec.innovations[:, :5] == 0.0)


# ---- (c), (e): consistency on a circle -------------------------------------------------------------

def _monte_carlo_run(seed: int, prm, n: int = 3000, truth_prm=None):
    """One circle with every error at ``truth_prm``'s levels (default: the filter's own): initial
    errors drawn from the initial covariance, white IMU noise, bias random walks, white GPS,
    barometer and heading noise. Returns, per GPS fusion, the horizon's error (attitude, velocity,
    position) and covariance, and the normalised innovations (6 rows) of the calls with GPS."""
    truth_prm = truth_prm or prm
    rng = np.random.default_rng(seed)
    truth = _circle(n)
    sd = np.sqrt(np.diag(ekf2_initial_memory(truth_prm, (0.0, 0.0, 0.0)).P))
    e0 = sd * rng.standard_normal(N_ERR)
    q0 = np.array([1.0, 0.0, 0.0, 0.0])
    mem = ekf2_initial_memory(prm, np.array([0.0, 0.0, -10.0]) - e0[E_POS:E_POS + 3],
                              np.array([3.0, 0.0, 0.0]) - e0[E_VEL:E_VEL + 3],
                              _qmul(_rotvec_quat(-e0[E_ATT:E_ATT + 3]), q0))
    streams = _sense(truth, rng, gyro_bias=e0[E_GYRO_BIAS:E_GYRO_BIAS + 3], acc_bias=e0[E_ACC_BIAS:E_ACC_BIAS + 3],
                     gyro_noise=truth_prm.gyro_noise, acc_noise=truth_prm.acc_noise, heading_noise=truth_prm.head_noise,
                     baro_noise=truth_prm.baro_noise, gps_pos_noise=truth_prm.gps_pos_noise,
                     gps_vel_noise=truth_prm.gps_vel_noise, gyro_walk=truth_prm.gyro_bias_noise,
                     acc_walk=truth_prm.acc_bias_noise)
    rec = _fly(mem, prm, streams)
    fused = np.flatnonzero(streams.gps_new)
    at = fused - D                                     # the truth index of the horizon's time
    errors = np.concatenate([np.array([_attitude_error(truth.q[j], rec.state[k, S_QUAT:S_QUAT + 4])
                                       for k, j in zip(fused, at)]),
                             truth.vel[at] - rec.state[fused, S_VEL:S_VEL + 3],
                             truth.pos[at] - rec.state[fused, S_POS:S_POS + 3]], axis=1)
    covs = rec.P[fused][:, :E_POS + 3, :E_POS + 3]
    innov = rec.innovations[fused, :, 0] / np.sqrt(rec.innovations[fused, :, 1])
    return errors, covs, innov, rec.P[-1]


def _nees(runs, dims: slice):
    errors = np.array([r[0][:, dims] for r in runs])
    covs = np.array([r[1][:, dims, dims] for r in runs])
    return np.einsum("rki,rkij,rkj->rk", errors, np.linalg.inv(covs), errors)


@pytest.fixture(scope="module")
def monte_carlo():
    return [_monte_carlo_run(seed, MC_PRM) for seed in range(20)]


def test_nees_of_position_and_velocity_within_the_chi_square_band(monte_carlo):
    """20 runs of 30 s on a circle: the position/velocity NEES (6 dof) at the GPS fusions,
    averaged over runs, lies in its two-sided 95 % chi-square band at most instants, and its grand
    mean is near 6; with the attitude error too (9 dof), near 9."""
    nees = _nees(monte_carlo, slice(E_VEL, E_POS + 3))
    runs = nees.shape[0]
    low, high = stats.chi2.ppf([0.025, 0.975], 6 * runs) / runs
    mean = nees.mean(axis=0)
    inside = np.mean((mean > low) & (mean < high))
    assert inside > 0.85, f"only {inside:.1%} of GPS instants inside the 95 % band"
    assert 5.2 < nees.mean() < 6.8
    assert 8.1 < _nees(monte_carlo, slice(E_ATT, E_POS + 3)).mean() < 9.9


def test_an_overconfident_filter_fails_the_same_band():
    """The check can fail: a filter assuming a third of the true accelerometer and GPS noise."""
    runs = [_monte_carlo_run(seed, MC_PRM._replace(acc_noise=0.35 / 3, gps_pos_noise=0.5 / 3, gps_vel_noise=0.3 / 3),
                             n=1500, truth_prm=MC_PRM) for seed in range(5)]
    assert _nees(runs, slice(E_VEL, E_POS + 3)).mean() > 15.0


def test_normalised_innovations_have_unit_variance_and_the_covariance_stays_healthy(monte_carlo):
    """Innovations (measurement minus prediction) over their predicted variance, after 5 s: mean
    near 0, std near 1 for GPS position N, E, velocity N, E, D and the barometer; the final
    covariance is symmetric positive definite."""
    innov = np.concatenate([r[2][50:] for r in monte_carlo])
    assert np.all(np.abs(innov.mean(axis=0)) < 4 / np.sqrt(len(innov)) + 0.03)
    np.testing.assert_allclose(innov.std(axis=0), 1.0, atol=0.06)
    for *_, p_end in monte_carlo:
        assert np.array_equal(p_end, p_end.T) and np.linalg.eigvalsh(p_end).min() > 0


# ---- (d): the delayed horizon and the output predictor --------------------------------------------

def test_the_delayed_horizon_is_the_undelayed_filter_shifted_by_the_delay():
    """Same sensors, the filter with D = 11 and with D = 0 (the GPS sample given when it was
    taken): the delayed filter's horizon after call k is the undelayed filter after call k - D,
    state and covariance."""
    n = 800
    truth = _circle(n)
    noise = dict(gyro_bias=np.array([0.003, -0.002, 0.001]), gyro_noise=PRM.gyro_noise, acc_noise=PRM.acc_noise,
                 heading_noise=0.05, baro_noise=0.5, gps_pos_noise=0.3, gps_vel_noise=0.1)
    delayed = _sense(truth, np.random.default_rng(3), **noise)
    now = _sense(truth, np.random.default_rng(3), **noise, delay=0)
    # the undelayed filter gets each sample when it was taken: at call k - D, not k
    gps_new = np.zeros(n, bool)
    gps_new[:n - D] = delayed.gps_new[D:]
    now = now._replace(gps_new=gps_new)
    start = (0.0, 0.0, -10.0), (3.0, 0.0, 0.0)
    a = _fly(ekf2_initial_memory(PRM, *start), PRM, delayed)
    b = _fly(ekf2_initial_memory(PRM._replace(gps_delay_steps=0), *start), PRM._replace(gps_delay_steps=0), now)
    np.testing.assert_array_equal(a.state[D:], b.state[:n - D])
    np.testing.assert_array_equal(a.P[D:], b.P[:n - D])
    np.testing.assert_array_equal(a.innovations[D:, :5], b.innovations[:n - D, :5])


def test_a_gps_position_step_reaches_the_horizon_when_its_sample_time_does():
    """GPS north jumps by 2 m for samples taken from call 300 on: nothing changes before call
    300 + D, where the step's first sample is fused; its innovation is + 2 m (measurement minus
    prediction) and the horizon moves north."""
    n, jump_at = 500, 300
    truth = _at_rest(n)
    base = _sense(truth, np.random.default_rng(0))
    stepped_pos = base.gps_pos.copy()
    taken = np.maximum(np.arange(n) - D, 0)
    stepped_pos[taken >= jump_at, 0] += 2.0
    a = _fly(ekf2_initial_memory(PRM, truth.pos[0]), PRM, base)
    b = _fly(ekf2_initial_memory(PRM, truth.pos[0]), PRM, base._replace(gps_pos=stepped_pos))
    first = jump_at + D
    first += (-first) % GPS_PERIOD                      # the first GPS call with a sample that new
    assert first == 320
    np.testing.assert_array_equal(a.state[:first], b.state[:first])
    assert np.abs(a.innovations[first:, 0, 0]).max() < 1e-9
    assert b.innovations[first, 0, 0] == pytest.approx(2.0, abs=1e-6)
    assert b.innovations[first, 0, 1] > PRM.gps_pos_noise ** 2
    assert b.state[first, S_POS] - a.state[first, S_POS] > 0.1


def _quiet(prm):
    """The filter with observations so noisy that their fusions change nothing measurable (its
    memory is made with ``prm``'s, not these, initial uncertainties)."""
    return prm._replace(baro_noise=1e9, head_noise=1e9, gps_pos_noise=1e9, gps_vel_noise=1e9)


def test_without_corrections_the_output_is_the_horizon_state_propagated():
    """No effective fusion, a tumbling and accelerating IMU stream, non-zero bias estimates: the
    present-time output after call k equals the horizon state after call k + D (the same samples
    propagated), attitude, velocity and position."""
    prm = _quiet(PRM)
    n = 300
    rng = np.random.default_rng(5)
    rate = np.cumsum(0.05 * rng.standard_normal((n, 3)), axis=0)
    force = HOVER_FORCE + np.cumsum(0.2 * rng.standard_normal((n, 3)), axis=0)
    streams = Streams(rate, force, np.zeros(n), np.zeros(n), np.arange(n) % GPS_PERIOD == 0, np.zeros((n, 3)),
                      np.zeros((n, 3)))
    mem = ekf2_initial_memory(PRM, (1.0, 2.0, -3.0), (0.5, -0.2, 0.1), _euler_quat(0.1, -0.2, 0.3))
    mem.state[S_GYRO_BIAS:S_GYRO_BIAS + 3] = (0.01, -0.02, 0.03)
    mem.state[S_ACC_BIAS:S_ACC_BIAS + 3] = (0.1, -0.1, 0.2)
    rec = _fly(mem, prm, streams)
    horizon = rec.state[D:]
    np.testing.assert_allclose(rec.q[:n - D], horizon[:, S_QUAT:S_QUAT + 4], atol=1e-9)
    np.testing.assert_allclose(rec.out[:n - D, :, P_VEL], horizon[:, S_VEL:S_VEL + 3], atol=1e-9)
    np.testing.assert_allclose(rec.out[:n - D, :, P_POS], horizon[:, S_POS:S_POS + 3], atol=1e-9)
    assert np.abs(rec.out[-1, :, P_POS] - (1.0, 2.0, -3.0)).max() > 1.0    # it did move


def test_the_output_predictor_pulls_back_with_ekf2s_time_constants():
    """Push the present-time output 1 m north and 0.1 rad in yaw off the horizon (no fusion, at
    rest): the position error decays with EKF2_TAU_POS (about e^-1 after 0.25 s; the integral
    term's overshoot below 10 %, gone after 4 s), the velocity is left alone, and the yaw error
    is corrected through the delta angles within half a second."""
    prm = _quiet(PRM)
    n = 400
    truth = _at_rest(n)
    mem = ekf2_initial_memory(PRM, truth.pos[0])
    offset = _rotvec_quat([0.0, 0.0, 0.1])
    for row in (mem.now, *mem.output):
        row[S_POS] += 1.0
        row[S_QUAT:S_QUAT + 4] = _qmul(offset, row[S_QUAT:S_QUAT + 4])
    rec = _fly(mem, prm, _sense(truth, np.random.default_rng(0), gps=False))
    north = rec.out[:, 0, P_POS] - truth.pos[:, 0]
    tau = int(prm.tau_pos / DT)
    assert north[D - 1] == 1.0 and 0.25 < north[D + tau] < 0.45
    assert np.abs(north[D + 4 * tau:]).max() < 0.1 and abs(north[-1]) < 0.03
    assert np.abs(rec.out[:, :, P_VEL]).max() < 1e-9
    yaw_error = np.abs(np.degrees([_attitude_error(truth.q[k], rec.q[k])[2] for k in range(n)]))
    assert yaw_error[D] > 5.0 and yaw_error[D + 2 * tau] < 1.0 and yaw_error[-1] < 0.01


# ---- the model ---------------------------------------------------------------------------------

def test_covariance_prediction_is_f_p_ft_plus_q_with_f_the_error_jacobian():
    """One prediction (D = 0, no effective fusion) from a full-rank covariance, rotating and
    accelerating: P1 = F P0 F^T + Q, F the finite-difference Jacobian of the filter's own
    propagation in its error coordinates (to the O(dt^2) that F = I + A dt leaves out), Q the
    documented diagonal."""
    base = PRM._replace(gps_delay_steps=0)
    prm = _quiet(base)
    rate, force = np.array([0.3, -0.5, 0.8]), np.array([1.0, -2.0, -9.0])
    q0 = _euler_quat(0.2, -0.1, 0.7)
    start = dict(position_ned=(1.0, 2.0, -3.0), velocity_ned=(2.0, -1.0, 0.5), q=q0)

    def one_step(error):
        mem = ekf2_initial_memory(base, **start)
        x = mem.state
        x[S_QUAT:S_QUAT + 4] = _qmul(_rotvec_quat(error[E_ATT:E_ATT + 3]), x[S_QUAT:S_QUAT + 4])
        x[S_VEL:S_VEL + 3] += error[E_VEL:E_VEL + 3]
        x[S_POS:S_POS + 3] += error[E_POS:E_POS + 3]
        x[S_GYRO_BIAS:S_GYRO_BIAS + 3] += error[E_GYRO_BIAS:E_GYRO_BIAS + 3]
        x[S_ACC_BIAS:S_ACC_BIAS + 3] += error[E_ACC_BIAS:E_ACC_BIAS + 3]
        mem.now[:] = x[:10]
        ekf2_step(mem, prm, rate, force, 0.0, 0.0, False, np.zeros(3), np.zeros(3))
        return mem

    ref = one_step(np.zeros(N_ERR))
    eps = 1e-6
    jac = np.empty((N_ERR, N_ERR))
    for i in range(N_ERR):
        e = np.zeros(N_ERR)
        e[i] = eps
        x = one_step(e).state
        col = np.empty(N_ERR)
        col[E_ATT:E_ATT + 3] = _attitude_error(x[S_QUAT:S_QUAT + 4], ref.state[S_QUAT:S_QUAT + 4])
        col[E_VEL:] = np.delete(x - ref.state, S_QUAT + np.arange(4))
        jac[:, i] = col / eps
    rng = np.random.default_rng(0)
    a = rng.standard_normal((N_ERR, N_ERR)) * 0.1
    p0 = a @ a.T + 0.01 * np.eye(N_ERR)
    mem = ekf2_initial_memory(base, **start)
    mem.P[:] = p0
    ekf2_step(mem, prm, rate, force, 0.0, 0.0, False, np.zeros(3), np.zeros(3))
    q = np.diag(np.repeat([(prm.gyro_noise * DT) ** 2, (prm.acc_noise * DT) ** 2, 0.0,
                           (prm.gyro_bias_noise * DT) ** 2, (prm.acc_bias_noise * DT) ** 2], 3))
    np.testing.assert_allclose(mem.P, jac @ p0 @ jac.T + q, atol=3e-4 * np.abs(p0).max())
    # and the blocks of F are where the model says: velocity from attitude is -[a]x dt
    a_ned = (ref.state[S_VEL:S_VEL + 3] - np.array(start["velocity_ned"])) / DT - [0.0, 0.0, GRAVITY]
    skew = np.array([[0, -a_ned[2], a_ned[1]], [a_ned[2], 0, -a_ned[0]], [-a_ned[1], a_ned[0], 0]])
    np.testing.assert_allclose(jac[E_VEL:E_VEL + 3, E_ATT:E_ATT + 3], -skew * DT, atol=1e-4)


def test_the_accelerometer_bias_is_clamped_to_abl_lim():
    """A vertical accelerometer bias of 0.6 m/s^2, beyond EKF2_ABL_LIM = 0.4: the estimate stops at the clamp."""
    n = 1500
    truth = _at_rest(n)
    rec = _fly(ekf2_initial_memory(PRM, truth.pos[0]), PRM,
               _sense(truth, np.random.default_rng(0), acc_bias=np.array([0.0, 0.0, 0.6])))
    assert np.abs(rec.state[:, S_ACC_BIAS:S_ACC_BIAS + 3]).max() == PRM.acc_bias_limit
    assert rec.state[-1, S_ACC_BIAS + 2] == PRM.acc_bias_limit
    np.testing.assert_allclose(rec.out[-1, 2, P_BIAS], PRM.acc_bias_limit, atol=1e-6)   # NED, level


def test_initial_memory_has_ekf2s_initial_uncertainties():
    mem = ekf2_initial_memory(PRM, (1.0, 2.0, -3.0), (0.1, 0.2, 0.3), (2.0, 0.0, 0.0, 0.0))
    expected = np.array([0.1, 0.1, 0.3, 0.3, 0.3, 0.45, 0.5, 0.5, 3.5, 0.1, 0.1, 0.1, 0.2, 0.2, 0.2]) ** 2
    np.testing.assert_allclose(np.diag(mem.P), expected)
    assert np.count_nonzero(mem.P - np.diag(np.diag(mem.P))) == 0
    np.testing.assert_array_equal(mem.q, [1.0, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(mem.out, [[1.0, 0.1, 0.0], [2.0, 0.2, 0.0], [-3.0, 0.3, 0.0]])
    assert mem.imu.shape == (D + 1, 6) and mem.output.shape == (D + 1, 10) and mem.step[0] == 0


# ---- (f): what the controllers read ------------------------------------------------------------

def test_estimate_as_paper_state_reads_an_ekf2_memory_in_the_same_layout():
    """Same start: the same paper-frame estimate from either memory; after flying, the estimate
    is the output predictor's position and velocity (z up), its attitude and rate minus gyro bias."""
    q = _euler_quat(0.1, -0.05, 1.2)
    rate = np.array([0.01, 0.02, -0.03])
    est_a, est_b, qa, qb = np.zeros(12), np.zeros(12), np.zeros(4), np.zeros(4)
    estimate_as_paper_state(initial_memory(PRM, (1.0, 2.0, -3.0), (0.4, 0.5, 0.6), q), rate, est_a, qa)
    estimate_as_paper_state(ekf2_initial_memory(PRM, (1.0, 2.0, -3.0), (0.4, 0.5, 0.6), q), rate, est_b, qb)
    np.testing.assert_allclose(est_b, est_a, atol=1e-15)
    np.testing.assert_allclose(qb, qa, atol=1e-15)
    np.testing.assert_allclose(est_b[:9], [1.0, 2.0, 3.0, 0.4, 0.5, -0.6, 0.1, -0.05, 1.2], atol=1e-12)

    n = 400
    truth = _circle(n)
    mem = ekf2_initial_memory(PRM, (0.0, 0.0, -10.0), (3.0, 0.0, 0.0))
    _fly(mem, PRM, _sense(truth, np.random.default_rng(2), gyro_bias=np.array([0.01, 0.0, -0.01]),
                          acc_noise=0.1, gps_pos_noise=0.2))
    est, q_out = np.zeros(12), np.zeros(4)
    estimate_as_paper_state(mem, truth.rate[-1], est, q_out)
    o = mem.out
    np.testing.assert_array_equal(est[:6], [o[0, P_POS], o[1, P_POS], -o[2, P_POS], o[0, P_VEL], o[1, P_VEL],
                                            -o[2, P_VEL]])
    np.testing.assert_array_equal(q_out, mem.q)
    np.testing.assert_allclose(est[9:], truth.rate[-1] - mem.gyro_bias)
    np.testing.assert_allclose(est[0:3], truth.pos[-1] * [1, 1, -1], atol=0.5)
    assert abs(est[8] - _yaw(truth.q[-1:])[0]) < np.radians(2.0)


def _plain_run(n: int = 40) -> Ekf2Memory:
    """The filter over a short noisy circle (GPS delayed 3 periods), from a fresh memory."""
    streams = _sense(_circle(n), np.random.default_rng(4), gyro_noise=0.01, acc_noise=0.1, delay=3)
    prm = PRM._replace(gps_delay_steps=3)
    mem = ekf2_initial_memory(prm, (0.0, 0.0, -10.0), (3.0, 0.0, 0.0))
    for k in range(n):
        ekf2_step(mem, prm, streams.rate[k], streams.force[k], streams.heading[k], streams.baro[k],
                  bool(streams.gps_new[k]), streams.gps_pos[k], streams.gps_vel[k])
    return mem


def test_plain_python_is_the_compiled_filter(tmp_path):
    """The filter run in a process with FLIGHTLAB_NO_JIT=1 (every helper plain Python) gives this
    process's result, to rounding."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    here = Path(__file__).resolve().parent
    out = tmp_path / "plain.npz"
    code = ("import numpy as np, test_ekf2 as t; m = t._plain_run(); "
            f"np.savez({str(out)!r}, **{{k: getattr(m, k) for k in ('state', 'P', 'q', 'out', 'innovations', 'now')}})")
    env = {**os.environ, "FLIGHTLAB_NO_JIT": "1", "PYTHONPATH": os.pathsep.join([str(here), str(here.parent)])}
    subprocess.run([sys.executable, "-c", code], check=True, env=env, cwd=here, timeout=300)
    plain, compiled = np.load(out), _plain_run()
    for name in plain.files:
        np.testing.assert_allclose(plain[name], getattr(compiled, name), rtol=1e-12, atol=1e-12, err_msg=name)


def test_the_simulator_flies_on_the_joint_filter_and_logs_its_innovations(tmp_path):
    """``--estimator ekf2``: the paper-outdoor flight completes on the joint filter, whose estimate
    tracks the truth as the split filters' does (the GPS slow error, shared, dominates position),
    and the sensor log carries its innovations."""
    from typer.testing import CliRunner

    from flightlab.cli import app
    from flightlab.estimator.choice import ONBOARD, estimator_step
    from flightlab.io.ulog.topics import read_topics
    from flightlab.sim.runner import ESTIMATORS, simulate

    assert set(ONBOARD) <= set(ESTIMATORS) and "ekf2" in ONBOARD
    split, joint = (simulate("bs-smc", seed=0, campaign="paper-outdoor", estimator=e) for e in ("ekf", "ekf2"))
    assert split.crashed_at is None and joint.crashed_at is None and joint.settings["estimator"] == "ekf2"
    error = {name: r.seen - r.true for name, r in (("ekf", split), ("ekf2", joint))}
    rms = {name: np.sqrt(np.mean(e[:, :3] ** 2, axis=0)) for name, e in error.items()}
    np.testing.assert_allclose(rms["ekf2"], rms["ekf"], rtol=0.2)
    assert np.degrees(np.abs(error["ekf2"][:, 6:8]).max()) < 3.0
    assert not np.array_equal(joint.seen, split.seen)   # the other filter did fly
    result = CliRunner().invoke(app, ["simulate", "-c", "pd", "--runs", "1", "--estimator", "ekf2", "--sensors",
                                      "-o", str(tmp_path)])
    assert result.exit_code == 0, result.output
    innovations = read_topics(next(tmp_path.glob("pd_*.ulg")), ["estimator_innovations"]).table("estimator_innovations")
    assert np.std(innovations["gps_hpos[0]"]) > 0.05
    for name, estimator in ONBOARD.items():   # called from Python, the step of the memory's own filter
        mem = estimator.initial(PX4_DEFAULTS, (0.0, 0.0, 0.0))
        estimator_step(mem, PX4_DEFAULTS, np.zeros(3), np.array([0.0, 0.0, -GRAVITY]), 0.0, 0.0, False,
                       np.zeros(3), np.zeros(3))
        assert isinstance(mem, estimator.memory) and mem.step[0] == 1, name
