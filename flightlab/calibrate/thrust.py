"""Hover thrust, and the rotational model: torque effectiveness and motor time constant per axis.

Hover thrust is ``hover_thrust_estimate.hover_thrust`` where valid in hover (interval: the
estimator's own variance), else the mean collective motor command in hover. The rotational model
per axis is ``alpha = B lag_tau(u(t - D)) + c``: the normalised torque setpoint ``u``
(``vehicle_torque_setpoint``), delayed by ``D`` (the rate loop's zero-order hold, the gyro
low-pass's group delay and computation, fitted on a 1 ms grid, linear interpolation between
samples) through a first-order motor lag ``tau``, plus a constant (trim torque); the measured
angular acceleration is the time derivative of the logged ``vehicle_angular_velocity.xyz``.
Every third 5 s block is held out
before fitting; the figure is the R^2 of the free run on those blocks (the torque setpoint alone,
no measured rate). Intervals: a bootstrap over the fitting blocks, widened to every delay (and
its B and tau) whose residual the data cannot tell from the best: delay and lag trade off.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from scipy import optimize, signal

from flightlab.calibrate.allan import chi2_interval
from flightlab.calibrate.gps import effective_dof
from flightlab.calibrate.quantity import ModelFit, Quantity, Unsupported
from flightlab.calibrate.segments import Segment, held, seconds
from flightlab.io.ulog.topics import RawTopics
from flightlab.vehicle import Vehicle

NOMINAL_HOVER = Vehicle().hover_thrust / Vehicle().thrust_max
"""Hover thrust of the simulator's nominal vehicle, m g / (4 thrust_max) = 0.319 (docs/simulator.md)."""

NOMINAL_EFFECTIVENESS = tuple(t / i for t, i in zip(
    (*[Vehicle().max_torques()[0]] * 2, Vehicle().max_torques()[1]), (Vehicle().ixx, Vehicle().iyy, Vehicle().izz)))
"""Angular acceleration per unit torque setpoint of the nominal vehicle [rad/s^2]: the simulator's
bs-smc and pd logs normalise torque by :meth:`~flightlab.vehicle.Vehicle.max_torques` (its px4
logs, like PX4's, by the allocator's normalisation: docs/simulator.md)."""

AXES = ("roll", "pitch", "yaw")
TAU_RANGE = (0.002, 0.2)
"""Motor time constants searched [s]."""
DELAYS = np.arange(0.0, 0.0401, 0.001)
"""Pure delays searched [s]: zero-order hold of the rate loop, gyro filter, computation."""
R2_MIN = 0.5
"""Held-out R^2 (roll and pitch) below which the rotational model sets nothing in the campaign."""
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
                     "-", src + f"; nominal hover thrust {NOMINAL_HOVER:.4f}", "vehicle.mass_ratio")]


def _lag(u: np.ndarray, dt: float, tau: float) -> np.ndarray:
    """``u`` through a first-order lag of time constant ``tau`` [s], sampled every ``dt`` [s]: the
    exact discretisation (pole exp(-dt / tau)) of an input ``u[k]`` held over the interval that
    ends at sample k; a command that applies from sample k on reaches the output one sample later,
    which the fitted pure delay takes up."""
    a = -math.expm1(-dt / tau)
    return signal.lfilter([a], [1.0, a - 1.0], u, zi=[u[0] * (1 - a)])[0]


def _fit_axis(u, alpha, fit, dt):
    """(residual, B, tau, the model's regressor, offset) of the best lag: alpha = B x + c."""

    def model(tau):
        x = _lag(u, dt, tau)
        a = np.column_stack([x[fit], np.ones(int(fit.sum()))])
        (b, c), *_ = np.linalg.lstsq(a, alpha[fit], rcond=None)
        return float(np.mean((alpha[fit] - a @ (b, c)) ** 2)), float(b), x, float(c)

    grid = np.geomspace(*TAU_RANGE, 12)
    k = int(np.argmin([model(tau)[0] for tau in grid]))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
    tau = float(optimize.minimize_scalar(lambda v: model(v)[0], bounds=(lo, hi), method="bounded",
                                         options={"xatol": 1e-4}).x)
    r, b, x, c = model(tau)
    return r, b, tau, x, c


def rotational_model(raw: RawTopics, segments: list[Segment], seed: int = 0
                     ) -> list[Quantity | Unsupported | ModelFit]:
    """Torque effectiveness and motor time constant per axis, the held-out free-run R^2, and each
    axis' measured and predicted angular acceleration (:class:`ModelFit`, the model-error figure)."""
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
    block = ((t - t[0]) // BLOCK).astype(int)
    held_out = block % 3 == 2
    fit = ~held_out
    name = Path(raw.source).name
    src = (f"{name} flight {t[0]:.1f}-{t[-1]:.1f} s, vehicle_torque_setpoint -> d/dt vehicle_angular_velocity.xyz, "
           f"held out: every third {BLOCK:.0f} s block")
    rng = np.random.default_rng(seed)
    fit_blocks = np.unique(block[fit])
    out: list[Quantity | Unsupported | ModelFit] = []
    evidence: list[ModelFit] = []
    for a, axis in enumerate(AXES):
        u0 = held(t, torque, f"xyz[{a}]").astype(float)
        alpha = np.interp(t, tr, np.gradient(np.asarray(rate[f"xyz[{a}]"], float), tr))
        fits = [(_fit_axis(np.interp(t - d, t, u0), alpha, fit, dt), d) for d in DELAYS]
        (best, b, tau, x, c), delay = min(fits, key=lambda f: f[0][0])
        u = np.interp(t - delay, t, u0)
        # delays the data cannot tell from the best (residual within its chi-squared bound)
        bound = chi2_interval(np.array([1.0]), np.array([effective_dof(alpha[fit] - b * x[fit] - c)]))[1][0]
        near = [f for f in fits if f[0][0] <= best * bound]
        boot = []
        for _ in range(30):
            pick = rng.choice(fit_blocks, len(fit_blocks))
            mask = np.concatenate([np.flatnonzero(block == k) for k in pick])
            sel = np.zeros(len(t), bool)
            sel[mask] = True
            boot.append(_fit_axis(u, alpha, sel, dt)[1:3])
        boot = np.array(boot)
        (b_lo, tau_lo), (b_hi, tau_hi) = np.quantile(boot, 0.025, axis=0), np.quantile(boot, 0.975, axis=0)
        b_lo, b_hi = min(b_lo, *(f[0][1] for f in near)), max(b_hi, *(f[0][1] for f in near))
        tau_lo, tau_hi = min(tau_lo, *(f[0][2] for f in near)), max(tau_hi, *(f[0][2] for f in near))
        d_lo, d_hi = min(f[1] for f in near), max(f[1] for f in near)
        predicted = b * x + c
        resid = alpha[held_out] - predicted[held_out]
        r2 = float(1.0 - np.sum(resid ** 2) / np.sum((alpha[held_out] - alpha[held_out].mean()) ** 2))
        evidence.append(ModelFit(raw.source, axis, t, alpha, predicted, held_out, r2))
        out.append(Quantity(f"{axis} torque effectiveness", b, (float(b_lo), float(b_hi)), "rad/s^2 per unit torque", src))
        out.append(Quantity(f"{axis} motor time constant", tau, (float(tau_lo), float(tau_hi)), "s", src))
        out.append(Quantity(f"{axis} pure delay", delay, (d_lo, d_hi), "s", src + " (grid of 1 ms)"))
        out.append(Quantity(f"{axis} held-out free-run R^2", r2, (r2, r2), "-", src))
    by = {q.name: q for q in out}
    r2 = min(by[f"{axis} held-out free-run R^2"].value for axis in AXES[:2])
    if r2 < R2_MIN:
        reason = f"the rotational model explains too little of the held-out blocks (R^2 {r2:.2f} < {R2_MIN})"
        return out + evidence + [Unsupported("inertia ratio", raw.source, reason, "vehicle.inertia_ratio"),
                                 Unsupported("motor time constant", raw.source, reason, "vehicle.motor_tau")]
    roll_pitch = [by[f"{axis} torque effectiveness"] for axis in AXES[:2]]
    if all(q.value > 0 and q.ci[0] > 0 for q in roll_pitch):
        ratio = [NOMINAL_EFFECTIVENESS[0] / q.value for q in roll_pitch]
        out.append(Quantity("inertia ratio over the nominal vehicle (from roll and pitch)", float(np.mean(ratio)),
                            (min(NOMINAL_EFFECTIVENESS[0] / q.ci[1] for q in roll_pitch),
                             max(NOMINAL_EFFECTIVENESS[0] / q.ci[0] for q in roll_pitch)), "-",
                            src + f"; nominal effectiveness {NOMINAL_EFFECTIVENESS[0]:.0f} over the identified one",
                            "vehicle.inertia_ratio"))
    taus = [by[f"{axis} motor time constant"] for axis in AXES[:2]]
    out.append(Quantity("motor time constant (roll and pitch)", float(np.mean([q.value for q in taus])),
                        (min(q.ci[0] for q in taus), max(q.ci[1] for q in taus)), "s", src, "vehicle.motor_tau"))
    return out + evidence
