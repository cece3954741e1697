"""Offline replay on the sample logs and on real logs; ``flightlab analyse`` end to end."""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import flightlab
from flightlab.analysis.analyse import analyse
from flightlab.analysis.replay import replay
from flightlab.analysis.stats import holm
from flightlab.cli import app

from conftest import REPO
SAMPLES = REPO / "sample_logs"
GOLDEN = Path(__file__).parent / "golden"


@pytest.mark.parametrize("log", sorted(p.name for p in SAMPLES.glob("*.ulg.gz")))
def test_replay_reproduces_logged_pwm(log):
    flight = flightlab.load(SAMPLES / log)
    result = replay(flight, flight.meta.controller)
    comparison = result.comparison
    # every sample within 0.1 % of full scale (1 us, 0.1 % of a channel): the only difference
    # is float32 logging
    assert list(comparison.index) == ["motor_1", "motor_2", "motor_3", "motor_4", "altitude", "pitch", "yaw", "roll"]
    assert comparison["within_0p1pct"].min() == 1.0
    motors = comparison[comparison.unit == "us"]
    # 1e-3 us is float32 logging alone
    channels = comparison[comparison.unit != "us"]
    assert motors["max_error"].max() < 1e-3 and channels["max_error"].max() < 1e-4 * 100
    assert "reconstruction vs logged PWM" in result.note


def test_replay_other_controller_says_what_it_means():
    flight = flightlab.load(SAMPLES / "pd_paper-calibrated_run00.ulg.gz")
    result = replay(flight, "bs-smc")
    assert result.note.startswith("log flown by pd: shows what bs-smc (fair-bs-smc) would have commanded")
    pct = result.table["pct_altitude"]
    # above the hover share of about 32 % (Fig. 7 convention): bs-smc would push harder than pd
    # against the battery sag and the altitude error pd left; far from full thrust
    assert 32 < pct.mean() < 60


def test_replay_real_log(real_logs):
    flight = flightlab.load(real_logs / "ulog" / "sample_px4_events.ulg")
    result = replay(flight, "pd")
    assert "vehicle's own controller" in result.note and "not an error" in result.note
    assert result.comparison is not None and np.isfinite(result.table["pwm_1"]).sum() > 2000


def test_replay_cli(tmp_path):
    out, plot = tmp_path / "r.parquet", tmp_path / "r.png"
    result = CliRunner().invoke(app, ["replay", str(SAMPLES / "bs-smc_paper-calibrated_run01.ulg.gz"),
                                      "-o", str(out), "--plot", str(plot), "--json"])
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout, parse_constant=lambda c: pytest.fail(f"non-standard JSON token {c}"))
    assert summary["within_0p1pct_all"] == 1.0 and out.stat().st_size > 0 and plot.stat().st_size > 10_000


def test_analyse_sample_logs_golden():
    result = CliRunner().invoke(app, ["analyse", str(SAMPLES)])
    assert result.exit_code == 0, result.output
    golden = GOLDEN / "analyse_sample_logs.txt"
    if os.environ.get("FLIGHTLAB_REGOLD"):
        golden.write_text(result.output)
    assert result.output == golden.read_text()
    assert "bs-smc" in result.output and "( 1351.6)" in result.output and "(  662.5)" in result.output


def test_analyse_table2_numbers():
    a = analyse(SAMPLES)
    assert list(a.table2.index) == ["bs-smc", "pd"] and (a.table2["runs"] == 10).all()
    assert (a.table2.loc["bs-smc", ["iae_x", "iae_y", "iae_z"]] < a.table2.loc["pd", ["iae_x", "iae_y", "iae_z"]]).all()
    estimated = a.tests[a.tests.state == "estimated"]
    assert estimated.loc["z", "welch_p"] == pytest.approx(0.0020034, abs=1e-6)
    # run i of both controllers flies the same drawn conditions: paired tests apply
    # (x: 1.9e-8 paired, 3.8e-3 unpaired, since the day-to-day spread is shared by the pair)
    assert (a.tests["test"] == "paired t-test").all() and a.tests["paired"].all()
    assert estimated.loc["x", "p"] == pytest.approx(1.8632e-08, rel=1e-3)
    assert estimated.loc["x", "welch_p"] == pytest.approx(0.0037554, abs=1e-5)
    assert estimated.loc["y", "p"] == pytest.approx(6.2543e-04, rel=1e-3)
    assert set(a.tests["state"]) == {"estimated", "true"} and len(a.findings) == 14
    # the motor commands' power above 10 Hz, and the replayed sliding variable of every BS+SMC run
    (chatter,) = [f for f in a.findings if f["kind"] == "chattering"]
    assert chatter["lower"] == "pd" and chatter["p_holm"] < 1e-6
    (regime,) = [f for f in a.findings if f["kind"] == "regime"]
    assert regime["groups"] == ["bs-smc"] and regime["verdict"] == "linear" and regime["outside_share"] == 0.0
    assert "linear inside the boundary layer (Phi = 0.8758) 100 % of the time" in regime["text"]
    # the repeatability verdicts rest on Pitman-Morgan with Holm over the three axes
    sigma = a.repeatability[a.repeatability.state == "estimated"]
    np.testing.assert_allclose(sigma["pm_p_holm"], holm(sigma["pm_p"]))
    assert [f["test"] for f in a.findings if f["kind"] == "repeatability"] == ["Pitman-Morgan (paired variances)"] * 6
    inconclusive = [f for f in a.findings if f["verdict"] == "inconclusive" and f["kind"] in ("iae", "repeatability")]
    assert inconclusive and all("at 80 % power" in f["text"] and f["n_unpaired"] >= 2 for f in inconclusive)
    assert a.table2.loc["bs-smc", "true_iae_x"] > 2 * a.table2.loc["bs-smc", "iae_x"]  # the GPS slow error
    assert set(a.runs["label_source"]) == {"log metadata"}


def test_analyse_real_logs(real_logs):
    a = analyse(real_logs / "ulog")
    assert sorted(a.runs["file"]) == ["battery_brownout.ulg", "motor_failure.ulg", "sample_px4_events.ulg"]
    reasons = dict(a.skipped)
    assert reasons["sample_log_small.ulg"].startswith("not a quadrotor")
    assert reasons["sample.ulg"].startswith("no position-setpoint segment")
    assert len(reasons) == 4


def test_analyse_skips_bad_files_and_groups_by_manifest(tmp_path):
    for name in ("a.ulg.gz", "b.ulg.gz"):
        (tmp_path / name).write_bytes((SAMPLES / "pd_paper-calibrated_run00.ulg.gz").read_bytes())
    (tmp_path / "broken.ulg").write_bytes(b"junk")
    manifest = tmp_path / "m.csv"
    manifest.write_text("file,label\na.ulg.gz,first\n")
    a = analyse(tmp_path, manifest)
    assert dict(a.skipped)["broken.ulg"].startswith("not a ULog file")
    assert set(a.runs["group"]) == {"pd"}  # the log's own metadata takes precedence over the manifest


def test_analyse_fail_if_exit_code():
    result = CliRunner().invoke(app, ["analyse", str(SAMPLES), "--fail-if", "iae_z > 150", "--format", "csv"])
    assert result.exit_code == 1
    assert "pd: iae_z = 739.5 > 150" in result.output


def test_analyse_json_carries_tests_effects_and_findings():
    result = CliRunner().invoke(app, ["analyse", str(SAMPLES), "--format", "json"])
    assert result.exit_code == 0, result.output
    doc = json.loads(result.output)
    tests = {(t["axis"], t["state"]): t for t in doc["tests"]}
    assert set(tests) == {(a, s) for a in "xyz" for s in ("estimated", "true")}
    z = tests[("z", "estimated")]
    assert z["test"] == "paired t-test" and z["pairing"].startswith("paired: run i of both groups has the same")
    assert z["p"] <= z["p_holm"] < 0.05 and z["pct_low"] < z["pct"] < z["pct_high"] < 0
    assert z["hl_low"] < z["hl"] < z["hl_high"] and z["verdict"] == "lower"
    assert z["finding"].startswith("IAE z, estimated state: bs-smc is lower than pd by 83.2 %")
    assert [f["text"] for f in doc["findings"] if f["kind"] == "iae"] == [t["finding"] for t in doc["tests"]]
    assert len(doc["repeatability"]) == 6
