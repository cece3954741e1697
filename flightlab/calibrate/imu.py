"""IMU noise from rest segments (Allan deviation) and the vibration spectrum in flight.

``sensor_combined`` holds each logged sample as the mean over its integration interval
(``gyro_integral_dt``, set by IMU_INTEG_RATE); where the logger keeps one sample in k, the
series' white part has the variance of a ``dt_int`` mean, not a ``dt_log`` one, so the fitted
density is scaled by ``sqrt(dt_int / dt_log)``. The random walk is unaffected.
"""
from __future__ import annotations

import numpy as np
from scipy import signal

from flightlab.calibrate.allan import allan_deviation, noise_terms
from flightlab.calibrate.quantity import Quantity, Unsupported
from flightlab.calibrate.segments import Segment, longest, seconds
from flightlab.io.ulog.topics import RawTopics

SENSORS = {"gyro": ("gyro_rad", "gyro_integral_dt", "imu.gyro_density", "imu.gyro_bias_walk",
                    "rad/s/sqrt(Hz)", "rad/s^2/sqrt(Hz)", "rad/s"),
           "accelerometer": ("accelerometer_m_s2", "accelerometer_integral_dt", "imu.accel_density",
                             "imu.accel_bias_walk", "m/s^2/sqrt(Hz)", "m/s^3/sqrt(Hz)", "m/s^2")}
"""Per sensor: field, integration-interval field, campaign keys, units of density, walk and bias."""

BIAS_TOPIC = {"gyro": "gyro_bias", "accelerometer": "accel_bias"}


def _integration_interval(table: dict[str, np.ndarray], field: str) -> float:
    dt = float(np.median(table[field]))
    return dt * 1e-6 if dt > 1.0 else dt  # microseconds from PX4 v1.10, seconds before


def imu_noise(raw: RawTopics, segments: list[Segment]) -> list[Quantity | Unsupported]:
    """Noise density, random walk and bias instability of gyro and accelerometer (mean over the axes)."""
    imu = raw.table("sensor_combined")
    rest = longest(segments, "rest", "rest-armed")
    if imu is None or rest is None:
        why = "no sensor_combined" if imu is None else "no rest segment (vehicle_land_detected)"
        return [Unsupported(f"{s} noise", raw.source, why, SENSORS[s][2]) for s in SENSORS]
    t = seconds(imu)
    inside = rest.mask(t)
    out: list[Quantity | Unsupported] = []
    dt_log = float(np.median(np.diff(t[inside]))) if inside.sum() > 1 else 0.0
    if inside.sum() < 64:
        return [Unsupported(f"{s} noise", raw.source, f"rest {rest.label()} holds {int(inside.sum())} IMU samples "
                            "(64 needed)", SENSORS[s][2]) for s in SENSORS]
    armed = " (motors idling: an upper bound)" if rest.kind == "rest-armed" else ""
    for sensor, (field, dt_field, key_n, key_k, unit_n, unit_k, unit_b) in SENSORS.items():
        scale = np.sqrt(min(_integration_interval(imu, dt_field), dt_log) / dt_log)
        devs = [allan_deviation(np.asarray(imu[f"{field}[{a}]"], float)[inside], dt_log) for a in range(3)]
        terms = [noise_terms(d) for d in devs]
        src = f"{rest.label()}, sensor_combined.{field}, {dt_log * 1e3:.1f} ms samples{armed}"
        mean = lambda v: float(np.mean(v))  # noqa: E731
        out.append(Quantity(f"{sensor} noise density", scale * mean([x.density for x in terms]),
                            (scale * mean([x.density_ci[0] for x in terms]), scale * mean([x.density_ci[1] for x in terms])),
                            unit_n, src, key_n, "<=" if armed else ""))
        if all(x.walk_ci[0] > 0 for x in terms):
            out.append(Quantity(f"{sensor} bias random walk", mean([x.walk for x in terms]),
                                (mean([x.walk_ci[0] for x in terms]), mean([x.walk_ci[1] for x in terms])),
                                unit_k, src, key_k))
        else:  # white noise dominates every tau: avar >= K^2 tau / 3 at the longest tau bounds K
            bound = mean([np.sqrt(3.0 / d.tau[-1]) * d.high[-1] for d in devs])
            why = f"not resolved on a {rest.duration:.1f} s rest (white noise dominates every tau)"
            out.append(Quantity(f"{sensor} bias random walk", bound, (0.0, bound), unit_k,
                                f"{src}; {why}, bound from the longest tau", bound="<="))
            out.append(Unsupported(f"{sensor} bias random walk", raw.source, why, key_k))
        resolved = [x.bias_instability for x in terms if x.bias_instability is not None]
        if rest.kind == "rest" and len(resolved) == 3:
            out.append(Quantity(f"{sensor} bias instability", mean(resolved), (min(resolved), max(resolved)), unit_b, src))
            continue
        tau = max(x.tau_min for x in terms)
        bound = _bias_drift(raw, sensor)
        why = (f"not identifiable: the rest lasts {rest.duration:.1f} s, under 10x the deviation's minimum at "
               f"{tau:.2f} s" if rest.kind == "rest" else "not identifiable: no disarmed rest")
        if bound is None:
            out.append(Unsupported(f"{sensor} bias instability", raw.source, why + "; no estimator_sensor_bias"))
        else:
            out.append(Quantity(f"{sensor} bias instability", bound, (0.0, bound), unit_b,
                                f"{why}; bound: estimator_sensor_bias.{BIAS_TOPIC[sensor]} drift over the log",
                                bound="<="))
    return out


def _bias_drift(raw: RawTopics, sensor: str) -> float | None:
    bias = raw.table("estimator_sensor_bias")
    if bias is None or len(bias["timestamp"]) < 2:
        return None
    b = np.column_stack([np.asarray(bias[f"{BIAS_TOPIC[sensor]}[{a}]"], float) for a in range(3)])
    return float(np.max(np.ptp(b, axis=0)))


def vibration(raw: RawTopics, segments: list[Segment]) -> list[Quantity | Unsupported]:
    """Accelerometer vibration in hover: RMS above 5 Hz and the spectrum's peak frequency."""
    imu = raw.table("sensor_combined")
    hover = [s for s in segments if s.kind == "hover"]
    if imu is None or not hover:
        return [Unsupported("vibration", raw.source, "no hover segment" if imu is not None else "no sensor_combined")]
    t = seconds(imu)
    dt = float(np.median(np.diff(t)))
    if dt > 0.02:
        return [Unsupported("vibration", raw.source, f"sensor_combined logged every {dt * 1e3:.0f} ms (50 Hz needed)")]
    seg = max(hover, key=lambda s: s.duration)
    inside = seg.mask(t)
    acc = np.column_stack([np.asarray(imu[f"accelerometer_m_s2[{a}]"], float)[inside] for a in range(3)])
    f, p = signal.welch(acc, fs=1.0 / dt, axis=0, nperseg=min(256, len(acc)))
    total = p.sum(axis=1)
    band = f > 5.0
    rms = float(np.sqrt(np.sum(total[band]) * (f[1] - f[0])))
    peak = float(f[band][np.argmax(total[band])])
    src = f"{seg.label()}, sensor_combined accelerometer, Welch PSD"
    return [Quantity("vibration RMS above 5 Hz", rms, (rms, rms), "m/s^2", src),
            Quantity("vibration peak frequency", peak, (peak, peak), "Hz", src)]
