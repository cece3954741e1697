"""Modified backstepping with a sin() virtual input (Proposition 1, applied recursively).

The x-theta and y-phi subsystems share one chain (docs/paper-errata.md, NOTES section 3):

    e1' = e2,  e2' = b sin(zeta) + d,  zeta'' = tau_a

    kappa1 = e2 + alpha1 e1
    phi1   = sat((w1 - d) / b),   w1 = -beta1 e1 - alpha1 e2 - k1 kappa1
    kappa2 = sin(zeta) - phi1
    phi3   = [phi1' - k2 kappa2 - beta2 b kappa1] / cos(zeta)
    kappa3 = zeta' - phi3
    tau_a  = phi3' - k3 kappa3 - beta3 kappa2 cos(zeta)

With ``beta = (1/c1, c1/c2, c2)`` the Lyapunov function
``V = e1^2/2 + c1 kappa1^2/2 + c2 kappa2^2/2 + kappa3^2/2`` has
``V' = -alpha1 e1^2 - c1 k1 kappa1^2 - c2 k2 kappa2^2 - k3 kappa3^2`` (b and d constant, no
saturation). Time derivatives are taken along the chain with b and d held constant
(the SMC thrust and the reference acceleration vary slowly against the attitude loop).
The closed form below is checked against a sympy derivation in the tests.
"""
from __future__ import annotations

import math

from flightlab.jit import jit


@jit
def saturate(raw, level):
    """Smooth saturation ``level tanh(raw / level)`` and its first two derivatives.

    ``level <= 0`` means no saturation. Returns (value, d/draw, d2/draw2).
    """
    if level <= 0.0:
        return raw, 1.0, 0.0
    th = math.tanh(raw / level)
    sech2 = 1.0 - th * th
    return level * th, sech2, -2.0 * th * sech2 / level


@jit
def chain_law(e1, e2, zeta, omega, b, d, alpha1, k1, beta1, k2, beta2, k3, beta3, sat_level):
    """Angular acceleration command of one backstepping chain.

    Parameters
    ----------
    e1, e2 : float
        Position error [m] and velocity error [m/s] along the chain's axis.
    zeta, omega : float
        The chain's angle [rad] and its rate [rad/s].
    b : float
        Input gain of sin(zeta) in e2' [m/s^2] (x: -u/m, y: u cos(theta)/m).
    d : float
        Drift of e2' [m/s^2] (minus the reference acceleration).
    alpha1, k1, beta1, k2, beta2, k3, beta3 : float
        Gains (see the module docstring).
    sat_level : float
        Saturation of the virtual input sin(zeta) (<= 0: none).

    Returns
    -------
    tau_a : float
        Commanded angular acceleration [rad/s^2].
    kappa1, kappa2, kappa3 : float
        The backstepping errors (for logging and the Lyapunov check).
    """
    s = math.sin(zeta)
    c = math.cos(zeta)
    big_a = beta1 + alpha1 * k1
    big_b = alpha1 + k1
    e2dot = b * s + d
    raw = (-big_a * e1 - big_b * e2 - d) / b
    raw_dot = (-big_a * e2 - big_b * e2dot) / b
    phi1, sat1, sat2 = saturate(raw, sat_level)
    p = sat1 * raw_dot  # phi1'
    dp_de1 = sat2 * (-big_a / b) * raw_dot
    dp_de2 = sat2 * (-big_b / b) * raw_dot + sat1 * (-big_a / b)
    dp_dz = sat1 * (-big_b * c)
    kappa1 = e2 + alpha1 * e1
    kappa2 = s - phi1
    n = p - k2 * kappa2 - beta2 * b * kappa1
    dn_de1 = dp_de1 - k2 * sat1 * big_a / b - beta2 * b * alpha1
    dn_de2 = dp_de2 - k2 * sat1 * big_b / b - beta2 * b
    dn_dz = dp_dz - k2 * c
    phi3 = n / c
    phi3_dot = (dn_de1 * e2 + dn_de2 * e2dot) / c + (dn_dz / c + n * s / (c * c)) * omega
    kappa3 = omega - phi3
    tau_a = phi3_dot - k3 * kappa3 - beta3 * kappa2 * c
    return tau_a, kappa1, kappa2, kappa3


@jit
def yaw_law(e3, e4, yaw_acc_ref, alpha, k):
    """Yaw angular acceleration command (backstepping on a double integrator).

    Parameters
    ----------
    e3, e4 : float
        Yaw error [rad] (wrapped) and yaw-rate error [rad/s].
    yaw_acc_ref : float
        Reference yaw acceleration [rad/s^2].
    alpha, k : float
        Gains alpha_psi, k_psi.

    Returns
    -------
    float
        ``psi_r'' - alpha e4 - e3 - k (e4 + alpha e3)`` [rad/s^2].
    """
    return yaw_acc_ref - alpha * e4 - e3 - k * (e4 + alpha * e3)


def lyapunov_weights(alpha2: float, alpha3: float, convention: str) -> tuple[float, float, float]:
    """(beta1, beta2, beta3) for the chain.

    ``consistent``: (1/alpha2, alpha2/alpha3, alpha3), for which the Lyapunov cross terms
    cancel with the weights c1 = alpha2, c2 = alpha3 of V2, V3. ``paper``: (1, alpha2, alpha3),
    what the printed laws use.
    """
    if convention == "consistent":
        return 1.0 / alpha2, alpha2 / alpha3, alpha3
    if convention == "paper":
        return 1.0, alpha2, alpha3
    raise ValueError(f"unknown Lyapunov weight convention {convention!r}")
