"""PX4's hover thrust estimator: the law on synthetic data, the stage on a flight it estimated and on
the real logs (flightlab.control.px4.hover_thrust, flightlab.analysis.px4_hover_thrust)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from flightlab.analysis.px4_hover_thrust import hover_thrust_stage
from flightlab.analysis.px4_log import LogView, log_view
from flightlab.analysis.px4_replay import GOALS
from flightlab.control.px4.hover_thrust import (M_ACCEL_VAR, M_HOVER, M_HOVER_VAR, M_INNOV, M_RATIO_LPF,
                                                M_TEST_RATIO, MEMORY_SIZE, accel_innovation, hover_thrust_bounds,
                                                reset_hover_thrust, update_hover_thrust)
from flightlab.control.px4.params import Px4Parameters
from flightlab.control.px4.position import ONE_G

DT = 0.01
NOISE, GATE, ERR_INIT, VXY_THR, VZ_THR = 0.0036, 3.0, 0.1, 10.0, 2.0
"""PX4's defaults of HTE_HT_NOISE, HTE_ACC_GATE, HTE_HT_ERR_INIT, HTE_VXY_THR, HTE_VZ_THR."""
LO, HI = hover_thrust_bounds(0.5, 0.2)


def _thrust(k: int) -> float:
    """A vertical thrust that varies around 0.4 [normalised] at sample k of 100 Hz."""
    return 0.4 + 0.03 * math.sin(2 * math.pi * 0.3 * k * DT)


def _fly(mem: np.ndarray, true_hover: float, steps: range, noise: float, rng) -> np.ndarray:
    """Update on ``steps`` of an acceleration from ``true_hover`` with white noise [m/s^2]; the
    memory after each update."""
    out = np.empty((len(steps), MEMORY_SIZE))
    for j, k in enumerate(steps):
        acc = ONE_G * _thrust(k) / true_hover - ONE_G + (rng.normal(0.0, noise) if noise else 0.0)
        update_hover_thrust(mem, 0, DT, acc, _thrust(k), 1.0, 0.2, NOISE, GATE, VXY_THR, VZ_THR, LO, HI)
        out[j] = mem
    return out


def _converged(rng) -> np.ndarray:
    mem = np.zeros(MEMORY_SIZE)
    reset_hover_thrust(mem, 0, 0.5, ERR_INIT)
    _fly(mem, 0.4, range(2000), 1.0, rng)
    return mem


def test_bounds_and_reset():
    assert hover_thrust_bounds(0.5, 0.2) == pytest.approx((0.3, 0.7))
    assert hover_thrust_bounds(0.95, 0.2) == pytest.approx((0.75, 0.9))
    assert hover_thrust_bounds(0.05, 0.1) == pytest.approx((0.0, 0.2))
    mem = np.full(MEMORY_SIZE, 7.0)
    reset_hover_thrust(mem, 0, 0.95, 0.1)
    assert mem[M_HOVER] == 0.9 and mem[M_HOVER_VAR] == pytest.approx(0.01) and mem[M_ACCEL_VAR] == 5.0
    assert mem[M_RATIO_LPF] == 7.0  # PX4 keeps its low-passes over a reset


def test_the_estimate_converges_to_the_true_hover_thrust():
    # true hover thrust 0.4, the estimate starts at MPC_THR_HOVER 0.5, accelerations with 1 m/s^2 noise at 100 Hz
    mem = np.zeros(MEMORY_SIZE)
    reset_hover_thrust(mem, 0, 0.5, ERR_INIT)
    history = _fly(mem, 0.4, range(6000), 1.0, np.random.default_rng(1))
    hover = history[:, M_HOVER]
    assert abs(hover[199] - 0.4) < 0.01                       # within 0.01 after 2 s
    assert np.abs(hover[499:] - 0.4).max() < 0.005            # and within 0.005 from 5 s on
    assert history[-1, M_ACCEL_VAR] == pytest.approx(1.0, abs=0.15)   # the noise variance learnt
    assert ((hover >= LO) & (hover <= HI)).all()


def test_an_innovation_beyond_the_gate_is_rejected():
    mem = _converged(np.random.default_rng(2))
    before = mem.copy()
    predicted = ONE_G * 0.4 / before[M_HOVER] - ONE_G
    update_hover_thrust(mem, 0, DT, predicted + 50.0, 0.4, 1.0, 0.2, NOISE, GATE, VXY_THR, VZ_THR, LO, HI)
    assert mem[M_TEST_RATIO] > 1.0 and mem[M_INNOV] == pytest.approx(50.0)
    assert mem[M_HOVER] == before[M_HOVER]
    assert mem[M_HOVER_VAR] == pytest.approx(before[M_HOVER_VAR] + (NOISE * DT) ** 2, rel=1e-12)  # predict only


def test_the_estimate_stays_within_its_bounds():
    # a true hover thrust of 0.2 is below MPC_THR_HOVER - HTE_THR_RANGE = 0.3: the estimate stops there
    mem = np.zeros(MEMORY_SIZE)
    reset_hover_thrust(mem, 0, 0.5, ERR_INIT)
    hover = _fly(mem, 0.2, range(3000), 0.5, np.random.default_rng(3))[:, M_HOVER]
    assert hover.min() == LO and hover[-1] == LO


def test_sustained_rejection_bumps_the_variance_and_the_estimate_follows():
    # the hover thrust steps from 0.4 to 0.65 (a payload): the innovations fail the gate; once the
    # signed test ratio's low-pass exceeds 0.2, each rejection adds 1e3 Q dt^2 to the variance
    mem = _converged(np.random.default_rng(4))
    q = (NOISE * DT) ** 2
    start = mem.copy()
    before = np.vstack([start, _fly(mem, 0.65, range(2000, 4000), 0.0, None)[:-1]])
    after = np.vstack([before[1:], mem])
    rejected = after[:, M_TEST_RATIO] >= 1.0
    growth = (after[:, M_HOVER_VAR] - before[:, M_HOVER_VAR]) / q
    large = np.abs(before[:, M_RATIO_LPF]) > 0.2
    assert rejected[0] and not large[0] and growth[0] == pytest.approx(1.0)  # rejected, not yet bumped
    np.testing.assert_allclose(growth[rejected & ~large], 1.0)
    assert (rejected & large).sum() > 10
    np.testing.assert_allclose(growth[rejected & large], 1001.0)
    first_bump = np.flatnonzero(rejected & large)[0]
    assert rejected[:first_bump].sum() > 5     # only after earlier rejections
    hover = after[:, M_HOVER]
    assert hover[first_bump] == pytest.approx(before[first_bump, M_HOVER])
    assert (hover[999] - 0.4) / (0.65 - 0.4) > 0.8  # most of the way within 10 s


def test_the_law_compiles_in_nopython_mode():
    numba = pytest.importorskip("numba")
    compiled = numba.njit(update_hover_thrust)
    a, b = np.zeros(MEMORY_SIZE), np.zeros(MEMORY_SIZE)
    for mem in (a, b):
        reset_hover_thrust(mem, 0, 0.5, ERR_INIT)
    rng = np.random.default_rng(5)
    for k in range(300):
        acc = ONE_G * _thrust(k) / 0.45 - ONE_G + rng.normal(0.0, 2.0)
        args = (DT, acc, _thrust(k), 11.0, -2.5, NOISE, GATE, VXY_THR, VZ_THR, LO, HI)
        update_hover_thrust(a, 0, *args)
        compiled(b, 0, *args)
    np.testing.assert_allclose(b, a, rtol=1e-12, atol=0)
    assert numba.njit(accel_innovation)(1.0, 0.4, 0.5) == accel_innovation(1.0, 0.4, 0.5)
    assert numba.njit(hover_thrust_bounds)(0.5, 0.2) == hover_thrust_bounds(0.5, 0.2)


T0 = 1_000_000
ARM_S, TAKEOFF_S, CLIMB_S, END_S = 0.5, 2.0, 3.0, 40.0


def _estimated_flight(unallocated: bool = True) -> LogView:
    """The estimator run by hand on a made-up flight at 100 Hz, every local position and estimate
    logged: disarmed, armed on the ground, taken off (land detector) and above 1 m from 3 s, tilted,
    faster than HTE_VXY_THR for 5 s, with unallocated thrust now and then."""
    f = np.float32
    n = int(END_S / DT)
    t = T0 + np.arange(n) * int(DT * 1e6)
    s = np.arange(n) * DT
    rng = np.random.default_rng(6)
    roll = 0.2 * np.sin(0.5 * s)
    q = np.column_stack([np.cos(roll / 2), np.sin(roll / 2), np.zeros(n), np.zeros(n)]).astype(f)
    body_z = -(0.42 + 0.05 * np.sin(0.7 * s)) * (s > ARM_S)
    unalloc_z = np.where((s % 7.0) < 1.0, 0.02, 0.0) if unallocated else np.zeros(n)
    vx = np.where((s > 20) & (s < 25), 12.0, 1.0)
    vz = np.where((s > 10) & (s < 12), 3.0, 0.0)
    height = np.where(s < CLIMB_S, 0.1, 2.0)
    w, x = q[:, 0].astype(float), q[:, 1].astype(float)
    up = -(w * w - x * x) * (body_z.astype(f).astype(float) - unalloc_z.astype(f).astype(float))
    az = (-(ONE_G * up / 0.42 - ONE_G) + rng.normal(0, 0.5, n)).astype(f)
    vx, vz, height = vx.astype(f), vz.astype(f), height.astype(f)
    p = Px4Parameters({"MPC_THR_HOVER": 0.5})
    lo, hi = hover_thrust_bounds(0.5, 0.2)
    mem = np.zeros(MEMORY_SIZE)
    reset_hover_thrust(mem, 0, 0.5, ERR_INIT)
    rows, hover, innov = [], [], []
    for k in range(1, n):
        if s[k] > ARM_S and s[k] > TAKEOFF_S and height[k] > 1.0:
            update_hover_thrust(mem, 0, DT, -float(az[k]), up[k], float(vx[k]), float(vz[k]), NOISE, GATE, VXY_THR,
                                VZ_THR, lo, hi)
            rows.append(k)
            hover.append(mem[M_HOVER])
            innov.append(mem[M_INNOV])
        elif s[k] <= ARM_S:
            reset_hover_thrust(mem, 0, 0.5, ERR_INIT)
    rows = np.array(rows)
    lp = {"timestamp": t, "az": az, "vx": vx, "vy": np.zeros(n, f), "vz": vz, "dist_bottom": height}
    thrust = {"timestamp": t - 300, **{f"xyz[{i}]": v for i, v in enumerate((np.zeros(n, f), np.zeros(n, f),
                                                                               body_z.astype(f)))}}
    att = {"timestamp": t - 500, **{f"q[{i}]": q[:, i] for i in range(4)}}
    cas = {"timestamp": t - 200, **{f"unallocated_thrust[{i}]": v for i, v in enumerate((np.zeros(n, f),
                                                                                         np.zeros(n, f),
                                                                                         unalloc_z.astype(f)))}}
    # published as the local position arrives, timestamp_sample the thrust setpoint's (as PX4 does)
    hte = {"timestamp": t[rows], "timestamp_sample": t[rows] - 300, "hover_thrust": np.array(hover, f),
           "accel_innov": np.array(innov, f), "valid": np.ones(len(rows), bool)}
    status = {"timestamp": T0 + np.array([0, int(ARM_S * 1e6) + 1]), "arming_state": np.array([1, 2])}
    land = {"timestamp": T0 + np.array([0, int(TAKEOFF_S * 1e6)]), "landed": np.array([1, 0])}
    topics = {"vehicle_local_position": [lp], "vehicle_thrust_setpoint": [thrust], "vehicle_attitude": [att],
              "hover_thrust_estimate": [hte], "vehicle_status": [status], "vehicle_land_detected": [land]}
    if unallocated:
        topics["control_allocator_status"] = [cas]
    return LogView("synthetic.ulg", topics, p, (1, 15, 0, 255), T0)


def test_the_stage_replays_a_flight_the_estimator_flew():
    stage = hover_thrust_stage(_estimated_flight())
    assert sorted(stage.channels) == ["accel_innov", "hover_thrust"]
    n = int((END_S - CLIMB_S) / DT) - 1
    for name, c in stage.channels.items():
        assert c.samples >= n - 1 and c.nrmse < 1e-5 and c.correlation > 0.99999, name
    assert "1 in 1 of those it ran on (published every 10 ms)" in stage.note
    assert "not logged" not in stage.note
    assert stage.matched == pytest.approx((END_S - CLIMB_S) / (END_S - TAKEOFF_S), abs=0.01)


def test_unallocated_thrust_counts_and_is_taken_as_zero_where_not_logged():
    log = _estimated_flight()
    del log.topics["control_allocator_status"]
    stage = hover_thrust_stage(log)
    assert stage.note.endswith("control_allocator_status.unallocated_thrust not logged (taken as 0)")
    assert stage.channels["accel_innov"].nrmse > 1e-3  # the unallocated thrust was not negligible
    flown = hover_thrust_stage(_estimated_flight(unallocated=False))
    assert flown.channels["hover_thrust"].nrmse < 1e-5


def test_a_log_without_the_estimate_says_so():
    log = _estimated_flight()
    del log.topics["hover_thrust_estimate"]
    stage = hover_thrust_stage(log)
    assert stage.note == "inputs not logged: hover_thrust_estimate" and not stage.channels


# NRMSE, RMSE per channel over the logged estimates; the estimator ran on every local position
# (every 8-9 ms), the logs keep one in 11-12
PINNED = {
    "battery_brownout.ulg": {"hover_thrust": (4.20677, 0.0391459), "accel_innov": (0.907522, 4.69308)},
    "quadrotor_local.ulg": {"hover_thrust": (0.975792, 0.00387379), "accel_innov": (0.504337, 0.531932)},
    "sample_px4_events.ulg": {"hover_thrust": (0.0721967, 0.000387276), "accel_innov": (0.0265088, 0.0597731)},
}


@pytest.mark.parametrize("name", sorted(PINNED))
def test_stage_figures_on_real_logs(real_logs, name):
    stage = hover_thrust_stage(log_view(real_logs / "ulog" / name))
    assert sorted(stage.channels) == ["accel_innov", "hover_thrust"]
    for channel, (nrmse, rmse) in PINNED[name].items():
        assert stage.channels[channel].nrmse == pytest.approx(nrmse, rel=1e-4), channel
        assert stage.channels[channel].rmse == pytest.approx(rmse, rel=1e-4), channel
    if name == "sample_px4_events.ulg":  # SITL: the goal is met where vibration does not swamp az
        assert all(c.nrmse <= GOALS["hover_thrust"] for c in stage.channels.values())


def test_older_logs_say_what_is_missing(real_logs):
    stage = hover_thrust_stage(log_view(real_logs / "ulog" / "sample_log_small.ulg"))
    assert stage.note == "inputs not logged: hover_thrust_estimate, vehicle_thrust_setpoint"
