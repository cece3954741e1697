"""PX4's hover thrust estimator (mc_hover_thrust_estimator, v1.13-v1.16) per sample.

A one-state Kalman filter of the hover thrust ``T_h`` [normalised], the state a random walk
(ZeroOrderHoverThrustEkf). The measurement is the vertical acceleration ``a`` [m/s^2, up], its
model the collective thrust ``T`` [normalised, up] the vehicle produced::

    a = g T / T_h - g,        H = da / dT_h = -g T / T_h^2

- predict: ``P += Q dt^2`` (``Q`` = HTE_HT_NOISE^2);
- the measurement variance ``R = r s^2``: ``r`` learnt from the residuals, ``s`` at least 1 and
  growing by 1 per m/s of vertical speed above HTE_VZ_THR or horizontal speed above HTE_VXY_THR
  (drag and propeller wash are not in the model);
- the innovation is gated on its test ratio ``innov^2 / (gate^2 (H P H + R))`` (HTE_ACC_GATE): a
  passing one updates ``T_h`` (kept within :func:`hover_thrust_bounds`) and ``P``; a rejected one,
  while the low-passed signed test ratio says that most recent ones were rejected on one side,
  raises ``P`` by ``1e3 Q dt^2`` so that the filter can follow a changed hover thrust;
- ``r`` follows the residual's variance about its 1-s low-pass plus ``H P H`` with a 2-s time
  constant, within [1, 400] m^2/s^4.

Plain Python on floats and one float64 memory array (``mem[i:i + MEMORY_SIZE]``), as
:mod:`.position`: the stage replay of a log (:mod:`flightlab.analysis.px4_hover_thrust`) runs these
functions as they are, and they compile unchanged with :func:`flightlab.jit.jit` (numba's nopython
mode: scalar arithmetic and indexing only; nothing is allocated per call).
"""
from __future__ import annotations

from typing import TYPE_CHECKING

from flightlab.control.px4.position import ONE_G

if TYPE_CHECKING:
    import numpy as np

M_HOVER, M_HOVER_VAR, M_ACCEL_VAR, M_RESIDUAL_LPF, M_RATIO_LPF, M_INNOV, M_INNOV_VAR, M_TEST_RATIO = range(8)
MEMORY_SIZE = 8
"""Memory slots (offsets from ``i``): hover thrust estimate [normalised] and its variance, the learnt
acceleration noise variance ``r`` [m^2/s^4], the residual's low-pass [m/s^2], the low-pass of the
signed test ratio (within [-1, 1]); and what the last update computed, for the log
(``hover_thrust_estimate``): the innovation [m/s^2], its variance [m^2/s^4] and its test ratio."""

ACCEL_VAR_RESET = 5.0
"""The acceleration noise variance at a reset [m^2/s^4]."""

ACCEL_VAR_MIN, ACCEL_VAR_MAX = 1.0, 400.0
"""Bounds of the learnt acceleration noise variance [m^2/s^4]."""

HOVER_VAR_MIN, HOVER_VAR_MAX = 1e-10, 1.0
"""Bounds of the hover thrust variance after an update [normalised^2]."""

RESET_MIN, RESET_MAX = 0.1, 0.9
"""Bounds of the hover thrust a reset sets [normalised] (the update keeps it within
:func:`hover_thrust_bounds`)."""

RESIDUAL_TIME_S = 1.0
"""Time constant of the residual's and the signed test ratio's low-passes [s]."""

NOISE_TIME_S = 2.0
"""Time constant of the acceleration noise variance's learning [s]."""

LARGE_OFFSET = 0.2
"""Magnitude of the signed test ratio's low-pass above which a rejected innovation raises the variance."""

BUMP = 1e3
"""Process noise multiple a rejected innovation adds to the variance while the offset is large."""


def hover_thrust_bounds(thr_hover: float, thr_range: float) -> tuple[float, float]:
    """The range the estimate is kept within [normalised].

    Parameters
    ----------
    thr_hover : float
        MPC_THR_HOVER [normalised].
    thr_range : float
        HTE_THR_RANGE [normalised].

    Returns
    -------
    (float, float)
        ``MPC_THR_HOVER - HTE_THR_RANGE`` within [0, 0.8] and ``MPC_THR_HOVER + HTE_THR_RANGE``
        within [0.2, 0.9].
    """
    lo = min(max(thr_hover - thr_range, 0.0), 0.8)
    hi = min(max(thr_hover + thr_range, 0.2), 0.9)
    return lo, hi


def reset_hover_thrust(mem: np.ndarray, i: int, thr_hover: float, err_init: float) -> None:
    """Reset the estimate, as PX4 does while disarmed.

    Parameters
    ----------
    mem : ndarray
        float64 memory; the estimator's slots start at ``i``.
    i : int
        Offset of the slots in ``mem``.
    thr_hover : float
        MPC_THR_HOVER [normalised]: the estimate, within [0.1, 0.9].
    err_init : float
        HTE_HT_ERR_INIT [normalised]: the estimate's standard deviation.

    Notes
    -----
    The acceleration noise variance returns to 5 m^2/s^4. The low-passes and the last update's
    figures are kept, as PX4 keeps them: a fresh memory (zeros) is the estimator at start-up.
    """
    mem[i + M_HOVER] = min(max(thr_hover, RESET_MIN), RESET_MAX)
    mem[i + M_HOVER_VAR] = err_init * err_init
    mem[i + M_ACCEL_VAR] = ACCEL_VAR_RESET


def accel_innovation(acc_up: float, thrust_up: float, hover: float) -> float:
    """The measured vertical acceleration less the model's [m/s^2, up].

    Parameters
    ----------
    acc_up : float
        Vertical acceleration [m/s^2, up] (``-vehicle_local_position.az``).
    thrust_up : float
        Vertical part of the produced thrust [normalised, up].
    hover : float
        Hover thrust estimate [normalised].

    Returns
    -------
    float
        ``acc_up - (g thrust_up / hover - g)``.
    """
    return acc_up - (ONE_G * thrust_up / hover - ONE_G)


def predict_hover_thrust(mem: np.ndarray, i: int, dt: float, ht_noise: float) -> None:
    """The predict step alone (ZeroOrderHoverThrustEkf::predict), as PX4 runs it on a local
    position without a new thrust setpoint: ``P += HTE_HT_NOISE^2 dt^2``.

    Parameters
    ----------
    mem : ndarray
        float64 memory; the estimator's slots start at ``i``.
    i : int
        Offset of the slots in ``mem``.
    dt : float
        Time since the previous update [s].
    ht_noise : float
        HTE_HT_NOISE [normalised/s].
    """
    mem[i + M_HOVER_VAR] += ht_noise * ht_noise * dt * dt


def update_hover_thrust(mem: np.ndarray, i: int, dt: float, acc_up: float, thrust_up: float, speed_xy: float,
                        speed_z: float, ht_noise: float, gate: float, vxy_thr: float, vz_thr: float, lo: float,
                        hi: float) -> None:
    """One predict and measurement update (ZeroOrderHoverThrustEkf::predict and fuseAccZ).

    Parameters
    ----------
    mem : ndarray
        float64 memory; the estimator's slots (:data:`MEMORY_SIZE`) start at ``i``.
    i : int
        Offset of the slots in ``mem``.
    dt : float
        Time since the previous update [s].
    acc_up : float
        Vertical acceleration [m/s^2, up].
    thrust_up : float
        Vertical part of the produced thrust [normalised, up].
    speed_xy : float
        Horizontal speed [m/s].
    speed_z : float
        Vertical velocity [m/s] (either sign).
    ht_noise : float
        HTE_HT_NOISE, the hover thrust's process noise [normalised/s].
    gate : float
        HTE_ACC_GATE, the innovation gate [standard deviations].
    vxy_thr, vz_thr : float
        HTE_VXY_THR, HTE_VZ_THR [m/s]: the speeds above which the measurement's noise grows.
    lo, hi : float
        Range of the estimate [normalised] (:func:`hover_thrust_bounds`).
    """
    q = ht_noise * ht_noise * dt * dt
    p = mem[i + M_HOVER_VAR] + q
    hover = mem[i + M_HOVER]
    scale = max(max(abs(speed_z) - vz_thr + 1.0, 1.0), max(speed_xy - vxy_thr + 1.0, 1.0))
    r = mem[i + M_ACCEL_VAR] * scale * scale
    h = -ONE_G * thrust_up / (hover * hover)
    innov_var = max(h * p * h + r, r)
    innov = acc_up - (ONE_G * thrust_up / hover - ONE_G)  # accel_innovation, inline for numba
    ratio = innov * innov / (gate * gate * innov_var)
    residual = innov
    if ratio < 1.0:
        gain = p * h / innov_var
        hover = min(max(hover + gain * innov, lo), hi)
        p = min(max((1.0 - gain * h) * p, HOVER_VAR_MIN), HOVER_VAR_MAX)
        residual = acc_up - (ONE_G * thrust_up / hover - ONE_G)
    elif abs(mem[i + M_RATIO_LPF]) > LARGE_OFFSET:
        p += BUMP * q
    sign = 1.0 if innov > 0.0 else (-1.0 if innov < 0.0 else 0.0)
    alpha = dt / (RESIDUAL_TIME_S + dt)
    residual_lpf = (1.0 - alpha) * mem[i + M_RESIDUAL_LPF] + alpha * residual
    mem[i + M_RATIO_LPF] = (1.0 - alpha) * mem[i + M_RATIO_LPF] + alpha * min(max(sign * ratio, -1.0), 1.0)
    beta = dt / (NOISE_TIME_S + dt)
    unbiased = residual - residual_lpf
    accel_var = (1.0 - beta) * mem[i + M_ACCEL_VAR] + beta * (unbiased * unbiased + h * p * h)
    mem[i + M_ACCEL_VAR] = min(max(accel_var, ACCEL_VAR_MIN), ACCEL_VAR_MAX)
    mem[i + M_RESIDUAL_LPF] = residual_lpf
    mem[i + M_HOVER] = hover
    mem[i + M_HOVER_VAR] = p
    mem[i + M_INNOV] = innov
    mem[i + M_INNOV_VAR] = innov_var
    mem[i + M_TEST_RATIO] = ratio
