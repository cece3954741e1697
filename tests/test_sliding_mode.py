"""Terminal SMC: finite-time reaching and convergence within the bounds of eqs. (10), (12)."""
from __future__ import annotations

import numpy as np
import pytest

from flightlab.control.sliding_mode import smc_acceleration, smc_thrust, surface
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
