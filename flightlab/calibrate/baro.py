"""Barometer noise (rest and hover: the hover one holds the prop wash) and drift against GPS height.

Noise is the first-difference estimate ``std(diff(h)) / sqrt(2)``, blind to slow motion; its
interval is chi-squared with 2/3 of the sample count as degrees of freedom (the efficiency of a
difference estimator of white noise). Drift is the slope of baro minus GPS altitude over the
flight, its interval widened for the residuals' lag-1 autocorrelation.
"""
from __future__ import annotations

import numpy as np

from flightlab.calibrate.allan import chi2_interval
from flightlab.calibrate.quantity import Quantity, Unsupported
from flightlab.calibrate.segments import Segment, longest, seconds
from flightlab.io.ulog.topics import RawTopics


def difference_noise(x: np.ndarray) -> tuple[float, tuple[float, float]]:
    """White noise sigma of ``x`` from its first differences, with its 95 % interval."""
    d = np.diff(x)
    var = float(np.var(d) / 2.0)
    lo, hi = chi2_interval(np.array([var]), np.array([max(2.0 * (len(d) - 1) / 3.0, 1.0)]))
    return float(np.sqrt(var)), (float(np.sqrt(lo[0])), float(np.sqrt(hi[0])))


def gps_altitude(gps: dict[str, np.ndarray]) -> np.ndarray:
    """GPS altitude MSL [m] (``altitude_msl_m``, or ``alt`` [mm] in older logs)."""
    return np.asarray(gps["altitude_msl_m"], float) if "altitude_msl_m" in gps else np.asarray(gps["alt"], float) * 1e-3


def baro_model(raw: RawTopics, segments: list[Segment]) -> list[Quantity | Unsupported]:
    """Baro noise at rest, in hover (written to the campaign), and drift."""
    air = raw.table("vehicle_air_data")
    if air is None:
        return [Unsupported("baro noise", raw.source, "no vehicle_air_data", "baro.noise"),
                Unsupported("baro drift", raw.source, "no vehicle_air_data", "baro.drift")]
    t, h = seconds(air), np.asarray(air["baro_alt_meter"], float)
    out: list[Quantity | Unsupported] = []
    for kinds, name, key in ((("rest", "rest-armed"), "baro noise at rest", None), (("hover",), "baro noise in hover", "baro.noise")):
        seg = longest(segments, *kinds)
        if seg is None or seg.mask(t).sum() < 20:
            out.append(Unsupported(name, raw.source, f"no {' or '.join(kinds)} segment with 20 baro samples", key))
            continue
        sigma, ci = difference_noise(h[seg.mask(t)])
        out.append(Quantity(name, sigma, ci, "m", f"{seg.label()}, vehicle_air_data.baro_alt_meter", key))
    gps = raw.table("vehicle_gps_position")
    air_seg = [s for s in segments if s.kind in ("hover", "manoeuvre")]
    if gps is None or not air_seg:
        out.append(Unsupported("baro drift", raw.source, "no GPS height to compare with" if gps is None else "no flight",
                               "baro.drift"))
        return out
    start, end = min(s.start for s in air_seg), max(s.end for s in air_seg)
    tg = seconds(gps)
    use = (tg >= start) & (tg < end) & (np.asarray(gps.get("fix_type", np.full(len(tg), 3))) >= 3)
    if use.sum() < 20:
        out.append(Unsupported("baro drift", raw.source, "fewer than 20 GPS fixes in flight", "baro.drift"))
        return out
    diff = np.interp(tg[use], t, h) - gps_altitude(gps)[use]
    slope, se = trend(tg[use], diff)
    out.append(Quantity("baro drift", slope, (slope - 1.96 * se, slope + 1.96 * se), "m/s",
                        f"{raw.source.split('/')[-1]} flight {start:.1f}-{end:.1f} s, baro minus GPS altitude",
                        "baro.drift"))
    return out


def trend(t: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Least-squares slope of ``y`` over ``t`` and its standard error, widened for lag-1 autocorrelation."""
    a = np.column_stack([t - t.mean(), np.ones(len(t))])
    coef, *_ = np.linalg.lstsq(a, y, rcond=None)
    r = y - a @ coef
    r1 = float(np.corrcoef(r[:-1], r[1:])[0, 1]) if len(r) > 3 and np.std(r) > 0 else 0.0
    r1 = min(max(r1, 0.0), 0.99)
    se = np.sqrt(np.sum(r * r) / (len(t) - 2) / np.sum((t - t.mean()) ** 2) * (1 + r1) / (1 - r1))
    return float(coef[0]), float(se)
