"""LiPo battery: open-circuit voltage, internal resistance, and what voltage sag does to thrust.

Per cell: ``V = OCV(SOC) - I R``. The current follows the rotors' electrical power, from
momentum theory: ``P = sum(T_i^1.5) / (sqrt(2 rho A) FM eta)`` with figure of merit ``FM`` and
motor+ESC efficiency ``eta``. At a fixed command the rotor speed follows the applied voltage,
so thrust scales as ``(V / V_ref)^2``, ``V_ref`` being the pack voltage at which the thrust
curve holds (PX4's BAT_V_CHARGED, 4.05 V per cell under load).

PX4's battery compensation (MC_BAT_SCALE_EN) multiplies the thrust and torque setpoints by
``V_charged / V`` clamped to [1, 1.3]; it is an option, applied to every controller alike.

An ideal battery (:data:`IDEAL_BATTERY`: flat OCV at V_ref, no resistance) leaves the thrust
exactly as commanded.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from flightlab.jit import jit_inline

V_CHARGED_CELL = 4.05
"""PX4 BAT_V_CHARGED: full cell under load [V]."""

LIPO_OCV = (np.array([0.0, 0.1, 0.5, 0.9, 1.0]), np.array([3.30, 3.68, 3.85, 4.10, 4.20]))
"""Typical LiPo open-circuit voltage per cell [V] against state of charge (an assumed curve)."""

AIR_DENSITY = 1.225
"""Sea-level ISA air density [kg/m^3]."""

BATTERY_SCALE_MAX = 1.3
"""PX4's clamp of the battery thrust scale."""


class BatteryModel(NamedTuple):
    """A pack in flight.

    Attributes
    ----------
    cells : float
        Cells in series.
    capacity : float
        [A s].
    soc0 : float
        State of charge at take-off (0..1).
    resistance : float
        Internal resistance per cell [ohm].
    power_per_thrust15 : float
        Electrical power per rotor per N^1.5 [W / N^1.5]: 1 / (sqrt(2 rho A) FM eta).
    v_ref : float
        Cell voltage at which the thrust curve holds [V].
    compensate : bool
        Scale setpoints by V_charged / V as PX4's MC_BAT_SCALE_EN does.
    ocv_soc, ocv_volts : ndarray
        The open-circuit voltage curve per cell.
    """

    cells: float
    capacity: float
    soc0: float
    resistance: float
    power_per_thrust15: float
    v_ref: float
    compensate: bool
    ocv_soc: np.ndarray
    ocv_volts: np.ndarray


def rotor_power_coefficient(rotor_radius: float, figure_of_merit: float, efficiency: float) -> float:
    """1 / (sqrt(2 rho A) FM eta) [W / N^1.5] for a rotor of ``rotor_radius`` [m]."""
    area = math.pi * rotor_radius ** 2
    return 1.0 / (math.sqrt(2.0 * AIR_DENSITY * area) * figure_of_merit * efficiency)


def soc_from_resting_voltage(volts_per_cell: float) -> float:
    """State of charge whose open-circuit voltage is ``volts_per_cell`` (clipped to the curve)."""
    soc, ocv = LIPO_OCV
    return float(np.interp(volts_per_cell, ocv, soc))


IDEAL_BATTERY = BatteryModel(cells=4.0, capacity=4.0 * 3600, soc0=1.0, resistance=0.0, power_per_thrust15=0.0,
                             v_ref=V_CHARGED_CELL, compensate=False, ocv_soc=np.array([0.0, 1.0]),
                             ocv_volts=np.array([V_CHARGED_CELL, V_CHARGED_CELL]))
"""Thrust exactly as commanded: the simulator before the battery model."""


@jit_inline
def pack_state(bat, soc, thrusts):
    """Pack voltage [V] and current [A] at state of charge ``soc`` with rotor thrusts [N]."""
    power = 0.0
    for i in range(4):
        t = max(thrusts[i], 0.0)
        power += bat.power_per_thrust15 * t * math.sqrt(t)
    ocv = np.interp(soc, bat.ocv_soc, bat.ocv_volts) * bat.cells
    r = bat.resistance * bat.cells
    if r == 0.0:
        return ocv, power / ocv
    # V = ocv - I r and I = P / V  ->  V^2 - ocv V + P r = 0 (the larger root; past the
    # maximum-power point the pack collapses to ocv / 2)
    disc = ocv * ocv - 4.0 * power * r
    volts = 0.5 * (ocv + math.sqrt(disc)) if disc > 0.0 else 0.5 * ocv
    return volts, power / volts


@jit_inline
def thrust_factor(bat, volts):
    """Thrust at a fixed command relative to the thrust curve's, (V / V_ref)^2."""
    ratio = volts / (bat.v_ref * bat.cells)
    return ratio * ratio


@jit_inline
def compensation_scale(bat, volts):
    """PX4's setpoint scale V_charged / V in [1, 1.3], or 1 when compensation is off."""
    if not bat.compensate:
        return 1.0
    return min(max(bat.v_ref * bat.cells / volts, 1.0), BATTERY_SCALE_MAX)
