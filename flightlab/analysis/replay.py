"""Offline replay: feed logged states and references through a controller, rebuild its PWM."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from flightlab.control.controllers import Controller
from flightlab.errors import MissingDataError
from flightlab.flight import Flight
from flightlab.vehicle import Vehicle, allocate_rows, channel_percent, motor_pwm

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
        (reconstructed), pwm_logged_1..4, pct_altitude/pitch/yaw/roll [%].
    comparison : DataFrame or None
        Per motor: rmse_us, max_us, correlation, within_1pct, within_0p1pct (shares of samples).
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
            out["within_0p1pct_all"] = float(self.comparison["within_0p1pct"].min())
            out["within_1pct_all"] = float(self.comparison["within_1pct"].min())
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
        ``bs-smc`` or ``pd``.
    gains : str, optional
        Gain set; default: the one the log names (simulated logs), else the controller's default.
    vehicle : Vehicle, optional
    rate_hz : float
        Control rate [Hz].
    """
    table = flight.table(rate_hz)
    if not np.isfinite(table[["x_ref", "y_ref", "z_ref"]].to_numpy()).all(axis=1).any():
        raise MissingDataError(flight.meta.source, "no position reference to replay a controller against")
    logged_ctrl = flight.meta.controller
    if gains is None and logged_ctrl == controller:
        gains = flight.meta.info.get("flightlab_gains")
    vehicle = vehicle or Vehicle()
    ctrl = Controller.for_name(controller, gains, vehicle, dt=1.0 / rate_hz)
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
    comparison = None
    logged = [f"pwm_{i}" for i in range(1, 5) if f"pwm_{i}" in table]
    if len(logged) == 4:
        for i in range(1, 5):
            result[f"pwm_logged_{i}"] = table[f"pwm_{i}"].to_numpy()
        comparison = compare_pwm(result)
    if logged_ctrl == controller:
        note = f"log flown by {controller} ({flight.meta.info.get('flightlab_gains')}): reconstruction vs logged PWM"
    elif logged_ctrl:
        note = f"log flown by {logged_ctrl}: shows what {controller} ({ctrl.gains.name}) would have commanded"
    else:
        note = (f"log flown by the vehicle's own controller: shows what {controller} ({ctrl.gains.name}) "
                "would have commanded on these states, not an error")
    return ReplayResult(result, comparison, note)


def compare_pwm(result: pd.DataFrame) -> pd.DataFrame:
    """Per motor: RMSE and max error [us], correlation, share within 1 % and 0.1 % of full scale."""
    rows = {}
    for i in range(1, 5):
        a, b = result[f"pwm_{i}"].to_numpy(), result[f"pwm_logged_{i}"].to_numpy()
        ok = np.isfinite(a) & np.isfinite(b)
        d = a[ok] - b[ok]
        corr = float(np.corrcoef(a[ok], b[ok])[0, 1]) if ok.sum() > 2 and np.std(b[ok]) > 0 else np.nan
        rows[f"motor_{i}"] = {
            "samples": int(ok.sum()),
            "rmse_us": float(np.sqrt(np.mean(d**2))) if ok.any() else np.nan,
            "max_us": float(np.max(np.abs(d))) if ok.any() else np.nan,
            "correlation": corr,
            "within_1pct": float(np.mean(np.abs(d) <= 0.01 * PWM_FULL_SCALE)) if ok.any() else np.nan,
            "within_0p1pct": float(np.mean(np.abs(d) <= 0.001 * PWM_FULL_SCALE)) if ok.any() else np.nan,
        }
    return pd.DataFrame(rows).T
