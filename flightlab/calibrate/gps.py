"""GPS noise from the estimator's innovations, the correlation time of its slow error as a lower
bound, and the GPS delay from GPS velocity against the fused (present-time) velocity.

EKF2 fuses GPS, so GPS against the fused position is circular; innovations (measurement minus
the prediction of the delayed horizon) are not. Their spread bounds the GPS noise from above (it
holds the state's uncertainty too). Newer logs: ``estimator_innovations`` and
``estimator_innovation_variances``; older ones: ``ekf2_innovations.vel_pos_innov[0..5]``
(velocity N E D, position N E D). A sample counts where the innovation is non-zero (fused).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from flightlab.calibrate.allan import chi2_interval
from flightlab.calibrate.quantity import Quantity, Unsupported
from flightlab.calibrate.segments import Segment, seconds
from flightlab.io.ulog.topics import RawTopics

NEW = {"position": ("gps_hpos[0]", "gps_hpos[1]"), "vertical position": ("gps_vpos",),
       "velocity": ("gps_hvel[0]", "gps_hvel[1]"), "vertical velocity": ("gps_vvel",)}
OLD = {"position": ("vel_pos_innov[3]", "vel_pos_innov[4]"), "vertical position": ("vel_pos_innov[5]",),
       "velocity": ("vel_pos_innov[0]", "vel_pos_innov[1]"), "vertical velocity": ("vel_pos_innov[2]",)}
KEYS = {"position": ("gps.jitter", "m"), "vertical position": ("gps.jitter_down", "m"),
        "velocity": ("gps.velocity_noise", "m/s"), "vertical velocity": ("gps.velocity_noise_down", "m/s")}
"""Innovation groups -> campaign key and unit."""

GATE = 5.0
"""Innovation gate [SD] (EKF2_GPS_P_GATE, EKF2_GPS_V_GATE defaults)."""

DELAYS = np.arange(0.0, 0.4001, 0.005)
"""Candidate GPS delays [s]."""


def _innovations(raw: RawTopics):
    new = raw.table("estimator_innovations")
    if new is not None and "gps_hpos[0]" in new:
        return "estimator_innovations", new, raw.table("estimator_innovation_variances"), NEW, ""
    old = raw.table("ekf2_innovations")
    if old is not None:
        return "ekf2_innovations", old, old, OLD, "vel_pos_innov_var"
    return None


def _fused(innov: dict, var: dict | None, fields: tuple[str, ...], old_var: str) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
    """The innovations of ``fields`` (samples x fields), their variances (None where not logged)
    and which samples were fused: non-zero, finite and, where variances are logged, within
    EKF2's gate."""
    def var_field(f: str) -> str:
        return f.replace("vel_pos_innov", old_var) if old_var else f

    x = np.column_stack([np.asarray(innov[f], float) for f in fields])
    fused = np.all(x != 0.0, axis=1) & np.all(np.isfinite(x), axis=1)
    s2 = None
    if var is not None and all(var_field(f) in var for f in fields):
        s2 = np.column_stack([np.asarray(var[var_field(f)], float) for f in fields])
        # EKF2's gate (EKF2_GPS_P_GATE, 5 SD): innovations outside it were not fused
        fused &= np.all(s2 > 0, axis=1) & np.all(x * x <= GATE ** 2 * np.where(s2 > 0, s2, 0.0), axis=1)
    return x, s2, fused


def innovation_samples(raw: RawTopics, group: str, start: float, end: float) -> tuple[np.ndarray, np.ndarray | None] | None:
    """The fused innovations of ``group`` (a key of :data:`NEW`, or ``baro``: the barometer's, newer
    logs only) in [start, end] [s since boot], flattened over its fields, and their variances
    (None where not logged); None where the log has no innovations of that group."""
    found = _innovations(raw)
    if found is None or (group == "baro" and found[3] is OLD):
        return None
    topic, innov, var, groups, old_var = found
    fields = ("baro_vpos",) if group == "baro" else groups[group]
    if not all(f in innov for f in fields):
        return None
    x, s2, fused = _fused(innov, var, fields, old_var)
    t = seconds(innov)
    fused &= (t >= start) & (t < end)
    return x[fused].ravel(), None if s2 is None else s2[fused].ravel()


def effective_dof(x: np.ndarray) -> float:
    """Sample count shrunk by the lag-1 autocorrelation: n (1 - r1) / (1 + r1)."""
    r1 = float(np.corrcoef(x[:-1], x[1:])[0, 1]) if len(x) > 3 and np.std(x) > 0 else 0.0
    r1 = min(max(r1, 0.0), 0.99)
    return max(len(x) * (1 - r1) / (1 + r1), 1.0)


def efold_time(t: np.ndarray, x: np.ndarray) -> float:
    """First lag [s] where the autocorrelation of ``x`` (uniformly sampled at ``t``) drops below 1/e; the span if never."""
    x = x - x.mean()
    acf = np.correlate(x, x, "full")[len(x) - 1:] / np.dot(x, x)
    below = np.flatnonzero(acf < np.exp(-1.0))
    dt = float(np.median(np.diff(t)))
    return float(below[0] * dt) if len(below) else float(t[-1] - t[0])


def gps_model(raw: RawTopics, segments: list[Segment]) -> list[Quantity | Unsupported]:
    """GPS noise per group, normalised innovation std, slow-error correlation time (lower bound), delay."""
    found = _innovations(raw)
    name = Path(raw.source).name
    if found is None:
        return [Unsupported(f"GPS {g} noise", raw.source, "no estimator_innovations or ekf2_innovations", KEYS[g][0])
                for g in NEW] + [gps_delay(raw, segments)]
    topic, innov, var, groups, old_var = found
    t = seconds(innov)
    out: list[Quantity | Unsupported] = []
    for group, fields in groups.items():
        key, unit = KEYS[group]
        if not all(f in innov for f in fields):
            out.append(Unsupported(f"GPS {group} noise", raw.source, f"{topic} has no {', '.join(fields)}", key))
            continue
        x, s2, fused = _fused(innov, var, fields, old_var)
        if fused.sum() < 20:
            out.append(Unsupported(f"GPS {group} noise", raw.source, f"GPS not fused ({topic}: {int(fused.sum())} "
                                   "non-zero innovations within the gate)", key))
            continue
        xs = x[fused]
        dof = sum(effective_dof(c) for c in xs.T)
        v = float(np.mean(xs ** 2))
        lo, hi = chi2_interval(np.array([v]), np.array([dof]))
        src = f"{name} {t[fused][0]:.1f}-{t[fused][-1]:.1f} s, {topic} {', '.join(fields)}"
        out.append(Quantity(f"GPS {group} noise (innovation RMS)", np.sqrt(v), (float(np.sqrt(lo[0])), float(np.sqrt(hi[0]))),
                            unit, src, key, "<="))
        if s2 is not None:
            z = float(np.sqrt(np.mean(xs ** 2 / s2[fused])))
            out.append(Quantity(f"GPS {group} normalised innovation std", z, (z, z), "-",
                                src + " over the logged innovation variances"))
        if group == "position":
            tau = min(efold_time(t[fused], c) for c in xs.T)
            out.append(Quantity("GPS slow-error correlation time", tau, (tau, np.inf), "s",
                                src + f": 1/e time of the innovations' autocorrelation; a {t[fused][-1] - t[fused][0]:.0f} s "
                                "log cannot show 60-300 s, so a lower bound (the campaign keeps its range)", bound=">="))
    out.append(gps_delay(raw, segments))
    return out


def gps_delay(raw: RawTopics, segments: list[Segment]) -> Quantity | Unsupported:
    """The lag of GPS velocity behind ``vehicle_local_position`` velocity that fits best in manoeuvres.

    The interval holds the lags whose residual mean square is within its chi-squared 95 % bound
    of the best (degrees of freedom shrunk for autocorrelation).
    """
    gps, lpos = raw.table("vehicle_gps_position"), raw.table("vehicle_local_position")
    moving = [s for s in segments if s.kind == "manoeuvre"]
    if gps is None or lpos is None or not moving:
        why = "no vehicle_gps_position" if gps is None else "no vehicle_local_position" if lpos is None else "no manoeuvre"
        return Unsupported("GPS delay", raw.source, why, "gps.delay")
    tg, tl = seconds(gps), seconds(lpos)
    use = np.zeros(len(tg), bool)
    for s in moving:
        use |= s.mask(tg)
    use &= (tg - DELAYS[-1] > tl[0]) & (tg < tl[-1])
    if use.sum() < 30:
        return Unsupported("GPS delay", raw.source, f"{int(use.sum())} GPS samples in manoeuvres (30 needed)", "gps.delay")
    meas = np.column_stack([np.asarray(gps[k], float)[use] for k in ("vel_n_m_s", "vel_e_m_s", "vel_d_m_s")])
    lv = [np.asarray(lpos[k], float) for k in ("vx", "vy", "vz")]
    ms = np.array([np.mean((meas - np.column_stack([np.interp(tg[use] - d, tl, v) for v in lv])) ** 2) for d in DELAYS])
    best = int(np.argmin(ms))
    if best in (0, len(DELAYS) - 1) and DELAYS[best] > 0:
        return Unsupported("GPS delay", raw.source, f"the best lag is the search limit {DELAYS[best]:.2f} s: "
                           "GPS velocity does not follow the fused velocity", "gps.delay")
    resid = (meas - np.column_stack([np.interp(tg[use] - DELAYS[best], tl, v) for v in lv])).ravel()
    dof = effective_dof(resid)
    _, hi = chi2_interval(np.array([1.0]), np.array([dof]))
    inside = DELAYS[ms <= ms[best] * hi[0]]
    return Quantity("GPS delay", float(DELAYS[best]), (float(inside.min()), float(inside.max())), "s",
                    f"{Path(raw.source).name} manoeuvres, vehicle_gps_position velocity against vehicle_local_position",
                    "gps.delay")
