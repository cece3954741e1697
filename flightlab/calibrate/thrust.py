"""Hover thrust, and the rotational model: torque effectiveness and motor time constant per axis.

Hover thrust is ``hover_thrust_estimate.hover_thrust`` where valid in hover (interval: the
estimator's own variance), else the mean collective motor command in hover. The rotational model
per axis is ``alpha = B lag_tau(u)``: the normalised torque setpoint ``u``
(``vehicle_torque_setpoint``) through a first-order motor lag ``tau`` and the gyro's
``IMU_DGYRO_CUTOFF`` 2nd-order low-pass, plus a constant (trim torque); the measured angular
acceleration is the time derivative of the logged ``vehicle_angular_velocity.xyz`` (filtered at
``IMU_GYRO_CUTOFF``). Every third 5 s block is held out
before fitting; the figure is the R^2 of the free run on those blocks (the torque setpoint alone,
no measured rate). Intervals: a bootstrap over the fitting blocks.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy import signal

from flightlab.calibrate.quantity import Quantity, Unsupported
from flightlab.calibrate.segments import Segment, held, seconds
from flightlab.io.ulog.topics import RawTopics

NOMINAL_HOVER = 0.3188
"""Hover thrust of the simulator's nominal vehicle, m g / (4 thrust_max) (docs/simulator.md)."""

NOMINAL_EFFECTIVENESS = (2.0 * 0.275 * 10.0 / 0.0023, 2.0 * 0.275 * 10.0 / 0.0023, 4 * 0.0162 * 10.0 / 0.0054)
"""Angular acceleration per unit normalised torque of the nominal vehicle [rad/s^2]: 2 arm
thrust_max / I for roll and pitch, 4 yaw_per_newton thrust_max / I_zz for yaw."""

AXES = ("roll", "pitch", "yaw")
TAUS = np.arange(0.005, 0.2001, 0.005)
"""Candidate motor time constants [s]."""
BLOCK = 5.0
"""Block length of the hold-out [s]."""


def hover_thrust(raw: RawTopics, segments: list[Segment]) -> list[Quantity | Unsupported]:
    """Hover thrust (normalised) and its campaign mass ratio over the nominal vehicle's."""
    hover = [s for s in segments if s.kind == "hover"]
    if not hover:
        return [Unsupported("hover thrust", raw.source, "no hover segment", "vehicle.mass_ratio")]
    hte = raw.table("hover_thrust_estimate")
    name = Path(raw.source).name
    if hte is not None:
        t = seconds(hte)
        use = np.zeros(len(t), bool)
        for s in hover:
            use |= s.mask(t)
        use &= np.asarray(hte["valid"]).astype(bool)
        if use.sum() >= 5:
            h = float(np.mean(np.asarray(hte["hover_thrust"], float)[use]))
            sd = float(np.sqrt(np.mean(np.asarray(hte["hover_thrust_var"], float)[use])))
            return _hover(h, (h - 1.96 * sd, h + 1.96 * sd), f"{name} hover ({len(hover)} segments), hover_thrust_estimate")
    motors = raw.table("actuator_motors")
    field = "control[{}]"
    if motors is None:
        motors = raw.table("actuator_controls_0")
        if motors is None:
            return [Unsupported("hover thrust", raw.source, "no hover_thrust_estimate, actuator_motors or "
                                "actuator_controls_0", "vehicle.mass_ratio")]
        u = np.asarray(motors["control[3]"], float)
    else:
        u = np.mean([np.asarray(motors[field.format(i)], float) for i in range(4)], axis=0)
    t = seconds(motors)
    use = np.zeros(len(t), bool)
    for s in hover:
        use |= s.mask(t)
    x = u[use]
    if len(x) < 10:
        return [Unsupported("hover thrust", raw.source, "fewer than 10 motor samples in hover", "vehicle.mass_ratio")]
    h, se = float(np.mean(x)), float(np.std(x) / np.sqrt(max(len(x) / 10.0, 1.0)))
    return _hover(h, (h - 1.96 * se, h + 1.96 * se), f"{name} hover, mean collective motor command")


def _hover(h: float, ci: tuple[float, float], src: str) -> list[Quantity]:
    return [Quantity("hover thrust", h, ci, "normalised", src),
            Quantity("thrust-to-weight", 1.0 / h, (1.0 / ci[1], 1.0 / ci[0]), "-", src + " (linear thrust curve)"),
            Quantity("mass ratio over the nominal vehicle", h / NOMINAL_HOVER, (ci[0] / NOMINAL_HOVER, ci[1] / NOMINAL_HOVER),
                     "-", src + f"; nominal hover thrust {NOMINAL_HOVER}", "vehicle.mass_ratio")]


def _lag(u: np.ndarray, dt: float, tau: float) -> np.ndarray:
    a = dt / (tau + dt)
    return signal.lfilter([a], [1.0, a - 1.0], u, zi=[u[0] * (1 - a)])[0]


def _fit_axis(u, alpha, fit, dt, lowpass):
    """(residual, B, tau, the model's regressor, offset) of the best lag: alpha = B x + c."""
    best = None
    for tau in TAUS:
        x = signal.sosfilt(lowpass, _lag(u, dt, tau)) if lowpass is not None else _lag(u, dt, tau)
        a = np.column_stack([x[fit], np.ones(int(fit.sum()))])
        (b, c), *_ = np.linalg.lstsq(a, alpha[fit], rcond=None)
        r = float(np.mean((alpha[fit] - a @ (b, c)) ** 2))
        if best is None or r < best[0]:
            best = (r, float(b), float(tau), x, float(c))
    return best


def rotational_model(raw: RawTopics, segments: list[Segment], seed: int = 0) -> list[Quantity | Unsupported]:
    """Torque effectiveness and motor time constant per axis, and the held-out free-run R^2."""
    rate, torque = raw.table("vehicle_angular_velocity"), raw.table("vehicle_torque_setpoint")
    flying = [s for s in segments if s.kind in ("hover", "manoeuvre")]
    if rate is None or torque is None or not flying:
        why = ("no vehicle_torque_setpoint" if torque is None else "no vehicle_angular_velocity" if rate is None
               else "no flight")
        return [Unsupported("rotational model", raw.source, why, "vehicle.inertia_ratio")]
    tr = seconds(rate)
    dt = float(np.median(np.diff(tr)))
    start, end = min(s.start for s in flying), max(s.end for s in flying)
    t = np.arange(max(start, tr[0]), min(end, tr[-1]), dt)
    if len(t) * dt < 3 * BLOCK:
        return [Unsupported("rotational model", raw.source, f"{len(t) * dt:.0f} s of flight (15 s needed)",
                            "vehicle.inertia_ratio")]
    cutoff = float(raw.parameters.get("IMU_DGYRO_CUTOFF", 0.0) or 0.0)
    lowpass = signal.butter(2, cutoff, fs=1.0 / dt, output="sos") if 0 < cutoff < 0.5 / dt else None
    block = ((t - t[0]) // BLOCK).astype(int)
    held_out = block % 3 == 2
    fit = ~held_out
    name = Path(raw.source).name
    src = (f"{name} flight {t[0]:.1f}-{t[-1]:.1f} s, vehicle_torque_setpoint -> d/dt vehicle_angular_velocity.xyz, "
           f"held out: every third {BLOCK:.0f} s block")
    rng = np.random.default_rng(seed)
    fit_blocks = np.unique(block[fit])
    out: list[Quantity | Unsupported] = []
    ratios = []
    for a, axis in enumerate(AXES):
        u = held(t, torque, f"xyz[{a}]").astype(float)
        alpha = np.interp(t, tr, np.gradient(np.asarray(rate[f"xyz[{a}]"], float), tr))
        _, b, tau, x, c = _fit_axis(u, alpha, fit, dt, lowpass)
        boot = []
        for _ in range(30):
            pick = rng.choice(fit_blocks, len(fit_blocks))
            mask = np.concatenate([np.flatnonzero(block == k) for k in pick])
            sel = np.zeros(len(t), bool)
            sel[mask] = True
            boot.append(_fit_axis(u, alpha, sel, dt, lowpass)[1:3])
        boot = np.array(boot)
        (b_lo, tau_lo), (b_hi, tau_hi) = np.quantile(boot, 0.025, axis=0), np.quantile(boot, 0.975, axis=0)
        resid = alpha[held_out] - b * x[held_out] - c
        r2 = float(1.0 - np.sum(resid ** 2) / np.sum((alpha[held_out] - alpha[held_out].mean()) ** 2))
        out.append(Quantity(f"{axis} torque effectiveness", b, (float(b_lo), float(b_hi)), "rad/s^2 per unit torque", src))
        out.append(Quantity(f"{axis} motor time constant", tau, (float(tau_lo), float(tau_hi)), "s", src))
        out.append(Quantity(f"{axis} held-out free-run R^2", r2, (r2, r2), "-", src))
        ratios.append(NOMINAL_EFFECTIVENESS[a] / b if b > 0 else np.nan)
    if all(np.isfinite(ratios)):
        out.append(Quantity("inertia ratio over the nominal vehicle (roll, pitch, yaw)", float(np.mean(ratios)),
                            (float(min(ratios)), float(max(ratios))), "-",
                            src + "; nominal effectiveness over the identified one, per axis", "vehicle.inertia_ratio"))
        taus = [q.value for q in out if q.name.endswith("motor time constant") and not q.name.startswith("yaw")]
        out.append(Quantity("motor time constant (roll and pitch)", float(np.mean(taus)), (min(taus), max(taus)), "s",
                            src, "vehicle.motor_tau"))
    return out
