"""Sensor and estimator errors: what the controller sees is the true state plus these.

GPS position: white jitter drawn at the GPS rate and held, plus a slow first-order
Gauss-Markov bias (the paper's 0.6-0.9 m accuracy), smoothed by a first-order estimator.
Barometer altitude: coloured noise (first-order Gauss-Markov, ``baro_tau``) plus a slow bias. Velocity,
attitude and rate estimates get white noise.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

from flightlab.errors import ConfigError


@dataclass(frozen=True)
class NoiseSpec:
    """Estimator error model.

    Attributes
    ----------
    name : str
    gps_rate_hz : float
        GPS update rate [Hz].
    gps_jitter : float
        Horizontal white position noise per GPS sample, 1 sigma [m].
    gps_bias : float
        Horizontal slow bias, 1 sigma [m].
    bias_tau : float
        Correlation time of the biases [s].
    baro_noise, baro_bias : float
        Altitude noise and slow bias, 1 sigma [m].
    baro_tau : float
        Correlation time of the altitude noise [s].
    velocity_noise : float
        Velocity white noise [m/s].
    attitude_noise : float
        Roll, pitch, yaw white noise [rad].
    rate_noise : float
        Body-rate white noise [rad/s].
    smoothing_tau : float
        Time constant of the estimator's smoothing of position and altitude errors [s].
    """

    name: str
    gps_rate_hz: float = 10.0
    gps_jitter: float = 0.0
    gps_bias: float = 0.0
    bias_tau: float = 60.0
    baro_noise: float = 0.0
    baro_bias: float = 0.0
    baro_tau: float = 0.5
    velocity_noise: float = 0.0
    attitude_noise: float = 0.0
    rate_noise: float = 0.0
    smoothing_tau: float = 0.15


NOISE_PRESETS = {
    "none": NoiseSpec("none"),
    "paper": NoiseSpec("paper", gps_rate_hz=10.0, gps_jitter=0.18, gps_bias=0.7, bias_tau=60.0,
                       baro_noise=0.1, baro_bias=0.1, velocity_noise=0.05,
                       attitude_noise=np.radians(0.2), rate_noise=0.01),
}
"""Sensor conditions by name: ``paper`` is a u-blox NEO-M8N GPS and an MS5611 barometer."""


def noise_preset(name: str) -> NoiseSpec:
    """A noise preset by name (``none``, ``paper``)."""
    try:
        return NOISE_PRESETS[name]
    except KeyError:
        raise ConfigError(None, f"unknown noise {name!r} (choose from {', '.join(NOISE_PRESETS)})") from None


def _gauss_markov(n: int, dt: float, sigma: float, tau: float, rng) -> np.ndarray:
    phi = np.exp(-dt / tau)
    drive = sigma * np.sqrt(1 - phi * phi) * rng.standard_normal(n)
    drive[0] = sigma * rng.standard_normal()
    return signal.lfilter([1.0], [1.0, -phi], drive)


def _smooth(x: np.ndarray, dt: float, tau: float) -> np.ndarray:
    if tau <= 0:
        return x
    a = dt / (tau + dt)
    return signal.lfilter([a], [1.0, a - 1.0], x, zi=[x[0] * (1 - a)])[0]


def estimate_errors(spec: NoiseSpec, n: int, dt: float, rng: np.random.Generator) -> np.ndarray:
    """Errors (n, 12) added to the paper-frame state ``x y z vx vy vz roll pitch yaw p q r``.

    Parameters
    ----------
    spec : NoiseSpec
    n : int
        Number of control steps.
    dt : float
        Control period [s].
    rng : Generator
    """
    err = np.zeros((n, 12))
    hold = max(int(round(1.0 / (spec.gps_rate_hz * dt))), 1)
    for axis in (0, 1):
        jitter = np.repeat(spec.gps_jitter * rng.standard_normal(n // hold + 1), hold)[:n]
        bias = _gauss_markov(n, dt, spec.gps_bias, spec.bias_tau, rng) if spec.gps_bias else 0.0
        err[:, axis] = _smooth(jitter + bias, dt, spec.smoothing_tau)
    baro = _gauss_markov(n, dt, spec.baro_noise, spec.baro_tau, rng) if spec.baro_noise else 0.0
    baro_bias = _gauss_markov(n, dt, spec.baro_bias, spec.bias_tau, rng) if spec.baro_bias else 0.0
    err[:, 2] = baro + baro_bias
    err[:, 3:6] = spec.velocity_noise * rng.standard_normal((n, 3))
    err[:, 6:9] = spec.attitude_noise * rng.standard_normal((n, 3))
    err[:, 9:12] = spec.rate_noise * rng.standard_normal((n, 3))
    return err
