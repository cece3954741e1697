"""The table of OS faults x commands: every command that writes, under every refused write.

Run:  python bench/os_faults.py

Runs ``tests/test_os_faults.py``'s refused-write check on the whole table (the suite runs
every command under the file size limit and under one injected error each). Each cell is the
check's outcome: ``ok`` means exit code 2, one line ``flightlab: error: PATH: REASON`` naming
the command's output, nothing on stdout and nothing left on disk (no partial output, no
temporary file, no folder). EFBIG comes from
``RLIMIT_FSIZE`` 0; ENOSPC, EDQUOT, EIO, EROFS and EACCES are injected at the write call
(``tests/fault_write.c``). Needs a C compiler.
"""
from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "tests"))

from test_os_faults import COMMANDS, FAULTS, TABLE_ENV  # noqa: E402


def main() -> int:
    started = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-rA",
                           str(REPO / "tests" / "test_os_faults.py"), "-k", "refused_write"],
                          cwd=REPO, env={**os.environ, TABLE_ENV: "full"}, capture_output=True, text=True)
    outcome = {}
    for line in done.stdout.splitlines():
        found = re.match(r"(PASSED|FAILED|ERROR) \S+\[(.+)-(\w+)\]", line)
        if found:
            outcome[(found[2], found[3])] = "ok" if found[1] == "PASSED" else found[1].lower()
    print("| command | " + " | ".join(FAULTS) + " |")
    print("|---|" + "---|" * len(FAULTS))
    for command in COMMANDS:
        print(f"| {command} | " + " | ".join(outcome.get((command, f), "not run") for f in FAULTS) + " |")
    cells = len(COMMANDS) * len(FAULTS)
    passed = sum(v == "ok" for v in outcome.values())
    print(f"\n{passed}/{cells} cells ok in {time.perf_counter() - started:.0f} s")
    if passed != cells:
        print(done.stdout[-4000:], file=sys.stderr)
    return 0 if passed == cells else 1


if __name__ == "__main__":
    sys.exit(main())
