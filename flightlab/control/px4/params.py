"""A log's parameters over time: initial values, in-flight changes, PX4's defaults."""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

DEFAULTS: dict[str, float] = {
    "MC_ROLLRATE_P": 0.15, "MC_ROLLRATE_I": 0.2, "MC_ROLLRATE_D": 0.003, "MC_ROLLRATE_FF": 0.0, "MC_ROLLRATE_K": 1.0,
    "MC_PITCHRATE_P": 0.15, "MC_PITCHRATE_I": 0.2, "MC_PITCHRATE_D": 0.003, "MC_PITCHRATE_FF": 0.0,
    "MC_PITCHRATE_K": 1.0,
    "MC_YAWRATE_P": 0.2, "MC_YAWRATE_I": 0.1, "MC_YAWRATE_D": 0.0, "MC_YAWRATE_FF": 0.0, "MC_YAWRATE_K": 1.0,
    "MC_RR_INT_LIM": 0.3, "MC_PR_INT_LIM": 0.3, "MC_YR_INT_LIM": 0.3,
    "MC_ROLL_P": 6.5, "MC_PITCH_P": 6.5, "MC_YAW_P": 2.8, "MC_YAW_WEIGHT": 0.4,
    "MC_ROLLRATE_MAX": 220.0, "MC_PITCHRATE_MAX": 220.0, "MC_YAWRATE_MAX": 200.0,
    "MC_AIRMODE": 0, "MC_BAT_SCALE_EN": 0, "THR_MDL_FAC": 0.0,
    # firmware without the yaw torque low-pass (before v1.15) has no such parameter: no filter
    "MC_YAW_TQ_CUTOFF": 0.0,
    "MPC_XY_P": 0.95, "MPC_Z_P": 1.0, "MPC_XY_VEL_P_ACC": 1.8, "MPC_XY_VEL_I_ACC": 0.4, "MPC_XY_VEL_D_ACC": 0.2,
    "MPC_Z_VEL_P_ACC": 4.0, "MPC_Z_VEL_I_ACC": 2.0, "MPC_Z_VEL_D_ACC": 0.0, "MPC_XY_VEL_MAX": 12.0,
    "MPC_Z_VEL_MAX_UP": 3.0, "MPC_Z_VEL_MAX_DN": 1.5, "MPC_TILTMAX_AIR": 45.0, "MPC_THR_MIN": 0.12,
    "MPC_THR_MAX": 1.0, "MPC_THR_HOVER": 0.5, "MPC_USE_HTE": 1, "MPC_THR_XY_MARG": 0.3, "MPC_ACC_DECOUPLE": 1, "MPC_VELD_LP": 5.0, "MPC_LAND_SPEED": 0.7, "MPC_TKO_RAMP_T": 3.0,
    "HTE_HT_NOISE": 0.0036, "HTE_ACC_GATE": 3.0, "HTE_HT_ERR_INIT": 0.1, "HTE_VXY_THR": 10.0, "HTE_VZ_THR": 2.0,
    "HTE_THR_RANGE": 0.2,
    "CA_AIRFRAME": 0, "CA_ROTOR_COUNT": 4,
    "PWM_MAIN_MIN": 1000, "PWM_MAIN_MAX": 2000, "PWM_MAIN_DIS": 900,
    "PWM_MIN": 1000, "PWM_MAX": 2000, "PWM_DISARMED": 900,
}
"""PX4's default values (v1.13-v1.16 parameter definitions) of the parameters the cascade and its hover
thrust estimator read;
``PWM_MAIN_MIN`` etc. stand for every channel's ``PWM_MAIN_MINn``."""

ROTOR_DEFAULTS = {"PX": 0.0, "PY": 0.0, "PZ": 0.0, "AX": 0.0, "AY": 0.0, "AZ": -1.0, "CT": 6.5, "KM": 0.05}
"""Defaults of ``CA_ROTORn_*`` (position [m], axis, thrust and moment coefficients)."""

AXES = ("ROLL", "PITCH", "YAW")


class Px4Parameters:
    """Parameter values at any time of a log.

    Parameters
    ----------
    initial : mapping
        Parameter name -> value at the start of the log.
    changes : sequence of (int, str, value)
        (timestamp [us], name, value) of changes during the log.
    """

    def __init__(self, initial: Mapping[str, Any], changes: Sequence[tuple[int, str, Any]] = ()) -> None:
        self.initial = dict(initial)
        self.changes: dict[str, list[tuple[int, float]]] = {}
        for t, name, value in sorted(changes, key=lambda c: c[0]):
            self.changes.setdefault(name, []).append((int(t), float(value)))

    def default(self, name: str) -> float:
        """PX4's default of ``name`` (a channel's PWM limit by its family)."""
        if name in DEFAULTS:
            return DEFAULTS[name]
        family = name.rstrip("0123456789")
        if family in DEFAULTS:
            return DEFAULTS[family]
        if name.startswith("CA_ROTOR") and name[-2:] in ROTOR_DEFAULTS:
            return ROTOR_DEFAULTS[name[-2:]]
        raise KeyError(f"no PX4 default known for {name}")

    def has(self, name: str) -> bool:
        """Whether the log carries ``name``."""
        return name in self.initial or name in self.changes

    def get(self, name: str) -> float:
        """The initial value (PX4's default where the log lacks it)."""
        return float(self.initial[name]) if name in self.initial else self.default(name)

    def at(self, name: str, t_us: np.ndarray) -> np.ndarray:
        """Values of ``name`` at the times ``t_us`` [us], changes applied from their timestamp on."""
        t_us = np.asarray(t_us)
        values = np.full(t_us.shape, self.get(name), dtype=np.float64)
        for t, value in self.changes.get(name, []):
            values[t_us >= t] = value
        return values

    def snapshot(self, t_us: int) -> Px4Parameters:
        """The values in force at ``t_us`` [us] as initial values, without changes."""
        names = set(self.initial) | set(self.changes)
        return Px4Parameters({n: float(self.at(n, np.array([t_us]))[0]) for n in names})

    def change_times(self, prefixes: tuple[str, ...]) -> list[int]:
        """Sorted times [us] at which a parameter starting with one of ``prefixes`` changed."""
        return sorted({t for name, items in self.changes.items() if name.startswith(prefixes) for t, _ in items})

    def changed_between(self, t0_us: int, t1_us: int) -> list[tuple[int, str, float]]:
        """Changes with a timestamp in [t0, t1) [us]."""
        return sorted((t, name, v) for name, items in self.changes.items() for t, v in items if t0_us <= t < t1_us)

    def per_axis(self, pattern: str, t_us: np.ndarray) -> np.ndarray:
        """(n, 3) values of ``pattern`` formatted with ROLL, PITCH, YAW at ``t_us``."""
        return np.column_stack([self.at(pattern.format(axis), t_us) for axis in AXES])
