"""Overlapping Allan deviation of a rate series, its confidence intervals, and the noise terms.

For a sensor rate ``y`` (gyro [rad/s], accelerometer [m/s^2]) sampled every ``tau0`` seconds, the
overlapping Allan variance at ``tau = m tau0`` is (IEEE Std 952, NIST SP 1065 eq. 13)::

    avar(tau) = 1 / (2 tau^2 (N - 2m)) sum_i (x[i + 2m] - 2 x[i + m] + x[i])^2

with ``x`` the integrated signal (N = n + 1 points). White rate noise of density ``Nw`` gives
``avar = Nw^2 / tau``; a rate random walk of ``K`` gives ``avar = K^2 tau / 3``; the bias
instability is the minimum deviation over 0.664 (its flicker floor). Confidence intervals come
from the chi-squared distribution with the estimator's equivalent degrees of freedom (NIST SP
1065 Table 5, white and random-walk frequency noise), for the noise type that dominates at each tau.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import optimize, stats

BIAS_INSTABILITY_FACTOR = 0.664
"""Allan deviation floor of flicker rate noise over its bias instability, sqrt(2 ln 2 / pi)."""

REST_FACTOR = 10.0
"""A rest must last this many times the tau of the deviation's minimum for its bias instability."""

LEVEL = 0.95
"""Confidence level of every interval."""


@dataclass(frozen=True)
class AllanDeviation:
    """An overlapping Allan deviation.

    Attributes
    ----------
    tau : ndarray
        Averaging times [s].
    m : ndarray
        Averaging factors (tau over the sample interval).
    adev : ndarray
        Deviation at each tau [signal unit].
    edf : ndarray
        Equivalent chi-squared degrees of freedom at each tau.
    low, high : ndarray
        The deviation's 95 % interval at each tau.
    duration : float
        Length of the series [s].
    """

    tau: np.ndarray
    m: np.ndarray
    adev: np.ndarray
    edf: np.ndarray
    low: np.ndarray
    high: np.ndarray
    duration: float


@dataclass(frozen=True)
class NoiseTerms:
    """White noise density and rate random walk fitted to an Allan deviation, with 95 % intervals.

    Attributes
    ----------
    density, density_ci : float, (float, float)
        White noise density [unit/sqrt(Hz)], e.g. rad/s/sqrt(Hz).
    walk, walk_ci : float, (float, float)
        Rate random walk [unit/s/sqrt(Hz)], e.g. rad/s^2/sqrt(Hz).
    bias_instability : float or None
        Minimum deviation / 0.664 [unit]; None where the series is shorter than 10x its tau.
    tau_min : float
        Tau of the deviation's minimum [s].
    """

    density: float
    density_ci: tuple[float, float]
    walk: float
    walk_ci: tuple[float, float]
    bias_instability: float | None
    tau_min: float


def octave_factors(n: int, per_octave: int = 4) -> np.ndarray:
    """Averaging factors m from 1 to n // 4, ``per_octave`` per octave, distinct integers."""
    top = max(n // 4, 1)
    m = np.unique(np.round(2.0 ** np.arange(0.0, np.log2(top) + 1e-9, 1.0 / per_octave)).astype(int))
    return m[m <= top]


def edf_overlapping(n_points: int, m: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """Equivalent degrees of freedom of the overlapping Allan variance (NIST SP 1065, Table 5).

    Parameters
    ----------
    n_points : int
        Phase (integrated) points N.
    m : ndarray
        Averaging factors.
    alpha : ndarray
        Dominant noise at each m: 0 white rate noise, -2 rate random walk.
    """
    n = float(n_points)
    m = np.asarray(m, dtype=float)
    white = (3.0 * (n - 1) / (2.0 * m) - 2.0 * (n - 2) / n) * 4.0 * m * m / (4.0 * m * m + 5.0)
    walk = (n - 2) / (m * (n - 3) ** 2) * ((n - 1) ** 2 - 3.0 * m * (n - 1) + 4.0 * m * m)
    return np.maximum(np.where(np.asarray(alpha) == 0, white, walk), 1.0)


def chi2_interval(variance: np.ndarray, edf: np.ndarray, level: float = LEVEL) -> tuple[np.ndarray, np.ndarray]:
    """The ``level`` interval of a variance estimated with ``edf`` degrees of freedom."""
    a = (1.0 - level) / 2.0
    return variance * edf / stats.chi2.ppf(1.0 - a, edf), variance * edf / stats.chi2.ppf(a, edf)


def _avar(y: np.ndarray, tau0: float, m: np.ndarray) -> np.ndarray:
    x = np.concatenate([[0.0], np.cumsum(y - y.mean())]) * tau0
    out = np.empty(len(m))
    for i, k in enumerate(m):
        d = x[2 * k:] - 2.0 * x[k:-k] + x[:-2 * k]
        out[i] = np.mean(d * d) / (2.0 * (k * tau0) ** 2)
    return out


def _fit(tau: np.ndarray, avar: np.ndarray, edf: np.ndarray) -> np.ndarray:
    """Nonnegative least squares of avar = a / tau + b tau / 3, iteratively weighted by the fitted
    model's standard error (weights from the observed values would favour the low ones)."""
    sd = avar * np.sqrt(2.0 / edf)
    for _ in range(4):
        design = np.column_stack([1.0 / tau, tau / 3.0]) / sd[:, None]
        scale = design.max(axis=0)
        coef = optimize.nnls(design / scale, avar / sd)[0] / scale
        model = coef[0] / tau + coef[1] * tau / 3.0
        sd = np.maximum(model, 1e-300) * np.sqrt(2.0 / edf)
    return coef


def allan_deviation(y: np.ndarray, tau0: float, per_octave: int = 1) -> AllanDeviation:
    """Overlapping Allan deviation of the rate series ``y`` sampled every ``tau0`` [s].

    The degrees of freedom at each tau are those of the noise (white or random walk) that a
    first fit of both terms says dominates there.
    """
    y = np.asarray(y, dtype=float)
    if len(y) < 16 or not np.all(np.isfinite(y)):
        raise ValueError("an Allan deviation needs at least 16 finite samples")
    m = octave_factors(len(y), per_octave)
    tau = m * tau0
    avar = _avar(y, tau0, m)
    edf = edf_overlapping(len(y) + 1, m, np.zeros(len(m)))
    for _ in range(2):
        a, b = _fit(tau, avar, edf)
        edf = edf_overlapping(len(y) + 1, m, np.where(a / tau >= b * tau / 3.0, 0, -2))
    low, high = chi2_interval(avar, edf)
    return AllanDeviation(tau=tau, m=m, adev=np.sqrt(avar), edf=edf, low=np.sqrt(low), high=np.sqrt(high),
                          duration=len(y) * tau0)


def noise_terms(dev: AllanDeviation, samples: int = 100, seed: int = 0) -> NoiseTerms:
    """White noise density and random walk of ``dev``, their 95 % intervals, the bias instability.

    The coefficient intervals are a parametric bootstrap: ``samples`` series of the fitted white
    noise and random walk, of the same length and rate, each through the same estimator and fit.
    The long-tau points of one series share its few slow excursions, so the per-tau degrees of
    freedom, which treat the taus as independent, would give intervals several times too narrow.
    """
    a, b = _fit(dev.tau, dev.adev ** 2, dev.edf)
    tau0 = float(dev.tau[0] / dev.m[0])
    n = int(round(dev.duration / tau0))
    rng = np.random.default_rng(seed)
    draws = []
    for _ in range(samples):
        y = np.sqrt(a / tau0) * rng.standard_normal(n) + np.cumsum(np.sqrt(b * tau0) * rng.standard_normal(n))
        draws.append(_fit(dev.tau, _avar(y, tau0, dev.m), dev.edf))
    lo, hi = np.quantile(np.sqrt(np.array(draws)), [(1 - LEVEL) / 2, (1 + LEVEL) / 2], axis=0)
    # basic bootstrap: the estimate's error distribution reflected about the estimate
    est = np.sqrt([a, b])
    lo, hi = np.maximum(2 * est - hi, 0.0), 2 * est - lo
    i = int(np.argmin(dev.adev))
    tau_min = float(dev.tau[i])
    unresolved = i == len(dev.tau) - 1 or dev.duration < REST_FACTOR * tau_min
    return NoiseTerms(density=float(np.sqrt(a)), density_ci=(float(lo[0]), float(hi[0])),
                      walk=float(np.sqrt(b)), walk_ci=(float(lo[1]), float(hi[1])),
                      bias_instability=None if unresolved else float(dev.adev[i] / BIAS_INSTABILITY_FACTOR),
                      tau_min=tau_min)
