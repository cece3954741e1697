"""Tracking metrics per run and axis, over an explicit evaluation window."""
from __future__ import annotations

import numpy as np
import pandas as pd

from flightlab.analysis.window import Window
from flightlab.flight import Flight

AXES = ("x", "y", "z", "yaw")
CHANNELS = {"altitude": "thrust_sp", "pitch": "torque_sp_y", "yaw": "torque_sp_z", "roll": "torque_sp_x"}
"""The paper's Fig. 7 control channels and the normalised setpoint columns behind them."""


def error_metrics(t: np.ndarray, e: np.ndarray, rate_hz: float = 100.0) -> dict[str, float]:
    """Metrics of one error signal on a uniform grid (NaN samples excluded).

    Parameters
    ----------
    t : ndarray
        Time [s].
    e : ndarray
        Error [m] or [rad].
    rate_hz : float
        Grid rate [Hz]; the paper's IAE is the plain sum of abs(e_k) at 100 Hz.

    Returns
    -------
    dict
        ``iae`` (integral of abs(e) dt [m s]), ``iae_paper`` (sum of abs(e_k) resampled to 100 Hz),
        ``ise`` [m^2 s], ``itae`` [m s^2] (t from the window start), ``rmse``, ``max``,
        ``mean_abs`` [m], ``samples``.
    """
    ok = np.isfinite(e)
    if not ok.any():
        return {k: np.nan for k in ("iae", "iae_paper", "ise", "itae", "rmse", "max", "mean_abs")} | {"samples": 0}
    te, ae = t[ok], np.abs(e[ok])
    dt = 1.0 / rate_hz
    return {
        "iae": float(ae.sum() * dt),
        "iae_paper": float(ae.sum() * 100.0 / rate_hz),
        "ise": float((ae**2).sum() * dt),
        "itae": float(((te - te[0]) * ae).sum() * dt),
        "rmse": float(np.sqrt(np.mean(ae**2))),
        "max": float(ae.max()),
        "mean_abs": float(ae.mean()),
        "samples": int(ok.sum()),
    }


def chattering_index(u_pct: np.ndarray, duration_s: float) -> float:
    """Chattering of a control channel: total variation per second [%/s] of its percent signal."""
    return float(np.abs(np.diff(u_pct)).sum() / duration_s)


def tracking_errors(table: pd.DataFrame, truth: bool = False) -> dict[str, np.ndarray]:
    """Error (state - reference) per axis; yaw wrapped to [-pi, pi). ``truth`` uses the true state."""
    sfx = "_true" if truth else ""
    out = {}
    for axis in AXES:
        col = axis + sfx
        if col not in table:
            continue
        e = table[col].to_numpy() - table[f"{axis}_ref"].to_numpy()
        if axis == "yaw":
            e = (e + np.pi) % (2 * np.pi) - np.pi
        out[axis] = e
    return out


def flight_metrics(flight: Flight, window: Window = Window(), rate_hz: float = 100.0) -> dict[str, float]:
    """All metrics of one flight as a flat dict: ``iae_x``, ``iae_paper_x``, ..., ``effort_altitude``...

    Errors against the true state (simulated logs) appear as ``true_iae_x`` and so on. Control
    effort per channel: integral of the squared percent signal [%^2 s], its mean absolute value
    [%], and the chattering index (total variation per second [%/s]); ``mean_pwm_pct`` is the mean
    motor PWM in percent of the 1000-2000 us range. A window without samples gives only
    ``window_s`` = 0.
    """
    table = flight.table(rate_hz)
    mask = window.mask(table, flight.meta.modes)
    t = table["t"].to_numpy()[mask]
    out: dict[str, float] = {"window_s": float(mask.sum() / rate_hz)}
    if not mask.any():
        return out
    for prefix, truth in (("", False), ("true_", True)):
        for axis, e in tracking_errors(table, truth).items():
            for name, value in error_metrics(t, e[mask], rate_hz).items():
                if name != "samples":
                    out[f"{prefix}{name}_{axis}"] = value
    duration = max(len(t) / rate_hz, 1e-9)
    for channel, col in CHANNELS.items():
        if col not in table:
            continue
        u = 100.0 * table[col].to_numpy()[mask]
        u = u[np.isfinite(u)]
        if len(u) < 2:
            continue
        out[f"effort_{channel}"] = float((u**2).sum() / rate_hz)
        out[f"mean_pct_{channel}"] = float(np.mean(np.abs(u)))
        out[f"chattering_{channel}"] = chattering_index(u, duration)
    pwm = [c for c in ("pwm_1", "pwm_2", "pwm_3", "pwm_4") if c in table]
    if pwm:
        values = table[pwm].to_numpy()[mask]
        out["mean_pwm_pct"] = float(np.nanmean((values - 1000.0) / 10.0))
    return out
