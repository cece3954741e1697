"""Linear filters of the simulator's random inputs: sampled transfer functions and their recursion.

The wind and sensor-error models are low-order filters driven by white noise. They need two
operations: the zero-order-hold discretisation of a continuous transfer function, and the
recursion of a discrete one over a noise sequence (direct form II transposed, the arithmetic
of ``scipy.signal.lfilter``). Both are here so that a simulation does not import
``scipy.signal``, whose import costs more than a flight.
"""
from __future__ import annotations

import numpy as np

from flightlab.jit import jit


def zoh_transfer(num, den, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Discretise ``num(s) / den(s)`` with a zero-order hold on the input.

    The transfer function is written in controllable canonical form (A, B, C, D); the hold
    gives ``[[Ad, Bd], [0, I]] = expm(dt [[A, B], [0, 0]])`` and the sampled transfer
    function has denominator ``det(zI - Ad)`` and numerator ``det(zI - Ad + Bd C) + (D - 1)
    det(zI - Ad)``.

    Parameters
    ----------
    num, den : sequence of float
        Polynomial coefficients in s, highest power first (proper: ``len(num) <= len(den)``).
    dt : float
        Sample period [s].

    Returns
    -------
    b, a : ndarray
        Numerator and denominator in z, highest power first, ``a[0] = 1``, both of the
        denominator's length.
    """
    from scipy.linalg import expm

    den = np.asarray(den, dtype=np.float64)
    num = np.asarray(num, dtype=np.float64)
    order = len(den) - 1
    num = np.concatenate([np.zeros(len(den) - len(num)), num]) / den[0]
    den = den / den[0]
    d = num[0]
    c = num[1:] - d * den[1:]
    block = np.zeros((order + 1, order + 1))
    block[0, :order] = -den[1:]
    block[1:order, :order - 1] = np.eye(order - 1)
    block[0, order] = 1.0
    hold = expm(dt * block)
    ad, bd = hold[:order, :order], hold[:order, order:]
    a = np.poly(ad)
    b = np.poly(ad - bd @ c[None, :]) + (d - 1.0) * a
    return b, a


@jit
def lfilter(b, a, x, zi):  # pragma: no cover - compiled
    """Filter ``x`` by ``b(z) / a(z)`` from the delay state ``zi`` (direct form II transposed).

    Parameters
    ----------
    b, a : ndarray of float64
        Numerator and denominator, highest power first, of equal length N + 1 (pad the
        shorter with zeros); ``a[0] != 0``.
    x : ndarray of float64
        Input samples.
    zi : ndarray of float64
        Initial delay state, N values (zeros: the filter at rest).

    Returns
    -------
    y : ndarray of float64
        Output samples.
    zf : ndarray of float64
        Final delay state.
    """
    b = b / a[0]
    a = a / a[0]
    order = len(a) - 1
    z = zi.copy()
    y = np.empty(len(x))
    for k in range(len(x)):
        xk = x[k]
        yk = z[0] + b[0] * xk
        for i in range(order - 1):
            z[i] = z[i + 1] + xk * b[i + 1] - yk * a[i + 1]
        z[order - 1] = xk * b[order] - yk * a[order]
        y[k] = yk
    return y, z
