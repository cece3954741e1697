"""Metrics of what the controller did, not of how well it tracked: the high-frequency power of
the motor commands (chattering) and, for a sliding-mode law, the regime its switching term acted
in (how often S left the boundary layer, how often it changed sign).

Chattering is the power of each motor command, in percent of the PWM range (1000-2000 us), in
the band :data:`CHATTER_BAND_HZ` of its Welch spectrum [%^2]; a motor whose command holds a 20 Hz
sinusoid of amplitude A % shows A^2 / 2. Switching of a sliding-mode law shows here; noise that a
derivative gain amplifies does too, so the sliding regime is stated beside it.

The sliding variable S is not logged: it is rebuilt by replaying the log's own controller with
its own gain set on the logged states (:func:`flightlab.analysis.replay.replay`, which reproduces
a simulated log's motor commands to 1e-4 us), for logs whose metadata names a controller with a
sliding surface (:attr:`flightlab.registry.ControllerSpec.sliding_surface`).
"""
from __future__ import annotations

from functools import reduce
from pathlib import Path

import numpy as np

from flightlab.analysis.replay import STATE_COLUMNS
from flightlab.analysis.spectrum import band_power
from flightlab.analysis.window import Window
from flightlab.errors import FlightlabError
from flightlab.flight import Flight
from flightlab.registry import NAMES, controller

CHATTER_BAND_HZ = (10.0, 50.0)
"""Band of the chattering power [Hz]: from 10 Hz (above the position and attitude loops'
bandwidths) to the Nyquist frequency of the 100 Hz analysis grid."""

MOTORS = ("pwm_1", "pwm_2", "pwm_3", "pwm_4")


def command_chattering(t: np.ndarray, pwm: np.ndarray) -> dict[str, float]:
    """Chattering of the motor commands.

    Parameters
    ----------
    t : ndarray (n,)
        Sample times [s] on a uniform grid.
    pwm : ndarray (n, m)
        Motor commands [us] (1000 us: off, 2000 us: full).

    Returns
    -------
    dict
        ``chatter_motor_1`` .. [%^2] (power in :data:`CHATTER_BAND_HZ` of each command in percent
        of the 1000-2000 us range) and ``chatter_motors``, their mean [%^2].
    """
    pct = (np.asarray(pwm, dtype=float) - 1000.0) / 10.0
    high = min(CHATTER_BAND_HZ[1], 0.5 / float(np.median(np.diff(t))))
    power = [band_power(t, pct[:, i], CHATTER_BAND_HZ[0], high) for i in range(pct.shape[1])]
    out = {f"chatter_motor_{i + 1}": p for i, p in enumerate(power)}
    out["chatter_motors"] = float(np.mean(power))
    return out


def sliding_regime(s: np.ndarray, boundary_layer: float, rate_hz: float) -> dict[str, float]:
    """Regime of a sliding-mode law from its sliding variable.

    Parameters
    ----------
    s : ndarray
        S per control period (NaN samples dropped) [units of S].
    boundary_layer : float
        Phi [units of S]; inside it the switching term is the linear S / Phi (0: sign(S) always).
    rate_hz : float
        Sample rate of ``s`` [Hz].

    Returns
    -------
    dict
        ``smc_outside_share``: share of samples with abs(S) > Phi, where the law switches (0-1);
        ``smc_sign_changes_per_s``: sign changes of S per second [1/s]; ``smc_boundary_layer``: Phi.
    """
    s = np.asarray(s, dtype=float)
    s = s[np.isfinite(s)]
    if len(s) < 2:
        return {}
    sign = np.sign(s)
    sign = sign[sign != 0.0]
    changes = int(np.count_nonzero(sign[1:] != sign[:-1]))
    return {"smc_outside_share": float(np.mean(np.abs(s) > boundary_layer)),
            "smc_sign_changes_per_s": changes * rate_hz / len(s),
            "smc_boundary_layer": float(boundary_layer)}


def controller_metrics(flight: Flight, window: Window = Window(), rate_hz: float = 100.0,
                       cache_dir: Path | None = None) -> dict[str, float]:
    """:func:`command_chattering` of the logged motor commands and, for a log flown by a
    sliding-mode law, its :func:`sliding_regime`, over ``window`` (left out when the log lacks a
    state the replay needs, or its gain set cannot be loaded or replayed). The replay is read
    from and kept in ``cache_dir`` (:func:`flightlab.analysis.replay_cache.cached_replay`), where
    the report finds it too."""
    table = flight.table(rate_hz)
    mask = window.mask(table, flight.meta.modes)
    out: dict[str, float] = {}
    if all(c in table for c in MOTORS) and mask.sum() >= 16:
        out.update(command_chattering(table["t"].to_numpy()[mask], table[list(MOTORS)].to_numpy()[mask]))
    name = flight.meta.controller
    surface = controller(name).sliding_surface if name in NAMES else None
    if surface is None or not all(c in table for c in STATE_COLUMNS):
        return out
    from flightlab.analysis.replay_cache import cached_replay
    from flightlab.control.gains import load_gains

    gains = flight.meta.info.get("flightlab_gains") or controller(name).default_gains
    signal, field = surface
    try:
        phi = float(reduce(getattr, field.split("."), load_gains(gains)))
        s = cached_replay(flight, name, cache_dir, gains, rate_hz).table[signal].to_numpy()
    except FlightlabError:
        return out
    out.update(sliding_regime(s[mask], phi, rate_hz))
    return out
