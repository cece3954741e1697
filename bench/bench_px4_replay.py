"""PX4 stage replay (``flightlab replay LOG -c px4``) on the real ULogs.

Run:  python bench/bench_px4_replay.py [FOLDER]   (default ../shared/real_logs/ulog)

For each log: the replay in this process after start-up (reading the raw topics and every stage;
best of 5, goal < 1 s for a 4 MB log), its share spent reading, and the whole command in a child
process against ``flightlab --help`` (the start-up it adds to).
"""
from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from timing import best_of  # noqa: E402

from flightlab.analysis.px4_log import TOPICS  # noqa: E402
from flightlab.analysis.px4_replay import replay_px4  # noqa: E402
from flightlab.io.ulog.topics import read_topics  # noqa: E402

GOAL_S = 1.0


def child(args: list[str]) -> float:
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "flightlab", *args], check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - start


def main() -> None:
    folder = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parents[2] / "shared/real_logs/ulog"
    logs = sorted(folder.glob("*.ulg"))
    if not logs:
        sys.exit(f"no .ulg files in {folder}")
    replay_px4(logs[0])  # imports done once, as after start-up
    help_s = min(child(["--help"]) for _ in range(3))
    print(f"flightlab --help: {help_s:.3f} s")
    print(f"{'log':<30} {'MB':>5} {'replay [s]':>10} {'read [s]':>9} {'command [s]':>11}  goal < {GOAL_S:g} s")
    for log in logs:
        total = best_of(lambda: replay_px4(log))
        read = best_of(lambda: read_topics(log, TOPICS))
        command = min(child(["replay", str(log), "-c", "px4"]) for _ in range(3))
        mb = log.stat().st_size / 1e6
        print(f"{log.name:<30} {mb:>5.1f} {total:>10.3f} {read:>9.3f} {command:>11.3f}  "
              f"{'ok' if total < GOAL_S else 'MISSED'}")


if __name__ == "__main__":
    main()
