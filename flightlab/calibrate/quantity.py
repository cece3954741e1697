"""One identified quantity, one a log cannot support, or the evidence a figure draws."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Quantity:
    """An identified value with its 95 % interval and where it came from.

    Attributes
    ----------
    name : str
        What it is (``gyro noise density``).
    value : float
    ci : (float, float)
        95 % interval; ``(value, value)`` where the log gives no spread.
    unit : str
    source : str
        Log, segment and topic it was identified from.
    key : str or None
        Campaign key it sets (``imu.gyro_density``); None for a quantity the simulator does not model.
    bound : str
        ``""`` for an estimate; ``">="`` or ``"<="`` for a bound.
    """

    name: str
    value: float
    ci: tuple[float, float]
    unit: str
    source: str
    key: str | None = None
    bound: str = ""


@dataclass(frozen=True)
class Unsupported:
    """A quantity a log cannot support: it stays at its default.

    Attributes
    ----------
    name : str
    log : str
    reason : str
    key : str or None
        The campaign key left at its default.
    """

    name: str
    log: str
    reason: str
    key: str | None = None


@dataclass(frozen=True)
class ModelFit:
    """One axis of an identified model against what the log measured, for the model-error figure.

    Attributes
    ----------
    log : str
    axis : str
        ``roll``, ``pitch`` or ``yaw``.
    t : ndarray (n,)
        Time [s in the log].
    measured : ndarray (n,)
        The measured angular acceleration [rad/s^2].
    predicted : ndarray (n,)
        The model's free run from the logged torque setpoint alone [rad/s^2].
    held_out : ndarray (n,) of bool
        The samples not used for fitting (every third block, chosen before the fit).
    r2 : float
        R^2 of ``predicted`` on the held-out samples.
    """

    log: str
    axis: str
    t: np.ndarray
    measured: np.ndarray
    predicted: np.ndarray
    held_out: np.ndarray
    r2: float
