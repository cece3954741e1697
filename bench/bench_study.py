"""`flightlab study`: the wind study from a clean flightlab cache, its resumption after a kill at
about half-way, the wind x GPS study, and the 200 simulated pairs behind the power check.

    python bench/bench_study.py [--out DIR] [--skip-gps]
    python bench/bench_study.py --pairs tests/data/power_pairs.csv

Default: (1) ``flightlab study wind`` (9 levels x 20 pairs x 2 controllers = 360 flights) in a
fresh process with an empty ``FLIGHTLAB_CACHE`` (the numba cache stays warm), timed whole
against the 90 s goal; (2) the same study into a new folder, killed (SIGKILL) once half of its
flights are committed, then run again: the second run must fly exactly the pairs the first did
not commit, and the two runs' rows must equal the uninterrupted run's; (3) ``flightlab study
wind-gps``; then the findings of both. ``--pairs`` flies 200 pairs of the paper-outdoor campaign
at 2 m/s mean wind (one study cell) and writes their metrics as CSV (the suite's power check).
"""
from __future__ import annotations

import argparse
import os
import resource
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
GOAL_S = 90.0
PAIRS_STUDY = """name = "power-pairs"
description = "200 pairs of paper-outdoor at 2 m/s mean wind: the power check's sample"
runs = 200
seed = 0
[controllers]
bs-smc = "default"
pd = "default"
[factors.wind]
quantity = "wind.mean_speed"
levels = [2.0]
"""


def study(name: str, out: Path, cache: Path, **popen) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(REPO), "FLIGHTLAB_CACHE": str(cache)}
    return subprocess.Popen([sys.executable, "-m", "flightlab", "study", name, "-o", str(out)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **popen)


def committed_rows(out: Path) -> int:
    from flightlab.analysis.dataset import RowStore

    try:
        return len(RowStore(out / "dataset", "controller").ids())
    except Exception:
        return 0


def children_cpu() -> float:
    """User + system time of the reaped child processes (a study and its workers) [s]."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def timed(name: str, out: Path) -> tuple[float, float, str]:
    """Wall and CPU time [s] of ``flightlab study NAME`` in a fresh process with an empty cache, and its stdout."""
    with tempfile.TemporaryDirectory() as cache:
        start, cpu = time.perf_counter(), children_cpu()
        proc = study(name, out, Path(cache))
        stdout, stderr = proc.communicate()
        wall, cpu = time.perf_counter() - start, children_cpu() - cpu
    if proc.returncode != 0:
        raise SystemExit(f"{name} failed: {stderr}")
    return wall, cpu, stdout


def pairs(target: Path) -> None:
    import pandas as pd

    from flightlab.study.run import fly_study
    from flightlab.study.spec import parse_study

    with tempfile.TemporaryDirectory() as folder:
        spec = parse_study(PAIRS_STUDY, "power-pairs")
        flown = fly_study(spec, Path(folder))
    frame = pd.DataFrame(flown.rows)
    columns = ["seed", "crashed", *(c for c in frame if c.startswith(("iae_", "chattering")))]
    wide = frame.pivot(index="seed", columns="controller", values=columns[1:])
    wide.columns = [f"{c}_{'a' if g == 'bs-smc' else 'b'}" for c, g in wide.columns]
    wide.reset_index().to_csv(target, index=False, float_format="%.6f")
    print(f"wrote {target}: {len(wide)} pairs in {flown.seconds:.1f} s")


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--out", type=Path, help="folder for the study folders (default: a temporary one)")
    parser.add_argument("--skip-gps", action="store_true")
    parser.add_argument("--pairs", type=Path, help="write the power check's 200 pairs to this CSV and stop")
    args = parser.parse_args()
    if args.pairs:
        pairs(args.pairs)
        return
    root = args.out or Path(tempfile.mkdtemp(prefix="bench-study-"))
    load = os.getloadavg()[0]
    wall, cpu, stdout = timed("wind", root / "wind")
    print(f"wind study, clean flightlab cache: {wall:.1f} s whole process (goal {GOAL_S:.0f} s: "
          f"{'met' if wall <= GOAL_S else 'MISSED'}), {cpu:.1f} s CPU of the study and its workers, "
          f"on {os.cpu_count()} CPUs at load average {load:.1f} -> {os.getloadavg()[0]:.1f}; {stdout.splitlines()[0]}")

    resumed = root / "wind-resumed"
    with tempfile.TemporaryDirectory() as cache:
        proc = study("wind", resumed, Path(cache), start_new_session=True)
        while proc.poll() is None and committed_rows(resumed) < 180:
            time.sleep(0.05)
        os.killpg(proc.pid, signal.SIGKILL)   # the study and its workers, as when its machine goes
        proc.communicate()
        kept = committed_rows(resumed)
        again = study("wind", resumed, Path(cache))
        stdout, stderr = again.communicate()
    first = stdout.splitlines()[0]
    import pandas as pd

    from flightlab.study.run import read_study_rows

    key = ["cell", "seed", "controller"]
    got = pd.DataFrame(read_study_rows(resumed)).sort_values(key).reset_index(drop=True)
    want = pd.DataFrame(read_study_rows(root / "wind")).sort_values(key).reset_index(drop=True)
    same = got.equals(want)
    flew = int(first.split("flew ")[1].split(" pairs")[0])
    print(f"killed at {kept} of 360 flights committed; the resumed run: {first}")
    print(f"  pairs flown twice: {flew + kept // 2 - 180}; rows equal to the uninterrupted run's: {'yes' if same else 'NO'}")
    print(stdout)
    if not args.skip_gps:
        wall, cpu, stdout = timed("wind-gps", root / "wind-gps")
        print(f"wind-gps study: {wall:.1f} s whole process, {cpu:.1f} s CPU")
        print(stdout)


if __name__ == "__main__":
    main()
