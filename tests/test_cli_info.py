"""Golden outputs of ``flightlab info`` on real logs (regenerate: FLIGHTLAB_REGOLD=1)."""
from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from typer.testing import CliRunner

from flightlab.cli import app

GOLDEN = Path(__file__).parent / "golden"


def _check(name: str, text: str) -> None:
    path = GOLDEN / name
    if os.environ.get("FLIGHTLAB_REGOLD"):
        path.write_text(text)
    assert text == path.read_text()


@pytest.mark.parametrize("log", ["motor_failure.ulg", "quadrotor_local.ulg"])
def test_info_golden(real_logs, log):
    result = CliRunner().invoke(app, ["info", str(real_logs / "ulog" / log)])
    assert result.exit_code == 0, result.output
    _check(f"info_{log}.txt", result.output)


def test_info_json(real_logs):
    result = CliRunner().invoke(app, ["info", "--json", str(real_logs / "ulog" / "battery_brownout.ulg")])
    assert result.exit_code == 0
    [data] = json.loads(result.stdout, parse_constant=lambda c: pytest.fail(f"non-standard JSON token {c}"))
    assert data["duration_s"] == pytest.approx(76.0, abs=0.01)
    assert data["firmware"] == "v1.15.1"
    assert data["streams"]["position"]["rate_hz"] == pytest.approx(10.0, abs=0.1)
    assert [m["name"] for m in data["modes"]] == ["POSCTL"]


def test_info_many_with_one_bad(real_logs, tmp_path):
    bad = tmp_path / "bad.ulg"
    bad.write_bytes(b"x")
    result = CliRunner().invoke(app, ["info", "--json", str(bad), str(real_logs / "ulog" / "sample.ulg")])
    assert result.exit_code == 2
    assert "bad.ulg: not a ULog file" in result.output


def test_export_csv_and_parquet(real_logs, tmp_path):
    import pandas as pd

    log = real_logs / "ulog" / "sample_px4_events.ulg"
    for fmt in ("csv", "parquet"):
        out = tmp_path / f"t.{fmt}"
        result = CliRunner().invoke(app, ["export", str(log), "--to", fmt, "-o", str(out)])
        assert result.exit_code == 0, result.output
        table = pd.read_csv(out) if fmt == "csv" else pd.read_parquet(out)
        assert len(table) == 3111 and {"t", "x", "z_ref", "pwm_1"} <= set(table.columns)
