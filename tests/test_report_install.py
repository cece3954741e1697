"""`flightlab report` from an installed copy, run in an empty folder: the embedded default campaign."""
from __future__ import annotations

import os
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

from conftest import REPO


@pytest.mark.slow
def test_installed_report_runs_anywhere(tmp_path):
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", str(venv)], check=True)
    python = venv / "bin" / "python"
    site = Path(subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               check=True, capture_output=True, text=True).stdout.strip())
    # the dependencies come from this interpreter's environment (no downloads); flightlab does not
    (site / "dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    # not editable: pip builds a wheel of the checkout (fetching only the build backend) and installs it
    subprocess.run([str(python), "-m", "pip", "install", "--quiet", "--no-deps", str(REPO)], check=True, env=env,
                   cwd=tmp_path)
    empty = tmp_path / "empty"
    empty.mkdir()
    env["FLIGHTLAB_CACHE"] = str(tmp_path / "cache")
    where = subprocess.run([str(python), "-c", "import flightlab; print(flightlab.__file__)"], check=True,
                           capture_output=True, text=True, env=env, cwd=empty).stdout
    assert where.startswith(str(site)), where   # the installed copy, not the checkout
    run = subprocess.run([str(venv / "bin" / "flightlab"), "report"], capture_output=True, text=True, env=env,
                         cwd=empty)
    assert run.returncode == 0, run.stderr[-2000:]
    report = empty / "reports" / next(p for p in (tmp_path / "cache").iterdir()
                                      if p.name.startswith("reference-campaign-")).name
    html = Path(f"{report}-report.html").read_text()
    assert run.stdout.strip() == f"wrote {Path('reports') / Path(report).name}-report.html"
    assert "generating the reference campaign" in run.stderr
    assert "id='fig-13'" in html and "bs-smc: 10 runs" in html and "pd: 10 runs" in html
    # the campaign is the README's regeneration command: the same bytes as sample_logs/
    campaign = (tmp_path / "cache") / Path(report).name
    for log in sorted((REPO / "sample_logs").glob("*.ulg.gz")):
        assert (campaign / log.name).read_bytes() == log.read_bytes(), log.name
