"""Calibrate every real ULog in the shared folder and print each identified quantity beside the
simulator's default (ratio identified / default). Rerun: python bench/bench_calibrate.py [FOLDER]
(default: $FLIGHTLAB_REAL_LOGS/ulog, else ../shared/real_logs/ulog beside the repository)."""
from __future__ import annotations

import os
import sys
import time
from pathlib import Path

from flightlab.calibrate.identify import calibrate_log
from flightlab.sim.sensors import SensorSpec

DEFAULTS = {"imu.gyro_density": SensorSpec.gyro_density, "imu.accel_density": SensorSpec.accel_density,
            "imu.gyro_bias_walk": SensorSpec.gyro_bias_walk, "imu.accel_bias_walk": SensorSpec.accel_bias_walk,
            "baro.noise": SensorSpec.baro_noise, "gps.jitter": SensorSpec.gps_jitter, "gps.delay": SensorSpec.gps_delay,
            "gps.velocity_noise": SensorSpec.gps_vel_noise, "gps.velocity_noise_down": SensorSpec.gps_vel_noise_down}


def main(folder: Path) -> None:
    for log in sorted(folder.glob("*.ulg")):
        start = time.perf_counter()
        r = calibrate_log(log)
        print(f"{log.name}{' (simulated)' if r.simulated else ''}: {time.perf_counter() - start:.1f} s")
        for q in r.quantities:
            ratio = f"  x{q.value / DEFAULTS[q.key]:.2g} of the default" if q.key in DEFAULTS and DEFAULTS[q.key] else ""
            print(f"  {q.name}: {q.bound}{q.value:.4g} {q.unit} [{q.ci[0]:.3g}, {q.ci[1]:.3g}]{ratio}")
        print(f"  {len(r.unsupported)} not supported: " + "; ".join(u.name for u in r.unsupported))


if __name__ == "__main__":
    shared = Path(os.environ.get("FLIGHTLAB_REAL_LOGS", Path(__file__).resolve().parents[2] / "shared" / "real_logs"))
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else shared / "ulog")
