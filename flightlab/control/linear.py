"""Linearised hover loops of a controller: the poles a reader compares across gain sets.

The x loop (x, x', pitch, pitch') and the z loop (z, z') of the rigid body at hover, closed by
the controller's own kernel (float64, no rounding), linearised by central differences:
``x'' = -g sin(pitch)`` (hover thrust, held by the z loop), ``pitch'' = tau_pitch / I_y``,
``z'' = u/m - g``. Motor lag, the loop delay and the estimator are not included. A law that is
not differentiable at hover (sign(S) without a boundary layer, the nonsingular surface's
``sig(xi2)^(2-r)``) has no linearisation: the central differences then disagree between two
step sizes and its poles are NaN. So are those of a controller with an inner loop (PX4's cascade:
integrators, gyro filters and a rate loop between the periods), which is no static law of the state.
"""
from __future__ import annotations

import numpy as np

from flightlab.control.controllers import Controller, inner_rate
from flightlab.control.gains import GainSet
from flightlab.vehicle import GRAVITY, Vehicle

STEPS = (1e-6, 1e-4)
"""Central-difference steps [m, m/s, rad, rad/s]: the Jacobian must agree between them."""

AGREEMENT = 1e-3
"""Largest difference between the two Jacobians, relative to their size, of a differentiable law."""

ALTITUDE = 5.0
"""Hover altitude of the linearisation [m] (the laws do not depend on it)."""


def _jacobian(f, n: int) -> np.ndarray:
    """Central-difference Jacobian of f at 0, NaN where the law is not differentiable."""
    fine, coarse = (np.column_stack([(f(h) - f(-h)) / (2 * step) for h in np.eye(n) * step]) for step in STEPS)
    if not np.allclose(fine, coarse, rtol=AGREEMENT, atol=AGREEMENT * np.abs(coarse).max()):
        return np.full((n, n), np.nan)
    return fine


def hover_poles(gains: GainSet, vehicle: Vehicle | None = None) -> dict[str, np.ndarray]:
    """Closed-loop poles [1/s] of the x loop (4) and the z loop (2) at hover, sorted."""
    ctrl = Controller(gains, vehicle)
    if inner_rate(ctrl.kernel_id, ctrl.params) > 0.0:
        return {"x": np.full(4, np.nan), "z": np.full(2, np.nan)}
    veh = ctrl.vehicle
    ref = np.array([0.0, 0.0, ALTITUDE, 0, 0, 0, 0, 0, 0, 0, 0, 0])

    def command(state):
        out, mem = np.empty(ctrl.width), ctrl.memory.copy()
        ctrl.kernel(np.asarray(state, dtype=float), ref, ctrl.params, mem, out)
        return out

    def x_loop(v):
        out = command([v[0], 0, ALTITUDE, v[1], 0, 0, 0, v[2], 0, 0, v[3], 0])
        return np.array([v[1], -GRAVITY * np.sin(v[2]), v[3], out[2] / veh.iyy])

    def z_loop(v):
        out = command([0, 0, ALTITUDE + v[0], 0, 0, v[1], 0, 0, 0, 0, 0, 0])
        return np.array([v[1], out[0] / veh.mass - GRAVITY])

    with np.errstate(all="ignore"):
        jx, jz = _jacobian(x_loop, 4), _jacobian(z_loop, 2)
    return {name: np.sort_complex(np.linalg.eigvals(j)) if np.isfinite(j).all() else np.full(len(j), np.nan)
            for name, j in (("x", jx), ("z", jz))}


def describe_poles(poles: np.ndarray) -> str:
    """Poles as text, e.g. ``-1.21, -1.58, -6.00 +- 0.50j``; ``not linearised`` where every pole
    is NaN (a law :func:`hover_poles` does not linearise)."""
    if len(poles) and not np.isfinite(poles).any():
        return "not linearised"
    parts = []
    for p in poles:
        if p.imag < -1e-9:
            continue
        parts.append(f"{p.real:.2f} +- {abs(p.imag):.2f}j" if abs(p.imag) > 1e-9 else f"{p.real:.2f}")
    return ", ".join(parts)
