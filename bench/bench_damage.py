"""Damaged ULogs: `flightlab info` on zero-filled and garbage regions costs what reading them costs.

Run:  python bench/bench_damage.py [FOLDER] [--scale S] [--keep DIR]
      (default $FLIGHTLAB_REAL_LOGS/ulog or ../shared/real_logs/ulog; S = 1 builds the full sizes below, 0.125 an eighth)

Inputs are built in a temporary folder from the largest real ULog (sparse files and streaming
writes, so the big ones take little disk and no memory to build):
1. zero tail: the log with 256 MiB of zero bytes appended (an SD card's preallocated space
   after a power loss);
2. gzip of zeros: a ``.ulg.gz`` of the file header and 1 GiB of zero bytes (about 1 MB);
3. zero region inside: 2 GiB of zero bytes between two messages of the data section, the
   rest of the log after it;
4. garbage inside: 256 MiB of random bytes between two messages, the rest after it.

Each case runs ``flightlab info`` in a fresh process; printed: wall time, the rate [MB/s] over
the damaged bytes (of the whole process, and of the time beyond ``info`` on the undamaged log:
what the damage costs), the child's peak resident set (ru_maxrss) and whether the load stayed
within the goal: <= 10 s and <= 2 x the decompressed size + 150 MiB (the stricter 2 x the
bytes of valid messages + 150 MiB is printed beside it, "strict").
"""
from __future__ import annotations

import argparse
import gzip
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

MIB = 1 << 20
GOAL_SECONDS = 10.0
GOAL_SLACK = 150 * MIB
REPO = Path(__file__).resolve().parent.parent


def message_boundary(data: bytes) -> int:
    """Offset of a message header halfway through the log's messages."""
    from flightlab.io.ulog.walk import walk

    offsets = walk(data, np.frombuffer(data, np.uint8), 16, len(data))[0]
    return int(offsets[len(offsets) // 2])


def write_zeros_between(target: Path, head: bytes, zeros: int, tail: bytes) -> None:
    """``head``, ``zeros`` zero bytes (a hole in a sparse file), ``tail``."""
    with open(target, "wb") as out:
        out.write(head)
        out.seek(zeros, os.SEEK_CUR)
        out.write(tail)
        out.truncate()


def write_random_between(target: Path, head: bytes, size: int, tail: bytes, seed: int = 7) -> None:
    rng = np.random.default_rng(seed)
    with open(target, "wb") as out:
        out.write(head)
        for lo in range(0, size, 16 * MIB):
            out.write(rng.integers(0, 256, min(16 * MIB, size - lo), np.uint8).tobytes())
        out.write(tail)


def write_gzip_of_zeros(target: Path, header: bytes, zeros: int) -> None:
    block = bytes(16 * MIB)
    with gzip.open(target, "wb", compresslevel=6) as out:
        out.write(header)
        for lo in range(0, zeros, len(block)):
            out.write(block[:min(len(block), zeros - lo)])


def build(folder: Path, source: Path, scale: float) -> list[tuple[str, Path, int, int, int]]:
    """(case, file, decompressed bytes, valid bytes, damaged bytes) of each input."""
    data = source.read_bytes()
    cut = message_boundary(data)
    zero_tail, gz_zeros, inside, garbage = (int(scale * n) for n in (256 * MIB, 1024 * MIB, 2048 * MIB, 256 * MIB))
    cases = []
    path = folder / "zero_tail.ulg"
    write_zeros_between(path, data, zero_tail, b"")
    cases.append(("zero tail", path, len(data) + zero_tail, len(data), zero_tail))
    path = folder / "gzip_of_zeros.ulg.gz"
    write_gzip_of_zeros(path, data[:16], gz_zeros)
    cases.append(("gzip of zeros", path, 16 + gz_zeros, 16, gz_zeros))
    path = folder / "zero_region_inside.ulg"
    write_zeros_between(path, data[:cut], inside, data[cut:])
    cases.append(("zero region inside", path, len(data) + inside, len(data), inside))
    path = folder / "garbage_inside.ulg"
    write_random_between(path, data[:cut], garbage, data[cut:])
    cases.append(("garbage inside", path, len(data) + garbage, len(data), garbage))
    return cases


def run_info(path: Path, cache: Path) -> tuple[float, int, int, str]:
    """Wall time [s], peak resident set [bytes] and exit code of ``flightlab info path``, and
    its last line of output."""
    env = {**os.environ, "PYTHONPATH": str(REPO), "FLIGHTLAB_CACHE": str(cache)}
    code = "import sys; from flightlab.cli import run; sys.argv = ['flightlab', 'info', sys.argv[1]]; run()"
    with tempfile.TemporaryFile() as out:
        start = time.perf_counter()
        proc = subprocess.Popen([sys.executable, "-c", code, str(path)], stdout=out, stderr=subprocess.STDOUT, env=env)
        _, status, usage = os.wait4(proc.pid, 0)
        seconds = time.perf_counter() - start
        proc.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        lines = out.read().decode(errors="replace").strip().splitlines()
    said = next((line.strip() for line in lines if "hold no valid" in line or "stopped" in line or "error" in line),
                lines[-1] if lines else "")
    return seconds, usage.ru_maxrss * 1024, proc.returncode, said


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    real_logs = Path(os.environ.get("FLIGHTLAB_REAL_LOGS", REPO.parent / "shared" / "real_logs"))
    parser.add_argument("folder", nargs="?", type=Path, default=real_logs / "ulog")
    parser.add_argument("--scale", type=float, default=1.0, help="fraction of the full damaged sizes")
    parser.add_argument("--keep", type=Path, help="build the inputs in this folder and keep them")
    args = parser.parse_args()
    logs = sorted(args.folder.glob("*.ulg"), key=lambda p: p.stat().st_size)
    if not logs:
        sys.exit(f"no .ulg files in {args.folder}")
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.keep or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        print(f"source log: {logs[-1].name} ({logs[-1].stat().st_size / MIB:.1f} MiB); building inputs in {folder}")
        cases = build(folder, logs[-1], args.scale)
        base = min(run_info(logs[-1], Path(tmp) / "cache")[0] for _ in range(3))
        print(f"flightlab info on the undamaged log: {base:.2f} s")
        header = (f"{'case':20} {'file MiB':>9} {'decomp. MiB':>11} {'time s':>7} {'MB/s':>7} {'beyond':>7} "
                  f"{'peak MiB':>9} {'goal MiB':>9} {'strict':>7} {'ok':>3}  outcome")
        print(header)
        for name, path, decompressed, valid, damaged in cases:
            seconds, peak, code, said = run_info(path, Path(tmp) / "cache")
            goal = 2 * decompressed + GOAL_SLACK
            strict = 2 * valid + GOAL_SLACK
            ok = seconds <= GOAL_SECONDS and peak <= goal
            print(f"{name:20} {path.stat().st_size / MIB:9.1f} {decompressed / MIB:11.1f} {seconds:7.2f} "
                  f"{damaged / 1e6 / seconds:7.0f} {damaged / 1e6 / max(seconds - base, 1e-3):7.0f} "
                  f"{peak / MIB:9.0f} {goal / MIB:9.0f} "
                  f"{'yes' if peak <= strict else 'no':>7} {'yes' if ok else 'NO':>3}  exit {code}: {said[:110]}")


if __name__ == "__main__":
    main()
