"""Physics of the simulator's rigid-body models and the Dryden wind."""
from __future__ import annotations

import numpy as np
import pytest

from flightlab.sim.dynamics import (MODEL_FULL, MODEL_PAPER, derivative_full, initial_state,
                                    physics_parameters, rk4_step)
from flightlab.sim.wind import dryden_low_altitude, turbulence, wind_preset
from flightlab.vehicle import GRAVITY, Vehicle

VEH = Vehicle(drag=0.0, motor_tau=0.0)
ARR = physics_parameters(VEH)


def _fly(model, state, cmd, seconds, dt=1e-3, wind=np.zeros(3), veh=ARR):
    scratch = [np.zeros(17) for _ in range(5)]
    for _ in range(int(round(seconds / dt))):
        rk4_step(model, state, np.asarray(cmd, dtype=float), wind, veh, dt, *scratch)
    return state


@pytest.mark.parametrize("model", [MODEL_FULL, MODEL_PAPER])
def test_hover_equilibrium(model):
    s = _fly(model, initial_state(model, VEH.hover_thrust, (1, 2, 5)), [VEH.hover_thrust] * 4, 5.0)
    np.testing.assert_allclose(s[3:6], 0.0, atol=1e-12)
    assert abs(s[2]) == pytest.approx(5.0, abs=1e-9)


def test_free_fall():
    s = _fly(MODEL_FULL, initial_state(MODEL_FULL, 0.0), [0.0] * 4, 2.0)
    assert s[2] == pytest.approx(0.5 * GRAVITY * 4.0, rel=1e-12)   # NED z grows downwards
    assert s[5] == pytest.approx(2.0 * GRAVITY, rel=1e-12)


def test_pure_yaw_torque_spins_up_at_tau_over_i():
    c = VEH.yaw_per_newton
    cmd = np.array([4.0, 4.0, 2.0, 2.0])  # CCW motors 1, 2 stronger: positive yaw torque
    tau = c * (cmd[0] + cmd[1] - cmd[2] - cmd[3])
    start = initial_state(MODEL_FULL, 0.0)
    start[13:17] = cmd
    s = _fly(MODEL_FULL, start, cmd, 0.5)
    assert s[12] == pytest.approx(tau / VEH.izz * 0.5, rel=1e-9)
    np.testing.assert_allclose(s[10:12], 0.0, atol=1e-12)


def test_energy_balance_without_drag():
    """Kinetic + potential energy change equals the work of thrust and torques."""
    rng = np.random.default_rng(0)
    s = initial_state(MODEL_FULL, VEH.hover_thrust)
    s[10:13] = [0.3, -0.2, 0.5]
    work_done, dt, scratch, ds = 0.0, 1e-4, [np.zeros(17) for _ in range(5)], np.zeros(17)
    inertia = np.array([VEH.ixx, VEH.iyy, VEH.izz])

    def energy(x):
        return 0.5 * VEH.mass * x[3:6] @ x[3:6] - VEH.mass * GRAVITY * x[2] + 0.5 * inertia @ x[10:13] ** 2

    e0 = energy(s)
    for k in range(20000):
        if k % 1000 == 0:
            cmd = VEH.hover_thrust + rng.uniform(-0.3, 0.3, 4)
        derivative_full(s, cmd, np.zeros(3), ARR, ds)
        p0 = VEH.mass * (ds[3:6] - [0, 0, GRAVITY]) @ s[3:6] + (inertia * ds[10:13]) @ s[10:13]
        rk4_step(MODEL_FULL, s, cmd, np.zeros(3), ARR, dt, *scratch)
        derivative_full(s, cmd, np.zeros(3), ARR, ds)
        p1 = VEH.mass * (ds[3:6] - [0, 0, GRAVITY]) @ s[3:6] + (inertia * ds[10:13]) @ s[10:13]
        work_done += 0.5 * dt * (p0 + p1)  # power of thrust and torques (gyroscopic terms do no work)
    assert energy(s) - e0 == pytest.approx(work_done, rel=1e-4, abs=1e-6)


def test_quaternion_stays_normalised():
    s = initial_state(MODEL_FULL, VEH.hover_thrust)
    s[10:13] = [2.0, -3.0, 5.0]
    s = _fly(MODEL_FULL, s, [VEH.hover_thrust + 0.1, VEH.hover_thrust, VEH.hover_thrust, VEH.hover_thrust - 0.1], 10.0)
    assert np.linalg.norm(s[6:10]) == pytest.approx(1.0, abs=1e-14)


def test_drag_opposes_air_relative_velocity():
    veh = physics_parameters(Vehicle(drag=0.1, motor_tau=0.0))
    ds = np.zeros(17)
    s = initial_state(MODEL_FULL, VEH.hover_thrust)
    derivative_full(s, np.full(4, VEH.hover_thrust), np.array([3.0, 0.0, 0.0]), veh, ds)
    assert ds[3] == pytest.approx(0.1 * 9.0 / VEH.mass)  # pushed downwind (North)


def test_dryden_sigma_independent_of_dt():
    spec = wind_preset("moderate", altitude_m=5.0)  # L_u = 36.6 m, L_w = 5 m, V = 3 m/s
    sigma = np.array(spec.sigma)
    stds = []
    for dt, seconds in ((0.001, 4000.0), (0.01, 4000.0)):
        w = turbulence(spec, int(seconds / dt), dt, np.random.default_rng(1))
        stds.append(w.std(axis=0))
        np.testing.assert_allclose(w.std(axis=0), sigma, rtol=0.10)
    np.testing.assert_allclose(stds[0], stds[1], rtol=0.10)


def test_dryden_low_altitude_numbers():
    sigma, length = dryden_low_altitude("light", 5.0)
    assert sigma[2] == pytest.approx(0.1 * 15 * 0.514444)
    assert sigma[0] == pytest.approx(1.498, abs=1e-3)
    assert length[0] == pytest.approx(36.57, abs=0.01) and length[2] == pytest.approx(5.0)
