"""Sensors, two ways.

- Onboard sensors (:class:`SensorSpec`, :func:`sensor_series`): IMU, magnetometer heading, GPS
  and barometer errors as series at the control rate, which the simulator adds to the true
  signals and the onboard estimator (:mod:`flightlab.estimator`) fuses.
- Estimate errors (:class:`NoiseSpec`, :func:`estimate_errors`): the earlier model without an
  estimator, where the controller sees the true state plus these errors. GPS position: white
  jitter drawn at the GPS rate and held, plus a slow first-order Gauss-Markov bias, smoothed by a
  first-order lag. Barometer altitude: coloured noise plus a slow bias. Velocity, attitude and
  rate estimates get white noise.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from flightlab.errors import ConfigError
from flightlab.sim.filters import lfilter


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
    return lfilter(np.array([1.0, 0.0]), np.array([1.0, -phi]), drive, np.zeros(1))[0]


def _smooth(x: np.ndarray, dt: float, tau: float) -> np.ndarray:
    if tau <= 0:
        return x
    a = dt / (tau + dt)
    return lfilter(np.array([a, 0.0]), np.array([1.0, a - 1.0]), x, np.array([x[0] * (1 - a)]))[0]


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


@dataclass(frozen=True)
class SensorSpec:
    """The onboard sensors of one flight (defaults: the nominal sensors of docs/simulator.md).

    Attributes
    ----------
    gps_rate_hz : float
        GPS solution rate [Hz] (u-blox M8, GPS only: 10 Hz).
    gps_delay : float
        Age of a GPS sample when it reaches the estimator [s].
    gps_jitter : float
        White horizontal position noise per sample, 1 sigma per axis [m].
    gps_bias : float
        Stationary 1-sigma of the slow horizontal position error (first-order Gauss-Markov) [m].
    gps_bias_tau : float
        Its correlation time [s].
    gps_vel_noise, gps_vel_noise_down : float
        White velocity noise per sample, horizontal and down [m/s].
    gps_jitter_down : float
        White vertical position noise per sample, 1 sigma [m]: in the logged GPS altitude; the
        simulated filters take their height from the barometer and do not read it.
    baro_noise : float
        White barometric height noise per control period [m].
    baro_drift : float
        Drift rate of the barometric height [m/s].
    gyro_density, accel_density : float
        White noise densities [rad/s/sqrt(Hz)], [m/s^2/sqrt(Hz)].
    gyro_bias, accel_bias : tuple of float
        Turn-on biases per body axis [rad/s], [m/s^2].
    gyro_bias_walk, accel_bias_walk : float
        Bias random walks [rad/s^2/sqrt(Hz)], [m/s^3/sqrt(Hz)].
    heading_noise : float
        White magnetometer heading noise per control period [rad].
    """

    gps_rate_hz: float = 10.0
    gps_delay: float = 0.11
    gps_jitter: float = 0.3
    gps_bias: float = 0.7
    gps_bias_tau: float = 120.0
    gps_vel_noise: float = 0.05
    gps_vel_noise_down: float = 0.08
    gps_jitter_down: float = 0.0
    baro_noise: float = 0.1
    baro_drift: float = 0.0
    gyro_density: float = 8.7e-5
    accel_density: float = 3.9e-3
    gyro_bias: tuple[float, float, float] = (0.0, 0.0, 0.0)
    accel_bias: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gyro_bias_walk: float = 3.88e-5
    accel_bias_walk: float = 6.0e-3
    heading_noise: float = 0.02


class SensorSeries(NamedTuple):
    """Sensor errors per control period (length N), for the compiled loop.

    Attributes
    ----------
    gyro, accel : ndarray (N, 3)
        Error of the period-mean gyro rate [rad/s] and specific force [m/s^2] (bias + noise).
    heading : ndarray (N,)
        Heading error [rad].
    gps_pos, gps_vel : ndarray (N, 3)
        Error of a GPS sample taken in that period, NED [m], [m/s].
    baro : ndarray (N,)
        Barometric height error [m] (up).
    gps_period : int
        Control periods between GPS samples.
    gps_delay : int
        Control periods between a GPS sample's time and its arrival.
    """

    gyro: np.ndarray
    accel: np.ndarray
    heading: np.ndarray
    gps_pos: np.ndarray
    gps_vel: np.ndarray
    baro: np.ndarray
    gps_period: int
    gps_delay: int


def _random_walk(start: tuple[float, float, float], walk: float, n: int, dt: float, rng) -> np.ndarray:
    steps = walk * np.sqrt(dt) * rng.standard_normal((n, 3))
    steps[0] = 0.0
    return np.asarray(start) + np.cumsum(steps, axis=0)


def sensor_series(spec: SensorSpec, n: int, dt: float, rngs: dict[str, np.random.Generator]) -> SensorSeries:
    """Draw the sensor errors of ``n`` control periods of ``dt`` [s].

    Parameters
    ----------
    rngs : dict
        One generator per sensor, keys ``imu``, ``mag``, ``gps``, ``baro``: each sensor's series
        depends only on its own stream.

    Notes
    -----
    The mean of white noise of density ``d`` over a period ``dt`` has standard deviation
    ``d / sqrt(dt)``: the series are exact for the period-mean signals the estimator uses.
    """
    imu, gps, baro = rngs["imu"], rngs["gps"], rngs["baro"]
    gyro = _random_walk(spec.gyro_bias, spec.gyro_bias_walk, n, dt, imu)
    gyro += spec.gyro_density / np.sqrt(dt) * imu.standard_normal((n, 3))
    accel = _random_walk(spec.accel_bias, spec.accel_bias_walk, n, dt, imu)
    accel += spec.accel_density / np.sqrt(dt) * imu.standard_normal((n, 3))
    heading = spec.heading_noise * rngs["mag"].standard_normal(n)
    gps_pos = np.zeros((n, 3))
    for axis in (0, 1):
        slow = _gauss_markov(n, dt, spec.gps_bias, spec.gps_bias_tau, gps) if spec.gps_bias else 0.0
        gps_pos[:, axis] = slow + spec.gps_jitter * gps.standard_normal(n)
    gps_vel = gps.standard_normal((n, 3)) * np.array([spec.gps_vel_noise, spec.gps_vel_noise,
                                                      spec.gps_vel_noise_down])
    if spec.gps_jitter_down:   # drawn last: a campaign without it flies the same series as before
        gps_pos[:, 2] = spec.gps_jitter_down * gps.standard_normal(n)
    height = spec.baro_drift * dt * np.arange(n) + spec.baro_noise * baro.standard_normal(n)
    return SensorSeries(gyro=gyro, accel=accel, heading=heading, gps_pos=gps_pos, gps_vel=gps_vel,
                        baro=height, gps_period=max(int(round(1.0 / (spec.gps_rate_hz * dt))), 1),
                        gps_delay=int(round(spec.gps_delay / dt)))


def sensors_for_noise(noise: NoiseSpec) -> SensorSpec:
    """Onboard sensors with the GPS and barometer errors of an estimate-error preset."""
    if noise.name == "none":
        return SensorSpec(gps_jitter=0.0, gps_bias=0.0, gps_vel_noise=0.0, gps_vel_noise_down=0.0,
                          baro_noise=0.0, gyro_density=0.0, accel_density=0.0, gyro_bias_walk=0.0,
                          accel_bias_walk=0.0, heading_noise=0.0)
    return SensorSpec(gps_rate_hz=noise.gps_rate_hz, gps_jitter=noise.gps_jitter, gps_bias=noise.gps_bias,
                      gps_bias_tau=noise.bias_tau, baro_noise=noise.baro_noise)
