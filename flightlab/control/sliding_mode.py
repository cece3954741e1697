"""Terminal sliding-mode altitude control (Propositions 2 and 3).

Sliding surface (eq. 9, regularised): ``S = xi2 + R xi1 (|xi1| + eps)^(-gamma)`` with
xi1 = z - z_r [m], xi2 = z' - z_r' [m/s] and gamma = p/q (the paper: p = 1, q = 3). On S = 0
with eps = 0, xi1 reaches 0 in ``|xi1(t_r)|^gamma / (gamma R)`` (eq. 10: ``(3/R)|xi1|^(1/3)``).

Two forms of the thrust law:

- ``paper`` (eq. 18): ``u = -(m / cc) [S_dot_terms + rho sw(S)]``, no gravity term, so
  rho must exceed g plus the disturbance and the thrust swings by about rho m.
- ``feedforward``: ``u = (m / cc) [g + z_r'' - S_dot_terms - rho sw(S)]``: the same
  finite-time structure with rho covering only the disturbance.

Here cc = max(cos(theta) cos(phi), cc_min) and sw is sign(S), or S/Phi clipped to [-1, 1]
inside a boundary layer Phi > 0. ``S_dot_terms`` is the exact time derivative of the
surface's second term, ``R xi2 (|xi1|+eps)^(-gamma-1) ((1-gamma)|xi1| + eps)``, which reduces
to the paper's ``(2/3) R xi2 |xi1|^(-1/3)`` for eps = 0, gamma = 1/3.
"""
from __future__ import annotations

import math

from flightlab.control._jit import jit


@jit
def surface(xi1, xi2, big_r, gamma, eps):
    """Sliding variable S and the rate term of its derivative.

    Returns
    -------
    s : float
        ``xi2 + R xi1 (|xi1| + eps)^(-gamma)`` [m/s].
    rate_term : float
        ``d/dt [R xi1 (|xi1| + eps)^(-gamma)]`` [m/s^2]; 0 at xi1 = eps = 0 (the paper's
        xi1 = 0 branch).
    """
    a = abs(xi1) + eps
    if a == 0.0:
        return xi2, 0.0
    pw = a ** (-gamma)
    return xi2 + big_r * xi1 * pw, big_r * xi2 * pw / a * ((1.0 - gamma) * abs(xi1) + eps)


@jit
def switching(s, boundary):
    """sign(S), or S / Phi clipped to [-1, 1] for a boundary layer Phi > 0."""
    if boundary > 0.0:
        return min(max(s / boundary, -1.0), 1.0)
    if s > 0.0:
        return 1.0
    if s < 0.0:
        return -1.0
    return 0.0


@jit
def smc_acceleration(xi1, xi2, big_r, gamma, rho, eps, boundary):
    """Commanded acceleration that drives the double integrator xi1'' = a + f to S = 0.

    ``a = -rate_term - rho sw(S)``: with |f| <= delta < rho, S reaches 0 within
    ``|S(0)| / (rho - delta)`` (eq. 12).
    """
    s, rate = surface(xi1, xi2, big_r, gamma, eps)
    return -rate - rho * switching(s, boundary)


@jit
def smc_thrust(xi1, xi2, z_acc_ref, roll, pitch, mass, gravity, big_r, gamma, rho, eps, boundary,
               cc_min, feedforward, u_min, u_max):
    """Collective thrust [N] of the terminal SMC, clipped to [u_min, u_max].

    Parameters
    ----------
    xi1, xi2 : float
        Altitude error [m] and vertical-velocity error [m/s].
    z_acc_ref : float
        Reference vertical acceleration [m/s^2] (feed-forward form only).
    roll, pitch : float
        Attitude [rad].
    mass, gravity : float
        [kg], [m/s^2].
    big_r, gamma, rho, eps, boundary, cc_min : float
        Surface gain R [m^gamma/s], exponent gamma = p/q, switching gain rho [m/s^2], regularisation eps [m],
        boundary layer Phi [m/s] (0: sign), floor of cos(theta)cos(phi).
    feedforward : bool
        True for the gravity feed-forward form, False for the paper's eq. (18).
    u_min, u_max : float
        Thrust limits [N].
    """
    cc = max(math.cos(pitch) * math.cos(roll), cc_min)
    a = smc_acceleration(xi1, xi2, big_r, gamma, rho, eps, boundary)
    if feedforward:
        u = mass / cc * (gravity + z_acc_ref + a)
    else:
        u = mass / cc * a
    return min(max(u, u_min), u_max)
