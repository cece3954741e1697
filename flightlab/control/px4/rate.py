"""PX4's multicopter rate controller (lib/rate_control, mc_rate_control; v1.13-v1.16).

torque = P * e + I - D * angular_acceleration + FF * rate_setpoint, with e = rate_setpoint - rate;
P, I and D are the MC_*RATE_P/I/D gains multiplied by MC_*RATE_K, FF is not. The integrator is
updated after the torque is computed::

    e' = min(e, 0) where the allocator saturates positively (max(e, 0) negatively)
    i_factor = max(0, 1 - (e' / 400 deg/s)^2)
    I <- clamp(I + i_factor * I_gain * e' * dt, -I_limit, I_limit)

and is held while the vehicle is landed or maybe landed. From v1.15 the yaw torque passes a
first-order low-pass (MC_YAW_TQ_CUTOFF); with MC_BAT_SCALE_EN the torque is multiplied by the
battery's scale and clamped to [-1, 1].
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flightlab.control.px4.params import Px4Parameters

I_FACTOR_RATE = np.radians(400.0)
"""Rate error [rad/s] at which the integrator stops accumulating."""


@dataclass
class RateGains:
    """Per-sample gains of the rate law, each (n, 3) over roll, pitch, yaw.

    Attributes
    ----------
    p, i, d : ndarray
        K-scaled proportional [1/(rad/s)], integral [1/rad], derivative [1/(rad/s^2)] gains.
    ff : ndarray
        Feed-forward gain [1/(rad/s)].
    i_limit : ndarray
        Integrator limit [normalised torque].
    """

    p: np.ndarray
    i: np.ndarray
    d: np.ndarray
    ff: np.ndarray
    i_limit: np.ndarray

    @classmethod
    def from_params(cls, params: Px4Parameters, t_us: np.ndarray) -> RateGains:
        """Gains in force at the times ``t_us`` [us]."""
        k = params.per_axis("MC_{}RATE_K", t_us)
        limit = np.column_stack([params.at(n, t_us) for n in ("MC_RR_INT_LIM", "MC_PR_INT_LIM", "MC_YR_INT_LIM")])
        return cls(k * params.per_axis("MC_{}RATE_P", t_us), k * params.per_axis("MC_{}RATE_I", t_us),
                   k * params.per_axis("MC_{}RATE_D", t_us), params.per_axis("MC_{}RATE_FF", t_us), limit)


def rate_torque(rate_sp: np.ndarray, rate: np.ndarray, accel: np.ndarray, integ: np.ndarray,
                gains: RateGains) -> np.ndarray:
    """The PID torque before filtering and battery scaling.

    Parameters
    ----------
    rate_sp, rate : ndarray
        (n, 3) body rates setpoint and rates [rad/s].
    accel : ndarray
        (n, 3) angular acceleration the derivative acts on [rad/s^2].
    integ : ndarray
        (n, 3) integrator state before this cycle's update [normalised torque].
    gains : RateGains

    Returns
    -------
    ndarray
        (n, 3) normalised torque.
    """
    return gains.p * (rate_sp - rate) + integ - gains.d * accel + gains.ff * rate_sp


def integrator_step(integ: np.ndarray, error: np.ndarray, dt: np.ndarray | float, gain_i: np.ndarray,
                    limit: np.ndarray, sat_positive: np.ndarray, sat_negative: np.ndarray,
                    landed: np.ndarray) -> np.ndarray:
    """The integrator after one update of duration ``dt`` [s] on the rate error ``error`` [rad/s].

    ``sat_positive``/``sat_negative`` (bool, per axis) stop growth in that direction; rows where
    ``landed`` is true are returned unchanged. Arrays broadcast (rows are samples, columns axes).
    """
    e = np.where(sat_positive, np.minimum(error, 0.0), error)
    e = np.where(sat_negative, np.maximum(e, 0.0), e)
    i_factor = np.maximum(0.0, 1.0 - (e / I_FACTOR_RATE) ** 2)
    updated = np.clip(integ + i_factor * gain_i * e * dt, -limit, limit)
    return np.where(np.asarray(landed)[..., None], integ, updated)


def lowpass_gain(cutoff_hz: np.ndarray | float, dt: float, steps: np.ndarray | float) -> np.ndarray:
    """Share of the step to a new input that PX4's first-order low-pass (AlphaFilter, time
    constant 1/(2 pi f)) covers in ``steps`` updates of ``dt`` [s]; 1 where the cutoff is 0 (off)."""
    cutoff_hz = np.asarray(cutoff_hz, dtype=np.float64)
    tau = np.where(cutoff_hz > 0, 1.0 / (2.0 * np.pi * np.where(cutoff_hz > 0, cutoff_hz, 1.0)), 0.0)
    alpha = dt / (tau + dt)
    return 1.0 - (1.0 - alpha) ** np.asarray(steps, dtype=np.float64)
