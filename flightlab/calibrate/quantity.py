"""One identified quantity, or one a log cannot support."""
from __future__ import annotations

from dataclasses import dataclass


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
