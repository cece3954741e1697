"""Offline replay: feed logged states and references through a controller, rebuild its PWM.

The controllers and the vehicle model (compiled code) are imported by :func:`replay` itself, so
that a replay read back from the cache (:mod:`flightlab.analysis.replay_cache`) loads no numba.
"""
from __future__ import annotations

import json

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from flightlab.analysis.metrics import CHANNELS
from flightlab.errors import MissingDataError
from flightlab.flight import Flight

if TYPE_CHECKING:
    from flightlab.vehicle import Vehicle

STATE_COLUMNS = ("x", "y", "z", "vx", "vy", "vz", "roll", "pitch", "yaw", "p", "q", "r")
PWM_FULL_SCALE = 1000.0
"""PWM span [us] that "percent of full scale" refers to."""


@dataclass
class ReplayResult:
    """Reconstructed commands and their comparison with the logged outputs.

    Attributes
    ----------
    table : DataFrame
        t, thrust [N], tau_roll/pitch/yaw [N m], motor_thrust_1..4 [N], pwm_1..4 [us]
        (reconstructed), pwm_logged_1..4, pct_altitude/pitch/yaw/roll [%], and the controller's
        signals by their registry names (``smc_surface`` ... for BS+SMC).
    comparison : DataFrame or None
        One row per motor (PWM [us]) and per Fig. 7 channel (altitude, pitch, yaw, roll [%]):
        unit, samples, rmse, max_error, correlation, and the shares of samples within 1 % and
        0.1 % of full scale (1000 us of PWM, 100 % of a channel).
    note : str
        What the replay means for this log.
    """

    table: pd.DataFrame
    comparison: pd.DataFrame | None
    note: str

    def summary(self) -> dict:
        """JSON-ready summary."""
        out = {"note": self.note, "samples": int(self.table["thrust"].notna().sum())}
        if self.comparison is not None:
            out["comparison"] = self.comparison.to_dict(orient="index")
            motors = self.comparison[self.comparison["unit"] == "us"]
            out["within_0p1pct_all"] = float(motors["within_0p1pct"].min())
            out["within_1pct_all"] = float(motors["within_1pct"].min())
        return out


def replay_inputs(table: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """States (n, 12) and references (n, 12) for a controller from an aligned table.

    Missing velocity and acceleration references count as zero; a missing yaw reference
    holds the current heading (the controller then leaves yaw alone).
    """
    states = table[list(STATE_COLUMNS)].to_numpy(dtype=np.float64)
    n = len(table)

    def col(name, fill):
        v = table[name].to_numpy(dtype=np.float64) if name in table else np.full(n, np.nan)
        return np.where(np.isfinite(v), v, fill)

    yaw_ref = col("yaw_ref", states[:, 8])
    refs = np.column_stack([
        table["x_ref"].to_numpy(), table["y_ref"].to_numpy(), table["z_ref"].to_numpy(),
        col("vx_ref", 0.0), col("vy_ref", 0.0), col("vz_ref", 0.0),
        col("ax_ref", 0.0), col("ay_ref", 0.0), col("az_ref", 0.0),
        yaw_ref, col("yawrate_ref", 0.0), np.zeros(n)])
    return states, refs


def replay(flight: Flight, controller: str, gains: str | None = None, vehicle: Vehicle | None = None,
           rate_hz: float = 100.0) -> ReplayResult:
    """Re-run a controller on a flight's logged (estimated) states and reference.

    Parameters
    ----------
    flight : Flight
    controller : str
        A controller name (:mod:`flightlab.registry`).
    gains : str, optional
        Gain set; default: the one the log names (simulated logs), else the controller's default.
    vehicle : Vehicle, optional
    rate_hz : float
        Control rate [Hz].
    """
    from flightlab.control.controllers import Controller
    from flightlab.vehicle import Vehicle, allocate_rows, channel_percent, motor_pwm

    table = flight.table(rate_hz)
    if not np.isfinite(table[["x_ref", "y_ref", "z_ref"]].to_numpy()).all(axis=1).any():
        raise MissingDataError(flight.meta.source, "no position reference to replay a controller against")
    logged_ctrl = flight.meta.controller
    gains = replay_gains(flight, controller, gains)
    vehicle = vehicle or Vehicle()
    ctrl = Controller.for_name(controller, gains, vehicle, dt=1.0 / rate_hz, plant=flown_vehicle(flight, vehicle))
    states, refs = replay_inputs(table)
    outs = ctrl.run(states, refs)
    motors = np.empty((len(outs), 4))
    allocate_rows(outs[:, :4].copy(), vehicle.lever, vehicle.yaw_per_newton, vehicle.thrust_max, motors)
    pwm = motor_pwm(motors, vehicle)
    pwm[~np.isfinite(motors)] = np.nan
    result = pd.DataFrame({"t": table["t"], "thrust": outs[:, 0], "tau_roll": outs[:, 1],
                           "tau_pitch": outs[:, 2], "tau_yaw": outs[:, 3]})
    for i in range(4):
        result[f"motor_thrust_{i + 1}"] = motors[:, i]
        result[f"pwm_{i + 1}"] = pwm[:, i]
    for name, values in channel_percent(outs[:, 0], outs[:, 1], outs[:, 2], outs[:, 3], vehicle).items():
        result[f"pct_{name}"] = values
    for j, name in enumerate(ctrl.signal_names):
        result[name] = outs[:, 4 + j]
    pairs = []
    if all(f"pwm_{i}" in table for i in range(1, 5)):
        for i in range(1, 5):
            result[f"pwm_logged_{i}"] = table[f"pwm_{i}"].to_numpy()
            pairs.append((f"motor_{i}", f"pwm_{i}", f"pwm_logged_{i}", "us", PWM_FULL_SCALE))
    for channel, col in CHANNELS.items():
        if col in table:
            result[f"pct_{channel}_logged"] = 100.0 * table[col].to_numpy()
            pairs.append((channel, f"pct_{channel}", f"pct_{channel}_logged", "%", 100.0))
    comparison = compare(result, pairs) if pairs else None
    if logged_ctrl == controller:
        note = f"log flown by {controller} ({flight.meta.info.get('flightlab_gains')}): reconstruction vs logged PWM"
    elif logged_ctrl:
        note = f"log flown by {logged_ctrl}: shows what {controller} ({ctrl.gains.name}) would have commanded"
    else:
        note = (f"log flown by the vehicle's own controller: shows what {controller} ({ctrl.gains.name}) "
                "would have commanded on these states, not an error")
    return ReplayResult(result, comparison, note)


def flown_vehicle(flight: Flight, vehicle: Vehicle) -> Vehicle:
    """The vehicle a simulated log flew: ``vehicle`` with the mass its campaign drew (the
    ``flightlab_conditions`` info field), what a controller that learns in flight adapts to (PX4's
    hover thrust estimate); ``vehicle`` itself for a log without drawn conditions."""
    try:
        drawn = json.loads(flight.meta.info.get("flightlab_conditions") or "{}")
    except (TypeError, ValueError):
        return vehicle
    ratio = drawn.get("vehicle", {}).get("mass_ratio") if isinstance(drawn, dict) else None
    return replace(vehicle, mass=vehicle.mass * float(ratio)) if isinstance(ratio, (int, float)) else vehicle


def replay_gains(flight: Flight, controller: str, gains: str | None) -> str | None:
    """The gain set a replay uses: ``gains``, else the log's own set when ``controller`` flew it,
    else None (the controller's default)."""
    if gains is None and flight.meta.controller == controller:
        return flight.meta.info.get("flightlab_gains")
    return gains


def compare(result: pd.DataFrame, pairs) -> pd.DataFrame:
    """Replayed against logged signals.

    Parameters
    ----------
    result : DataFrame
        The replay table with both columns of each pair.
    pairs : list of (name, replayed column, logged column, unit, full scale)

    Returns
    -------
    DataFrame
        Per pair: unit, samples, rmse, max_error, correlation, within_1pct, within_0p1pct.
    """
    rows = {}
    for name, replayed, logged, unit, full_scale in pairs:
        a, b = result[replayed].to_numpy(), result[logged].to_numpy()
        ok = np.isfinite(a) & np.isfinite(b)
        d = a[ok] - b[ok]
        any_ok = bool(ok.any())
        corr = float(np.corrcoef(a[ok], b[ok])[0, 1]) if ok.sum() > 2 and np.std(b[ok]) > 0 and np.std(a[ok]) > 0 \
            else np.nan
        rows[name] = {
            "unit": unit, "samples": int(ok.sum()),
            "rmse": float(np.sqrt(np.mean(d**2))) if any_ok else np.nan,
            "max_error": float(np.max(np.abs(d))) if any_ok else np.nan,
            "correlation": corr,
            "within_1pct": float(np.mean(np.abs(d) <= 0.01 * full_scale)) if any_ok else np.nan,
            "within_0p1pct": float(np.mean(np.abs(d) <= 0.001 * full_scale)) if any_ok else np.nan,
        }
    return comparison_table(rows)


def comparison_table(rows: dict[str, dict]) -> pd.DataFrame:
    """The comparison DataFrame of per-pair rows (name -> column -> value), as :func:`compare`
    builds it; ``comparison_table(table.to_dict(orient="index"))`` gives ``table`` back."""
    return pd.DataFrame(rows).T
