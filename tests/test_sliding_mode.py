"""Sliding-mode altitude laws: finite-time reaching and convergence within the bounds of
eqs. (10), (12); the nonsingular surface; the ultimate bound of the boundary-layer form."""
from __future__ import annotations

from importlib import resources

import numpy as np
import pytest

from flightlab.control.gains import load_gains
from flightlab.control.sliding_mode import (sliding_variable, smc_acceleration, smc_thrust, surface,
                                            ultimate_bound)
from flightlab.vehicle import GRAVITY


@pytest.mark.parametrize("xi1_0, xi2_0", [(1.0, 0.0), (-2.0, 0.5), (0.3, -1.0)])
def test_finite_time_on_double_integrator(xi1_0, xi2_0):
    rho, big_r, gamma, delta, dt = 4.0, 2.0, 1.0 / 3.0, 1.5, 1e-5
    xi1, xi2, t = xi1_0, xi2_0, 0.0
    s0 = surface(xi1, xi2, big_r, gamma, 0.0)[0]
    t_reach_bound = abs(s0) / (rho - delta)                  # eq. (12)
    t_reach = None
    while t < 6.0:
        s = surface(xi1, xi2, big_r, gamma, 0.0)[0]
        if t_reach is None and abs(s) < 1e-3:
            t_reach, xi1_at_reach = t, xi1
        disturbance = delta * np.sin(7.0 * t)                # |f| <= delta < rho
        acc = smc_acceleration(xi1, xi2, big_r, gamma, rho, 0.0, 0.0) + disturbance
        xi1, xi2, t = xi1 + dt * xi2 + 0.5 * dt * dt * acc, xi2 + dt * acc, t + dt
        if t_reach is not None and t > t_reach + abs(xi1_at_reach) ** gamma / (gamma * big_r) + 0.05:
            break
    assert t_reach is not None and t_reach <= t_reach_bound + 1e-3
    t_converge_bound = t_reach + 3.0 / big_r * abs(xi1_at_reach) ** (1 / 3)   # eq. (10)
    assert t <= t_converge_bound + 0.05 + 2 * dt
    assert abs(xi1) < 2e-3 and abs(xi2) < 0.05


def test_surface_derivative_is_exact():
    big_r, gamma, eps = 2.0, 1 / 3, 0.05
    for xi1, xi2 in [(0.7, -0.2), (-0.01, 0.4), (0.0, 1.0)]:
        h = 1e-7
        s_plus = surface(xi1 + h * xi2, xi2, big_r, gamma, eps)[0] - xi2
        s_minus = surface(xi1 - h * xi2, xi2, big_r, gamma, eps)[0] - xi2
        rate = surface(xi1, xi2, big_r, gamma, eps)[1]
        assert rate == pytest.approx((s_plus - s_minus) / (2 * h), rel=1e-6, abs=1e-9)


def test_hover_thrust_and_paper_form():
    m = 1.3
    u = smc_thrust(0.0, 0.0, 0.0, 0.0, 0.0, m, GRAVITY, 2.0, 1 / 3, 4.0, 0.05, 0.4, 0.2, True, 0.0, 40.0)
    assert u == pytest.approx(m * GRAVITY)
    # the printed law without gravity feed-forward is bang-bang: rho m below, 0 (clipped) above
    below = smc_thrust(-1.0, 0.0, 0.0, 0.0, 0.0, m, GRAVITY, 34.0, 1 / 3, 18.0, 0.0, 0.0, 0.2, False, 0.0, 40.0)
    above = smc_thrust(1.0, 0.0, 0.0, 0.0, 0.0, m, GRAVITY, 34.0, 1 / 3, 18.0, 0.0, 0.0, 0.2, False, 0.0, 40.0)
    assert below == pytest.approx(18.0 * m) and above == 0.0
    # the xi1 = 0 branch of eq. (18): -rho sign(xi2) m / cc
    assert smc_thrust(0.0, -0.5, 0.0, 0.0, 0.0, m, GRAVITY, 34.0, 1 / 3, 18.0, 0.0, 0.0, 0.2, False,
                      0.0, 40.0) == pytest.approx(18.0 * m)


def _fly_double_integrator(kind, xi1, xi2, disturbance, big_r=2.0, gamma=1 / 3, rho=4.0, eps=0.0,
                           boundary=0.0, dt=1e-5, duration=6.0):
    """Integrate xi1'' = a + f(t) under the sliding-mode law; returns times, xi1, xi2, |a|, S."""
    n = int(duration / dt)
    out = np.empty((n, 5))
    t = 0.0
    for k in range(n):
        acc = smc_acceleration(xi1, xi2, big_r, gamma, rho, eps, boundary, kind)
        out[k] = t, xi1, xi2, abs(acc), sliding_variable(kind, xi1, xi2, big_r, gamma, eps)
        total = acc + disturbance(t)
        xi1, xi2, t = xi1 + dt * xi2 + 0.5 * dt * dt * total, xi2 + dt * total, t + dt
    return out


@pytest.mark.parametrize("xi1_0, xi2_0", [(1.0, 0.0), (-2.0, 0.5), (0.3, -1.0)])
def test_nonsingular_surface_is_finite_time_and_bounded(xi1_0, xi2_0):
    """Feng-Yu-Man surface: reaching within |S(0)| / ((r/beta) min|xi2|^(r-1) (rho - delta)) is
    not a closed form, so check what matters: S reaches 0 and xi1, xi2 reach 0 within the terminal
    bound of eq. (10) after reaching, and the command stays bounded (no negative power)."""
    big_r, gamma, rho, delta = 2.0, 1 / 3, 4.0, 1.5
    run = _fly_double_integrator(1, xi1_0, xi2_0, lambda t: delta * np.sin(7.0 * t), big_r, gamma, rho)
    t, xi1, xi2, acc, s = run.T
    reached = np.nonzero(np.abs(s) < 1e-4)[0][0]
    converge_bound = t[reached] + abs(xi1[reached]) ** gamma / (gamma * big_r)
    done = np.nonzero((np.abs(xi1) < 2e-3) & (np.abs(xi2) < 0.05))[0][0]
    assert t[done] <= converge_bound + 0.05
    assert np.all(np.abs(xi1[done:]) < 2e-3)
    # the largest command: the equivalent term at the largest |xi2| plus rho, never a blow-up
    r = 1 / (1 - gamma)
    assert acc.max() <= big_r**r / r * np.abs(xi2).max() ** (2 - r) + rho + 1e-9


def test_terminal_singularity_and_its_absence():
    """Near xi1 = 0 with xi2 != 0 the terminal law's rate term grows without bound as eps -> 0;
    the nonsingular law's command does not depend on xi1 there at all."""
    xi2 = 0.5
    terminal = [abs(smc_acceleration(x, xi2, 2.0, 1 / 3, 4.0, 0.0, 0.0, 0)) for x in (1e-3, 1e-6, 1e-9)]
    # (2/3) R xi2 |xi1|^(-1/3) + rho: x10 for every factor 1000 closer to xi1 = 0
    np.testing.assert_allclose(terminal, [2 / 3 * 2.0 * xi2 * x ** (-1 / 3) + 4.0 for x in (1e-3, 1e-6, 1e-9)],
                               rtol=1e-9)
    nonsingular = {round(abs(smc_acceleration(x, xi2, 2.0, 1 / 3, 4.0, 0.0, 0.0, 1)), 12)
                   for x in (1e-3, 1e-6, 1e-9)}
    assert len(nonsingular) == 1 and nonsingular.pop() < 10.0


def test_both_surfaces_describe_the_same_manifold():
    big_r, gamma = 2.0, 1 / 3
    for xi1 in (-1.3, -0.02, 0.4, 2.0):
        xi2 = -big_r * np.sign(xi1) * abs(xi1) ** (1 - gamma)       # on the terminal manifold
        assert surface(xi1, xi2, big_r, gamma, 0.0)[0] == pytest.approx(0.0, abs=1e-12)
        assert sliding_variable(1, xi1, xi2, big_r, gamma, 0.0) == pytest.approx(0.0, abs=1e-12)


def test_practical_smc_ultimate_bound_of_the_tuned_set():
    """The tuned set's boundary layer (Phi = 0.4, rho = 4, R = 2, eps = 0.05) under a constant
    1 m/s^2 disturbance: |S| -> Phi delta / rho = 0.1 m/s and xi1 -> 2.07 cm, no longer 0."""
    smc = load_gains("tuned").sliding_mode
    gamma = smc.p / smc.q
    s_max, xi1_max = ultimate_bound("terminal", smc.R, gamma, smc.eps, smc.rho, smc.boundary_layer, 1.0)
    assert s_max == pytest.approx(0.1) and xi1_max == pytest.approx(0.02069, abs=2e-5)
    steady = _fly_double_integrator(0, 0.5, 0.0, lambda t: 1.0, smc.R, gamma, smc.rho, smc.eps,
                                    smc.boundary_layer, dt=1e-4, duration=20.0)
    assert steady[-1, 1] == pytest.approx(xi1_max, rel=1e-3)      # the bound is reached exactly
    assert steady[-1, 4] == pytest.approx(s_max, rel=1e-3)
    wavy = _fly_double_integrator(0, 0.5, 0.0, lambda t: np.sin(3.0 * t), smc.R, gamma, smc.rho, smc.eps,
                                  smc.boundary_layer, dt=1e-4, duration=20.0)
    assert np.abs(wavy[wavy[:, 0] > 10, 1]).max() <= xi1_max


def test_practical_nonsingular_ultimate_bound():
    s_max, xi1_max = ultimate_bound("nonsingular", 2.0, 1 / 3, 0.0, 4.0, 0.05, 1.0)
    assert s_max == xi1_max == pytest.approx(0.0125)
    steady = _fly_double_integrator(1, 0.5, 0.0, lambda t: 1.0, 2.0, 1 / 3, 4.0, 0.0, 0.05, dt=1e-4,
                                    duration=20.0)
    assert steady[-1, 1] == pytest.approx(xi1_max, rel=1e-3)
    with pytest.raises(ValueError, match="boundary layer"):
        ultimate_bound("terminal", 2.0, 1 / 3, 0.05, 4.0, 0.0, 1.0)


def test_nonsingular_option_in_a_gain_file(tmp_path):
    from flightlab.control.controllers import Controller
    from flightlab.errors import ConfigError

    text = (resources.files("flightlab.control") / "presets/tuned.toml").read_text()
    good = tmp_path / "ntsm.toml"
    good.write_text(text.replace('surface = "terminal"', 'surface = "nonsingular"'))
    ctrl = Controller(str(good))
    assert ctrl.gains.sliding_mode.surface == "nonsingular"
    hover = ctrl.step(0.0, [0, 0, 5, 0, 0, 0, 0, 0, 0, 0, 0, 0], [0, 0, 5, 0, 0, 0, 0, 0, 0, 0, 0, 0])
    assert hover.thrust == pytest.approx(1.3 * GRAVITY, rel=1e-6)
    below = ctrl.step(0.0, [0, 0, 4.5, 0, 0, 0, 0, 0, 0, 0, 0, 0], [0, 0, 5, 0, 0, 0, 0, 0, 0, 0, 0, 0])
    assert below.signals["smc_surface"] == pytest.approx(-0.5) and below.thrust > hover.thrust
    bad = tmp_path / "bad.toml"
    bad.write_text(good.read_text().replace("q = 3", "q = 2"))
    with pytest.raises(ConfigError, match="needs p/q < 1/2"):
        Controller(str(bad))
    bad.write_text(good.read_text().replace('"nonsingular"', '"super"'))
    with pytest.raises(ConfigError, match="sliding_mode.surface"):
        Controller(str(bad))
