"""Terminal sliding-mode altitude control (Propositions 2 and 3) and its nonsingular form.

xi1 = z - z_r [m], xi2 = z' - z_r' [m/s], xi1'' = a + f with a the commanded acceleration
and f a disturbance, abs(f) <= delta. gamma = p/q (the paper: p = 1, q = 3).

Two sliding surfaces describe the same manifold ``xi2 = -R sig(xi1)^(1-gamma)``
(``sig(x)^k = sign(x) abs(x)^k``), on which xi1 reaches 0 in ``abs(xi1(t_r))^gamma / (gamma R)``
(eq. 10: ``(3/R) abs(xi1)^(1/3)``):

- ``terminal`` (eq. 9, regularised): ``S = xi2 + R xi1 (abs(xi1) + eps)^(-gamma)`` [m/s], with
  ``a = -rate_term - rho sw(S)``; ``rate_term`` is the exact time derivative of the surface's
  second term, ``R xi2 (abs(xi1)+eps)^(-gamma-1) ((1-gamma) abs(xi1) + eps)``, which reduces to
  the paper's ``(2/3) R xi2 abs(xi1)^(-1/3)`` for eps = 0, gamma = 1/3. With eps = 0 it is
  unbounded as xi1 -> 0 while xi2 != 0: the terminal singularity.
- ``nonsingular`` (Feng, Yu and Man, Automatica 38 (2002) 2159-2167):
  ``S = xi1 + beta^(-1) sig(xi2)^r`` [m] with ``r = 1/(1-gamma)`` (needs 1 < r < 2, i.e.
  gamma < 1/2) and ``beta = R^r``, and ``a = -(beta/r) sig(xi2)^(2-r) - rho sw(S)``. Then
  ``S' = (r/beta) abs(xi2)^(r-1) (f - rho sw(S))``: the same finite-time reaching for
  rho > delta, no negative power anywhere (eps is not used), and xi2 = 0 is not an attractor
  off the surface.

sw is sign(S), or S/Phi clipped to [-1, 1] inside a boundary layer Phi > 0 (in the units
of S). The boundary-layer form is *practical* sliding mode: it is no longer finite-time, and
the error converges only into the ultimate bound of :func:`ultimate_bound`.

Two forms of the thrust law, for either surface:

- ``paper`` (eq. 18): ``u = (m / cc) a``, no gravity term, so rho must exceed g plus the
  disturbance and the thrust swings by about rho m.
- ``feedforward``: ``u = (m / cc) (g + z_r'' + a)``: the same structure with rho covering only
  the disturbance.

Here cc = max(cos(theta) cos(phi), cc_min).
"""
from __future__ import annotations

import math

from flightlab.jit import jit

SURFACES = {"terminal": 0, "nonsingular": 1}
"""Sliding-surface name -> id inside the compiled kernels."""


@jit
def surface(xi1, xi2, big_r, gamma, eps):
    """Terminal sliding variable S and the rate term of its derivative.

    Returns
    -------
    s : float
        ``xi2 + R xi1 (abs(xi1) + eps)^(-gamma)`` [m/s].
    rate_term : float
        ``d/dt [R xi1 (abs(xi1) + eps)^(-gamma)]`` [m/s^2]; 0 at xi1 = eps = 0 (the paper's
        xi1 = 0 branch).
    """
    a = abs(xi1) + eps
    if a == 0.0:
        return xi2, 0.0
    pw = a ** (-gamma)
    return xi2 + big_r * xi1 * pw, big_r * xi2 * pw / a * ((1.0 - gamma) * abs(xi1) + eps)


@jit
def _sig(x, k):
    """sign(x) abs(x)^k."""
    if x == 0.0:
        return 0.0
    return math.copysign(abs(x) ** k, x)


@jit
def nonsingular_surface(xi1, xi2, big_r, gamma):
    """Nonsingular terminal sliding variable and its equivalent acceleration.

    Returns
    -------
    s : float
        ``xi1 + R^(-r) sig(xi2)^r`` [m], r = 1/(1 - gamma).
    equivalent : float
        ``-(R^r / r) sig(xi2)^(2-r)`` [m/s^2]: the acceleration that keeps S constant.
    """
    r = 1.0 / (1.0 - gamma)
    beta = big_r ** r
    return xi1 + _sig(xi2, r) / beta, -beta / r * _sig(xi2, 2.0 - r)


@jit
def sliding_variable(kind, xi1, xi2, big_r, gamma, eps):
    """S of surface ``kind`` (:data:`SURFACES`): [m/s] terminal, [m] nonsingular."""
    if kind == 1:
        return nonsingular_surface(xi1, xi2, big_r, gamma)[0]
    return surface(xi1, xi2, big_r, gamma, eps)[0]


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
def smc_acceleration(xi1, xi2, big_r, gamma, rho, eps, boundary, kind=0):
    """Commanded acceleration that drives the double integrator xi1'' = a + f to S = 0.

    Terminal: ``a = -rate_term - rho sw(S)``: with abs(f) <= delta < rho, S reaches 0 within
    ``abs(S(0)) / (rho - delta)`` (eq. 12). Nonsingular: ``a = equivalent - rho sw(S)``.
    """
    if kind == 1:
        s, equivalent = nonsingular_surface(xi1, xi2, big_r, gamma)
        return equivalent - rho * switching(s, boundary)
    s, rate = surface(xi1, xi2, big_r, gamma, eps)
    return -rate - rho * switching(s, boundary)


@jit
def smc_thrust(xi1, xi2, z_acc_ref, roll, pitch, mass, gravity, big_r, gamma, rho, eps, boundary,
               cc_min, feedforward, u_min, u_max, kind=0):
    """Collective thrust [N] of the sliding-mode altitude law, clipped to [u_min, u_max].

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
        Surface gain R [m^gamma/s], exponent gamma = p/q, switching gain rho [m/s^2], regularisation eps [m]
        (terminal surface only), boundary layer Phi in the units of S (0: sign), floor of cos(theta)cos(phi).
    feedforward : bool
        True for the gravity feed-forward form, False for the paper's eq. (18).
    u_min, u_max : float
        Thrust limits [N].
    kind : int
        Sliding surface (:data:`SURFACES`).
    """
    cc = max(math.cos(pitch) * math.cos(roll), cc_min)
    a = smc_acceleration(xi1, xi2, big_r, gamma, rho, eps, boundary, kind)
    if feedforward:
        u = mass / cc * (gravity + z_acc_ref + a)
    else:
        u = mass / cc * a
    return min(max(u, u_min), u_max)


def ultimate_bound(kind: str, big_r: float, gamma: float, eps: float, rho: float, boundary: float,
                   delta: float) -> tuple[float, float]:
    """Ultimate bounds of the boundary-layer (practical) sliding mode.

    Inside the layer sw(S) = S/Phi, so with abs(f) <= delta < rho the sliding variable
    ends in ``abs(S) <= Phi delta / rho`` (terminal: ``S' = f - (rho/Phi) S``; nonsingular:
    the same times ``(r/beta) abs(xi2)^(r-1) >= 0``, and xi2 = 0 rests only where
    ``rho S / Phi = f``). With S bounded, xi1 ends where the surface's xi1 term equals that
    bound: ``R x (x + eps)^(-gamma) = S_max`` (terminal) or ``x = S_max`` (nonsingular). A
    constant disturbance delta reaches both bounds exactly (the steady state).

    Parameters
    ----------
    kind : str
        ``terminal`` or ``nonsingular``.
    big_r, gamma, eps, rho : float
        As for :func:`smc_acceleration`.
    boundary : float
        Phi > 0 (units of S).
    delta : float
        Disturbance bound [m/s^2], below rho.

    Returns
    -------
    s_max : float
        Bound of abs(S) (units of S).
    xi1_max : float
        Bound of the altitude error abs(xi1) [m].
    """
    if boundary <= 0.0 or not 0.0 <= delta < rho:
        raise ValueError("the ultimate bound needs a boundary layer Phi > 0 and 0 <= delta < rho")
    s_max = boundary * delta / rho
    if kind == "nonsingular":
        return s_max, s_max
    if s_max == 0.0:
        return 0.0, 0.0
    from scipy.optimize import brentq

    def excess(x):
        return big_r * x * (x + eps) ** (-gamma) - s_max

    hi = 1.0
    while excess(hi) < 0.0:
        hi *= 2.0
    return s_max, float(brentq(excess, 0.0, hi, xtol=1e-14, rtol=1e-12))
