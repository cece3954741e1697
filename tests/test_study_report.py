"""The study report (`flightlab report DIR` on a study folder) and `flightlab power DIR`, on a
2 x 2 study of 3 pairs."""
from __future__ import annotations

import re

import pytest
from typer.testing import CliRunner

from flightlab.cli import app
from test_report import check_scripts

TWO_FACTORS = """
name = "two"
description = "wind x GPS bias, small"
runs = 3
[controllers]
bs-smc = "default"
pd = "default"
[factors.wind]
quantity = "wind.mean_speed"
levels = [0, 6]
[factors.gps]
quantity = "gps.bias"
levels = [0.25, 2.0]
"""


@pytest.fixture(scope="module")
def study_dir(tmp_path_factory):
    root = tmp_path_factory.mktemp("two")
    (root / "two.toml").write_text(TWO_FACTORS)
    result = CliRunner().invoke(app, ["study", str(root / "two.toml"), "-o", str(root / "out"), "--jobs", "2"])
    assert result.exit_code == 0, result.output
    assert "4 cells x 3 pairs; flew 12 pairs (24 flights), reused 0" in result.stdout
    assert result.stdout.count("crash share") == 4 and "along gps" in result.stdout
    return root / "out"


@pytest.mark.parametrize("mode", ["interactive", "static"])
def test_study_report_page(study_dir, tmp_path, mode):
    out = tmp_path / "study.html"
    args = ["report", str(study_dir), "-o", str(out)] + (["--static"] if mode == "static" else [])
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    html = out.read_text()
    check_scripts(html, mode)
    assert "flightlab study report: two" in html
    for key in ("forest", "effect-0", "effect-1", "crash-0", "crash-1", "power"):
        assert f"id='{key}'" in html, key
    # one heat map per metric (6 IAE), each 2 x 2 cells, shaded by effect
    assert html.count("class='heatmap'") == 6 and len(re.findall(r"<td class='heat' style='background:#", html)) == 24
    assert "<pre id='study-file'>" in html and "quantity = &quot;gps.bias&quot;" in html
    assert "Holm&#x27;s correction over 24 tests" in html and "Sidak" in html


def test_power_on_a_study_folder(study_dir):
    result = CliRunner().invoke(app, ["power", str(study_dir), "--effect", "8.2"])
    assert result.exit_code == 0, result.output
    lines = result.stdout.splitlines()
    assert "study two: bs-smc vs pd, within-cell variances pooled over 12 pairs" in lines[0]
    rows = [line for line in lines if line.startswith("IAE")]
    assert len(rows) == 6 and all("8.2%" in r for r in rows)


def test_power_refuses_a_source_without_two_groups(tmp_path):
    result = CliRunner().invoke(app, ["power", str(tmp_path)])
    assert result.exit_code == 2 and "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
