"""The backstepping chain: closed form vs a symbolic derivation, Lyapunov decrease, stability."""
from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from flightlab.control.backstepping import chain_law, lyapunov_weights, yaw_law
from flightlab.control.gains import load_gains
from flightlab.vehicle import GRAVITY

TUNED = load_gains("tuned").backstepping
PAPER = load_gains("paper").backstepping


def _symbolic_chain(saturated: bool):
    """tau_a derived symbolically from the recursive definitions (NOTES section 3)."""
    e1, e2, z, w, b, d = sp.symbols("e1 e2 zeta omega b d", real=True)
    a1, k1, b1, k2, b2, k3, b3, lvl = sp.symbols("alpha1 k1 beta1 k2 beta2 k3 beta3 s", positive=True)
    e2dot = b * sp.sin(z) + d

    def ddt(f):
        return sp.diff(f, e1) * e2 + sp.diff(f, e2) * e2dot + sp.diff(f, z) * w

    kappa1 = e2 + a1 * e1
    raw = (-b1 * e1 - a1 * e2 - k1 * kappa1 - d) / b
    phi1 = lvl * sp.tanh(raw / lvl) if saturated else raw
    kappa2 = sp.sin(z) - phi1
    phi3 = (ddt(phi1) - k2 * kappa2 - b2 * b * kappa1) / sp.cos(z)
    kappa3 = w - phi3
    tau = ddt(phi3) - k3 * kappa3 - b3 * kappa2 * sp.cos(z)
    args = (e1, e2, z, w, b, d, a1, k1, b1, k2, b2, k3, b3, lvl)
    return sp.lambdify(args, tau, "math"), (args, kappa1, kappa2, kappa3, tau)


@pytest.mark.parametrize("saturated", [False, True])
def test_closed_form_matches_symbolic_derivation(saturated):
    tau_fn, _ = _symbolic_chain(saturated)
    rng = np.random.default_rng(1)
    for _ in range(200):
        e1, e2 = rng.uniform(-5, 5, 2)
        z, w = rng.uniform(-0.8, 0.8), rng.uniform(-3, 3)
        b = rng.choice([-1, 1]) * rng.uniform(3, 15)
        d = rng.uniform(-2, 2)
        gains = rng.uniform(0.1, 30, 7)
        level = 0.57 if saturated else 0.0
        ours = chain_law(e1, e2, z, w, b, d, *gains, level)[0]
        ref = tau_fn(e1, e2, z, w, b, d, *gains, level if saturated else 1.0)
        assert ours == pytest.approx(ref, rel=1e-9, abs=1e-9)


def test_lyapunov_identity_symbolic():
    """V' = -alpha1 e1^2 - c1 k1 kappa1^2 - c2 k2 kappa2^2 - k3 kappa3^2 with consistent betas."""
    _, (args, kappa1, kappa2, kappa3, tau) = _symbolic_chain(False)
    e1, e2, z, w, b, d, a1, k1, b1, k2, b2, k3, b3, _ = args
    c1, c2 = sp.symbols("c1 c2", positive=True)
    sub = {b1: 1 / c1, b2: c1 / c2, b3: c2}
    v = e1**2 / 2 + c1 * kappa1**2 / 2 + c2 * kappa2**2 / 2 + kappa3**2 / 2
    e2dot = b * sp.sin(z) + d
    vdot = sp.diff(v, e1) * e2 + sp.diff(v, e2) * e2dot + sp.diff(v, z) * w + sp.diff(v, w) * tau
    predicted = -a1 * e1**2 - c1 * k1 * kappa1**2 - c2 * k2 * kappa2**2 - k3 * kappa3**2
    residual = sp.lambdify((e1, e2, z, w, b, d, a1, k1, k2, k3, c1, c2), (vdot - predicted).subs(sub), "math")
    scale = sp.lambdify((e1, e2, z, w, b, d, a1, k1, k2, k3, c1, c2), predicted.subs(sub), "math")
    rng = np.random.default_rng(2)
    for _ in range(100):
        point = (*rng.uniform(-2, 2, 2), rng.uniform(-0.7, 0.7), rng.uniform(-2, 2),
                 rng.choice([-1, 1]) * rng.uniform(5, 12), rng.uniform(-1, 1), *rng.uniform(0.2, 20, 6))
        assert abs(residual(*point)) <= 1e-9 * max(1.0, abs(scale(*point)))


def _simulate_chain(chain, b, x0, dt=1e-3, steps=8000):
    """RK4 closed loop of e1' = e2, e2' = b sin(zeta), zeta'' = tau_a; returns states and V, V'."""
    beta = lyapunov_weights(chain.alpha2, chain.alpha3, "consistent")
    gains = (chain.alpha1, chain.k1, beta[0], chain.k2, beta[1], chain.k3, beta[2])

    def f(x):
        tau = chain_law(x[0], x[1], x[2], x[3], b, 0.0, *gains, 0.0)[0]
        return np.array([x[1], b * np.sin(x[2]), x[3], tau])

    def lyap(x):
        _, k1_, k2_, k3_ = chain_law(x[0], x[1], x[2], x[3], b, 0.0, *gains, 0.0)
        v = x[0] ** 2 / 2 + chain.alpha2 * k1_**2 / 2 + chain.alpha3 * k2_**2 / 2 + k3_**2 / 2
        vdot = (-chain.alpha1 * x[0] ** 2 - chain.alpha2 * chain.k1 * k1_**2
                - chain.alpha3 * chain.k2 * k2_**2 - chain.k3 * k3_**2)
        return v, vdot

    x = np.array(x0, dtype=float)
    vs, vdots = [], []
    for _ in range(steps):
        v, vd = lyap(x)
        vs.append(v)
        vdots.append(vd)
        k1 = f(x)
        k2 = f(x + dt / 2 * k1)
        k3 = f(x + dt / 2 * k2)
        k4 = f(x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return np.array(vs), np.array(vdots), x


@pytest.mark.parametrize("axis, b", [("x", -GRAVITY), ("y", GRAVITY)])
def test_lyapunov_decreases_along_closed_loop(axis, b):
    chain = getattr(TUNED, axis)
    v, vdot, final = _simulate_chain(chain, b, [1.5, -0.4, 0.05, 0.2])
    assert np.all(np.diff(v) < 0), "V must decrease at every step"
    # V' measured along the trajectory equals the predicted identity
    measured = np.gradient(v, 1e-3)[5:-5]
    assert np.max(np.abs(measured - vdot[5:-5])) < 5e-4 * np.max(np.abs(vdot))  # O(dt^2) differencing
    assert v[-1] < 1e-3 * v[0]


def test_yaw_lyapunov_decreases():
    a, k = TUNED.yaw_alpha, TUNED.yaw_k
    e3, e4, dt = 0.8, -0.3, 1e-3
    vs = []
    for _ in range(5000):
        kappa = e4 + a * e3
        vs.append(e3**2 / 2 + kappa**2 / 2)
        acc = yaw_law(e3, e4, 0.0, a, k)
        e3, e4 = e3 + dt * e4 + dt**2 / 2 * acc, e4 + dt * acc
    assert np.all(np.diff(vs) < 0) and vs[-1] < 1e-6


def _hover_poles(gains, convention, axis):
    chain = getattr(gains, axis)
    beta = lyapunov_weights(chain.alpha2, chain.alpha3, convention)
    b = -GRAVITY if axis == "x" else GRAVITY
    args = (chain.alpha1, chain.k1, beta[0], chain.k2, beta[1], chain.k3, beta[2], 0.0)

    def f(x):
        return np.array([x[1], b * np.sin(x[2]), x[3], chain_law(*x, b, 0.0, *args)[0]])

    jac = np.column_stack([(f(h) - f(-h)) / 2e-6 for h in np.eye(4) * 1e-6])
    return np.sort_complex(np.linalg.eigvals(jac)), jac


def test_tuned_set_has_the_designed_hover_poles():
    for axis in "xy":
        poles, _ = _hover_poles(TUNED, "consistent", axis)
        np.testing.assert_allclose(np.sort(poles.real), [-25.04, -6.00, -1.58, -1.21], atol=0.01)
        assert np.all(np.abs(poles.imag) < 1e-6)


def test_paper_table1_is_marginal_as_recorded():
    px, _ = _hover_poles(PAPER, "paper", "x")
    py, _ = _hover_poles(PAPER, "paper", "y")
    slow_x = px[np.argmax(px.real)]
    slow_y = py[np.argmax(py.real)]
    assert abs(slow_x.real + 0.231) < 0.002 and abs(abs(slow_x.imag) - 4.489) < 0.002
    assert abs(slow_y.real + 0.058) < 0.002 and abs(abs(slow_y.imag) - 4.312) < 0.002


def _discrete_spectral_radius(jac, delay_steps, dt=0.01):
    """Sampled-data loop: plant ZOH at dt, controller output applied delay_steps later."""
    from scipy.linalg import expm

    a_open = jac.copy()
    gain = jac[3].copy()  # tau_a = gain @ x (linearised)
    a_open[3] = 0.0
    n = 4
    big = np.zeros((n + 1, n + 1))
    big[:n, :n] = a_open * dt
    big[3, n] = dt
    phi = expm(big)
    ad, bd = phi[:n, :n], phi[:n, n]
    size = n + delay_steps
    closed = np.zeros((size, size))
    closed[:n, :n] = ad
    if delay_steps == 0:
        closed[:n, :n] += np.outer(bd, gain)
    else:
        closed[:n, size - 1] = bd
        closed[n, :n] = gain
        for i in range(1, delay_steps):
            closed[n + i, n + i - 1] = 1.0
    return np.max(np.abs(np.linalg.eigvals(closed)))


def test_tuned_set_stable_at_100hz_with_margin():
    for axis in "xy":
        _, jac = _hover_poles(TUNED, "consistent", axis)
        assert _discrete_spectral_radius(jac, 0) < 0.999
        assert _discrete_spectral_radius(jac, 3) < 0.99  # still stable with 30 ms of whole-loop delay
        assert _discrete_spectral_radius(jac, 4) > 1.0   # the measured limit: 40 ms


def test_paper_set_has_almost_no_delay_margin():
    for axis in "xy":
        _, jac = _hover_poles(PAPER, "paper", axis)
        assert 0.997 < _discrete_spectral_radius(jac, 0) < 1.0  # barely inside the unit circle
        assert _discrete_spectral_radius(jac, 2) < 1.0           # 20 ms of delay: still stable
        assert _discrete_spectral_radius(jac, 3) > 1.0           # 30 ms destabilises it
