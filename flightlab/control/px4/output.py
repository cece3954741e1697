"""PX4's output stage for motors (lib/mixer_module; v1.13-v1.16): thrust curve and PWM mapping.

A motor command u in [0, 1] is turned into the rotor command that gives a relative thrust u under
PX4's thrust model ``thrust = f * x^2 + (1 - f) * x`` (f = THR_MDL_FAC), moved to [-1, 1] and
interpolated onto [PWM_MAIN_MINn, PWM_MAIN_MAXn] (reversed channels swapped); a stopped motor
(NaN) gets PWM_MAIN_DISn.
"""
from __future__ import annotations

import numpy as np


def thrust_curve(u: np.ndarray, factor: float | np.ndarray) -> np.ndarray:
    """Rotor command x whose relative thrust ``factor * x^2 + (1 - factor) * x`` equals ``u``
    (sign kept for reversible motors); ``u`` unchanged where the factor is not in (0, 1]."""
    u = np.asarray(u, dtype=np.float64)
    a = np.broadcast_to(np.asarray(factor, dtype=np.float64), u.shape)
    on = (a > 0) & (a <= 1)
    a_safe = np.where(on, a, 1.0)
    b = 1.0 - a_safe
    half = b / (2.0 * a_safe)
    quarter = b * b / (4.0 * a_safe * a_safe)
    pos = -half + np.sqrt(np.maximum(quarter + u / a_safe, 0.0))
    neg = half - np.sqrt(np.maximum(quarter - u / a_safe, 0.0))
    curved = np.where(u > 0, pos, np.where(u < 0, neg, 0.0))
    return np.where(on, curved, u)


def motor_to_pwm(u: np.ndarray, pwm_min: np.ndarray, pwm_max: np.ndarray, pwm_disarmed: np.ndarray,
                 reversible: np.ndarray | bool = False, reversed_output: np.ndarray | bool = False) -> np.ndarray:
    """PWM pulse width [us] of motor commands after the thrust curve.

    Parameters
    ----------
    u : ndarray
        (m, n) rotor commands, [0, 1] (or [-1, 1] for reversible motors); NaN for a stopped motor.
    pwm_min, pwm_max, pwm_disarmed : ndarray
        (n,) or (m, n) channel limits [us].
    reversible : bool or ndarray
        Motors whose command already spans [-1, 1].
    reversed_output : bool or ndarray
        Channels reversed by PWM_MAIN_REV.
    """
    u = np.asarray(u, dtype=np.float64)
    value = np.where(reversible, u, np.where(u < -np.finfo(np.float32).eps, np.nan, 2.0 * u - 1.0))
    value = np.where(reversed_output, -value, value)
    pwm = pwm_min + (value + 1.0) * 0.5 * (pwm_max - pwm_min)
    return np.where(np.isfinite(value), pwm, np.broadcast_to(pwm_disarmed, u.shape))
