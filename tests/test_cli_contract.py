"""The command-line contract of docs/cli.md: exit codes, option checks, strict JSON, stdout only for
the requested output, one-line errors, safe outputs, config schemas, one output convention.

Runs that depend on real stdout/stderr separation or exit status use a subprocess; the others use
typer's CliRunner (whose ``stdout`` and ``stderr`` are captured apart).
"""
from __future__ import annotations

import csv
import hashlib
import io
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from flightlab.analysis.analyse import TABLE2_METRICS, read_manifest, table2
from flightlab.analysis.window import Window
from flightlab.analysis.thresholds import Threshold, check_thresholds, parse_rule
from flightlab.cli import app
from flightlab.cli.app import check_output, strict_json
from flightlab.config import Field, TableOf, check, schema_of
from flightlab.control.gains import ChainGains, load_gains
from flightlab.errors import ConfigError, MissingDataError

from conftest import REPO
SAMPLES = REPO / "sample_logs"
SAMPLE = SAMPLES / "bs-smc_paper-calibrated_run01.ulg.gz"
PRESET_TUNED = (REPO / "flightlab" / "control" / "presets" / "tuned.toml").read_text()
PRESET_PD = (REPO / "flightlab" / "control" / "presets" / "pd.toml").read_text()
ERROR_PREFIX = "flightlab: error: "


def strict_loads(text: str):
    """json.loads that rejects NaN, Infinity and -Infinity (as RFC 8259 parsers do)."""
    def reject(token):
        raise ValueError(f"non-standard JSON token {token}")
    return json.loads(text, parse_constant=reject)


def run(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """The flightlab command in a fresh process, stdout and stderr captured apart (not terminals)."""
    env = {**os.environ, "PYTHONPATH": str(REPO), "COLUMNS": "80"}
    return subprocess.run([sys.executable, "-m", "flightlab", *args], capture_output=True, text=True,
                          cwd=cwd or REPO, env=env, timeout=300)


def invoke(*args: str):
    return CliRunner().invoke(app, list(args))


def assert_one_line_error(stderr: str, *fragments: str) -> str:
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    assert lines[0].startswith(ERROR_PREFIX) and "Traceback" not in stderr
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    return lines[0]


@pytest.fixture(scope="module")
def four_runs(tmp_path_factory) -> Path:
    """Two BS+SMC and two PD sample runs."""
    folder = tmp_path_factory.mktemp("four_runs")
    for name in ("bs-smc_paper-calibrated_run00.ulg.gz", "bs-smc_paper-calibrated_run01.ulg.gz",
                 "pd_paper-calibrated_run00.ulg.gz", "pd_paper-calibrated_run01.ulg.gz"):
        shutil.copy(SAMPLES / name, folder / name)
    return folder


# ----- 10: exit codes, checks before the work -----

def test_nothing_analysed_exits_2(tmp_path):
    (tmp_path / "junk.ulg").write_bytes(b"not a log")
    for command in ("analyse", "report"):
        result = run(command, str(tmp_path), "-o" if command == "report" else "--format",
                     str(tmp_path / "r.html") if command == "report" else "text", "--jobs", "1")
        assert result.returncode == 2, result.stderr
        assert_one_line_error(result.stderr, "no log could be analysed", "junk.ulg: not a ULog file")
    assert not (tmp_path / "r.html").exists()
    empty = tmp_path / "empty"
    empty.mkdir()
    result = run("analyse", str(empty), "--fail-if", "iae_x > 1e9")
    assert result.returncode == 2 and result.stdout == ""
    assert_one_line_error(result.stderr, "no .ulg, .ulg.gz or .mcap files found")


def test_fail_if_exit_codes(four_runs):
    held = run("analyse", str(four_runs), "--fail-if", "iae_x > 1e9", "--fail-if", "runs < 2", "--jobs", "1")
    assert held.returncode == 0, held.stderr
    broken = run("analyse", str(four_runs), "--fail-if", "iae_z >= 1", "--format", "csv", "--jobs", "1")
    assert broken.returncode == 1
    assert sorted(line.split(":")[0] for line in broken.stderr.splitlines()) == \
        ["threshold broken", "threshold broken"]
    assert len(list(csv.DictReader(io.StringIO(broken.stdout)))) == 4   # the output is still printed


@pytest.mark.parametrize("args, fragment", [
    (["--window", "10:5"], "END must be after START"),
    (["--window", "nan:5"], "finite"),
    (["--window", "0:inf"], "finite"),
    (["--window", "ten:20"], "use whole, reference or START:END"),
    (["--fail-if", "iae_x > 1.2.3"], "use METRIC OP NUMBER"),
    (["--fail-if", "iae_x > nan"], "use METRIC OP NUMBER"),
    (["--fail-if", "iae_x > 0x10"], "use METRIC OP NUMBER"),
    (["--fail-if", "iae_x >> 1"], "use METRIC OP NUMBER"),
    (["--fail-if", "iae_x > 1e999"], "is not a finite number"),
    (["--fail-if", "iae_q > 1"], "unknown metric (one of runs, crashed, iae_x"),
    (["--jobs", "0"], "--jobs"),
])
def test_analyse_options_checked_before_reading(args, fragment):
    """The folder does not exist: the option is rejected before the command looks at it."""
    result = invoke("analyse", "/nonexistent/folder", *args)
    assert result.exit_code == 2 and result.stdout == ""
    assert_one_line_error(result.stderr, fragment)


@pytest.mark.parametrize("args, fragment", [
    (["export", "/nonexistent.ulg", "--rate", "0"], "0 must be above 0"),
    (["export", "/nonexistent.ulg", "--rate", "-5"], "must be above 0"),
    (["export", "/nonexistent.ulg", "--rate", "nan"], "nan is not a finite number"),
    (["export", "/nonexistent.ulg", "--rate", "inf"], "inf is not a finite number"),
    (["export", "/nonexistent.ulg", "--rate", "5000"], "must be at most 1000"),
    (["simulate", "--mean-wind", "nan", "-o", "/nonexistent/x"], "nan is not a finite number"),
    (["simulate", "--mean-wind", "-inf", "-o", "/nonexistent/x"], "-inf is not a finite number"),
    (["simulate", "--runs", "0"], "--runs"),
    (["simulate", "--runs", "1001"], "--runs"),
    (["simulate", "--seed", "-1"], "--seed"),
    (["simulate", "--campaign", "none", "--wind", "stormy"], "unknown wind 'stormy'"),
    (["simulate", "--wind", "light"], "go with --campaign none"),
    (["simulate", "--estimator", "kalman"], "unknown estimator 'kalman'"),
    (["simulate", "--campaign", "nowhere.toml"], "no such campaign"),
    (["simulate", "--model", "lumped"], "unknown model 'lumped'"),
    (["simulate", "-c", "lqr"], "unknown controller 'lqr'"),
    (["simulate", "-c", "bs-smc", "--gains", "pd"], "gain set is for pd, not bs-smc"),
    (["replay", "/nonexistent.ulg", "-c", "lqr"], "unknown controller 'lqr'"),
    (["report", "/nonexistent", "--window", "3:1"], "END must be after START"),
])
def test_numbers_and_names_checked_up_front(args, fragment):
    result = invoke(*args)
    assert result.exit_code == 2 and result.stdout == ""
    assert_one_line_error(result.stderr, fragment)


def test_window_and_rules_parse():
    assert Window.parse("10:") == Window("span", 10.0, None)
    assert Window.parse(":5.5") == Window("span", None, 5.5)
    assert parse_rule(" sigma_z<=0.25 ") == Threshold("sigma_z", "<=", 0.25)
    assert parse_rule("iae_x > 1.5e3").value == 1500.0
    assert parse_rule("iae_x > -.5").value == -0.5


def test_thresholds_against_table2():
    runs = pd.DataFrame({"group": ["a", "a", "b"], **{f"iae_paper_{ax}": [10.0, 14.0, 30.0] for ax in "xyz"},
                         **{f"mean_abs_{ax}": [0.1, 0.3, 0.2] for ax in "xyz"}})
    t2 = table2(runs)
    assert tuple(t2.columns) == TABLE2_METRICS
    assert check_thresholds(t2, ["iae_x > 11"]) == ["a: iae_x = 12 > 11", "b: iae_x = 30 > 11"]
    assert check_thresholds(t2, ["iae_x > 100"]) == []
    # one run: sigma is undefined, so a rule on it cannot hold silently
    assert check_thresholds(t2, ["sigma_x > 1"]) == [
        "b: sigma_x is undefined (too few runs), cannot check sigma_x > 1"]
    with pytest.raises(ConfigError, match="unknown metric"):
        check_thresholds(pd.DataFrame(), ["iae_w > 1"])   # checked even with nothing to check against


# ----- 11: strict JSON -----

def test_strict_json_values():
    doc = strict_json({"a": np.float64("nan"), "b": [np.inf, -np.inf, 1.5], "c": np.array([1, 2]),
                       "d": np.int64(3), "e": (np.bool_(True), None)})
    assert doc == {"a": None, "b": [None, None, 1.5], "c": [1, 2], "d": 3, "e": [True, None]}
    assert strict_loads(json.dumps(doc, allow_nan=False)) == doc


def _nulls(doc) -> int:
    if isinstance(doc, dict):
        return sum(_nulls(v) for v in doc.values())
    if isinstance(doc, list):
        return sum(_nulls(v) for v in doc)
    return doc is None


def test_replay_json_is_strict(real_logs):
    """This log's summary has 32 undefined values (bare NaN before): they are null."""
    result = run("replay", str(real_logs / "ulog" / "motor_failure.ulg"), "--format", "json")
    assert result.returncode == 0, result.stderr
    summary = strict_loads(result.stdout)
    assert _nulls(summary) == 32
    assert summary["within_1pct_all"] is None and summary["comparison"]["motor_1"]["unit"] == "us"


def test_analyse_json_is_strict(real_logs, tmp_path):
    """One run per group: its spread across runs is undefined, so null."""
    shutil.copy(SAMPLE, tmp_path / SAMPLE.name)
    (tmp_path / "junk.mcap").write_bytes(b"junk")
    result = run("analyse", str(tmp_path), "--format", "json")
    assert result.returncode == 0, result.stderr
    doc = strict_loads(result.stdout)
    assert set(doc) == {"window", "runs", "table2", "tests", "repeatability", "findings", "skipped"}
    [row] = doc["table2"]
    assert row["runs"] == 1 and row["iae_x"] > 0 and row["true_iae_x"] > 0   # a simulated log: both states
    assert [k for k, v in row.items() if v is None] == [f"{state}{k}_{a}" for state in ("", "true_") for a in "xyz"
                                                        for k in ("iae_sd", "ci95", "sigma")]
    assert [s["file"] for s in doc["skipped"]] == ["junk.mcap"]
    real = run("analyse", str(real_logs / "ulog"), "--format", "json", "--jobs", "1")
    assert real.returncode == 0, real.stderr
    assert {s["file"] for s in strict_loads(real.stdout)["skipped"]} >= {"sample.ulg", "quadrotor_local.ulg"}


def test_info_json_is_strict(real_logs):
    info = run("info", "--format", "json", str(real_logs / "ulog" / "battery_brownout.ulg"), str(SAMPLE))
    assert info.returncode == 0, info.stderr
    assert [Path(d["source"]).name for d in strict_loads(info.stdout)] == ["battery_brownout.ulg", SAMPLE.name]


# ----- 12: stdout carries only the requested output -----

def test_csv_on_stdout_is_only_the_table(four_runs):
    result = run("analyse", str(four_runs), "--format", "csv", "--jobs", "2")
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("file,group,label_source,sha256,")
    rows = list(csv.DictReader(io.StringIO(result.stdout)))
    assert sorted(r["file"] for r in rows) == sorted(p.name for p in four_runs.iterdir())
    assert all(float(r["iae_paper_x"]) > 0 for r in rows)


def test_progress_is_silent_off_a_terminal(tmp_path):
    result = run("simulate", "-c", "pd", "--runs", "1", "--campaign", "none", "--wind", "none", "-o", str(tmp_path / "sim"))
    assert result.returncode == 0, result.stderr
    assert result.stdout == f"wrote 1 logs to {tmp_path / 'sim'}\n" and result.stderr == ""


# ----- 13: one-line usage errors, readable help -----

@pytest.mark.parametrize("args, fragment", [
    (["export", str(SAMPLE), "--to", "xlsx"], "'xlsx' is not one of 'csv', 'parquet'"),
    (["simulate", "--runs", "0"], "Invalid value for '--runs'"),
    (["info"], "Missing argument"),
    (["analyse", "--no-such-option"], "No such option: --no-such-option"),
    (["frobnicate"], "No such command 'frobnicate'"),
    ([], "Missing command"),
])
def test_usage_errors_are_one_line(args, fragment):
    result = run(*args)
    assert result.returncode == 2 and result.stdout == ""
    assert "╭" not in result.stderr
    assert_one_line_error(result.stderr, fragment)


@pytest.mark.parametrize("command", ["info", "export", "replay", "analyse", "report", "simulate"])
def test_help_text(command):
    result = invoke(command, "--help")
    assert result.exit_code == 0
    text = result.stdout
    usage = text.splitlines()[0]
    assert usage.startswith(f"Usage: root {command} [OPTIONS]") and "{" not in usage and "}" not in usage
    assert "<bool>" not in text and "╭" not in text
    if command == "simulate":
        assert "mean wind speed [m/s]," in text and "--campaign none" in text
    if command == "analyse":
        assert "CSV (file,label) or TOML [labels] file." in text and "[s]." in text


def test_usage_names_arguments_in_capitals():
    assert invoke("export", "--help").stdout.splitlines()[0].endswith("[OPTIONS] LOG")
    assert invoke("info", "--help").stdout.splitlines()[0].endswith("[OPTIONS] LOGS...")
    assert invoke("analyse", "--help").stdout.splitlines()[0].endswith("[OPTIONS] [SOURCE]")


# ----- 14: outputs -----

def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_export_never_overwrites_its_input(tmp_path):
    log = tmp_path / "x.ulg.gz"
    shutil.copy(SAMPLE, log)
    before = _sha(log)
    for target in (log, tmp_path / "." / "x.ulg.gz"):
        result = invoke("export", str(log), "-o", str(target))
        assert result.exit_code == 2
        assert_one_line_error(result.stderr, "the output would overwrite an input file")
    link = tmp_path / "link.csv"
    link.symlink_to(log)
    assert invoke("export", str(log), "-o", str(link)).exit_code == 2
    assert _sha(log) == before


def test_export_default_output_in_current_folder(tmp_path):
    logs, here = tmp_path / "logs", tmp_path / "here"
    logs.mkdir()
    here.mkdir()
    shutil.copy(SAMPLE, logs / SAMPLE.name)
    result = run("export", str(logs / SAMPLE.name), "--rate", "10", cwd=here)
    assert result.returncode == 0, result.stderr
    written = here / "bs-smc_paper-calibrated_run01.csv"
    assert result.stdout.startswith(f"wrote {written.name} (731 rows")
    assert sorted(p.name for p in logs.iterdir()) == [SAMPLE.name]
    assert len(pd.read_csv(written)) == 731


@pytest.mark.parametrize("args, fragment", [
    (["export", str(SAMPLE), "-o", "/proc/flightlab.csv"], "cannot write to /proc"),
    (["export", str(SAMPLE), "-o", "{tmp}"], "is a folder; name an output file"),
    (["export", str(SAMPLE), "-o", "{tmp}/file.txt/x.csv"], "is not a folder"),
    (["replay", str(SAMPLE), "--plot", "{tmp}/out.xyz"], "unsupported output type (use .png, .svg, .pdf)"),
    (["replay", str(SAMPLE), "-o", "{tmp}/out.xlsx"], "unsupported output type (use .csv, .parquet)"),
    (["replay", str(SAMPLE), "-o", "/proc/x.csv"], "cannot write to /proc"),
    (["report", str(SAMPLES), "-o", "/proc/r.html"], "cannot write to /proc"),
    (["report", str(SAMPLES), "-o", "{tmp}/r.pdf"], "unsupported output type (use .html, .htm)"),
    (["simulate", "--runs", "1", "-o", "{tmp}/file.txt"], "exists and is not a folder"),
])
def test_unwritable_outputs_fail_before_the_work(tmp_path, args, fragment):
    (tmp_path / "file.txt").write_text("x")
    result = invoke(*[a.replace("{tmp}", str(tmp_path)) for a in args])
    assert result.exit_code == 2 and result.stdout == ""
    assert_one_line_error(result.stderr, fragment)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file.txt"]


@pytest.mark.parametrize("args, fragment", [
    (["analyse", "{tmp}/missing.ulg"], "missing.ulg: no such file or folder"),
    (["report", "{tmp}/missing/run.ulg"], "run.ulg: no such file or folder"),
    (["analyse", str(SAMPLE)], "one log file: name its folder, a glob or a manifest (.toml, .csv) of logs"),
    (["analyse", "{tmp}/file.txt"], "file.txt: not a folder, a glob or a manifest (.toml, .csv) of logs"),
])
def test_a_source_that_is_no_set_of_logs_says_what_it_is(tmp_path, args, fragment):
    (tmp_path / "file.txt").write_text("x")
    result = invoke(*[a.replace("{tmp}", str(tmp_path)) for a in args])
    assert result.exit_code == 2 and result.stdout == ""
    assert_one_line_error(result.stderr, fragment)


def test_check_output_creates_nothing(tmp_path):
    target = tmp_path / "new" / "deeper" / "out.csv"
    assert check_output(target, suffixes=(".csv",)) == target
    assert list(tmp_path.iterdir()) == []   # the probe file is removed, no folder is created


def test_replay_writes_plot_types(tmp_path):
    result = invoke("replay", str(SAMPLE), "--plot", str(tmp_path / "p.SVG"), "-o", str(tmp_path / "t.parquet"))
    assert result.exit_code == 0, result.stderr
    assert (tmp_path / "p.SVG").read_text().lstrip().startswith("<?xml")
    assert len(pd.read_parquet(tmp_path / "t.parquet")) > 1000


# ----- 15: config files against a schema -----

@pytest.mark.parametrize("text, fragment", [
    (PRESET_TUNED.split("[backstepping]")[0] + "backstepping = 5\n[sliding_mode]"
     + PRESET_TUNED.split("[sliding_mode]")[1], "backstepping: expected a table, got 5"),
    (PRESET_PD.replace("kp_xy = 1.2", 'kp_xy = "fast"'), "pd.kp_xy: expected a finite number, got 'fast'"),
    (PRESET_PD.replace("kp_xy = 1.2", "kp_xy = nan"), "pd.kp_xy: expected a finite number, got nan"),
    (PRESET_PD.replace("kp_xy = 1.2", "kp_xy = true"), "pd.kp_xy: expected a finite number, got True"),
    (PRESET_PD.replace("kp_xy = 1.2", "kp_xyz = 1.2"), "pd.kp_xyz: unknown key (did you mean 'kp_xy'?)"),
    (PRESET_TUNED.replace("heading_frame = true", "heading_frame = 1"),
     "backstepping.heading_frame: expected true or false, got 1"),
    (PRESET_TUNED.replace("p = 1", "p = 1.0"), "sliding_mode.p: expected an integer, got 1.0"),
    (PRESET_TUNED.replace('form = "feedforward"', 'form = "fast"'),
     "sliding_mode.form: expected one of 'paper', 'feedforward', got 'fast'"),
    (PRESET_TUNED.replace("yaw = { alpha = 4.0, k = 12.0 }", "yaw = { alpha = 4.0 }"),
     "backstepping.yaw.k: missing (expected a finite number)"),
    (PRESET_TUNED.replace('controller = "bs-smc"', 'controller = "lqr"'),
     "controller: expected one of 'bs-smc', 'pd', 'px4', got 'lqr'"),
    (PRESET_TUNED.replace("q = 3", "q = 1"), "sliding_mode: needs 0 < p < q"),
    ("controller = 'pd'\n[pd\n", "not valid TOML"),
])
def test_gain_files_checked(tmp_path, text, fragment):
    path = tmp_path / "g.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as caught:
        load_gains(path)
    assert str(caught.value).startswith(f"{path}: {fragment}")
    result = invoke("replay", str(SAMPLE), "--gains", str(path))
    assert result.exit_code == 2
    assert_one_line_error(result.stderr, str(path), fragment)


def test_gain_file_not_utf8(tmp_path):
    path = tmp_path / "g.toml"
    path.write_bytes(PRESET_PD.encode() + b"\n# caf\xe9\n")
    result = invoke("simulate", "--gains", str(path), "-c", "pd", "-o", str(tmp_path / "out"))
    assert result.exit_code == 2
    assert_one_line_error(result.stderr, f"{path}: gain file is not UTF-8 text (byte {len(PRESET_PD) + 6})")
    assert not (tmp_path / "out").exists()


def test_preset_gains_load_as_before():
    tuned = load_gains("tuned")
    assert tuned.backstepping.x == ChainGains(0.537, 1.18, 1.70, 5.42, 32.9, 26.7)
    assert (tuned.backstepping.yaw_alpha, tuned.backstepping.yaw_k) == (4.0, 12.0)
    assert isinstance(load_gains("paper").sliding_mode.rho, float)   # rho = 18 in the file: kept as a float


@pytest.mark.parametrize("text, fragment", [
    ("labels = 5\n", "labels: expected a table, got 5"),
    ("[labels]\n'a.ulg' = 5\n", "labels.a.ulg: expected a string, got 5"),
    ("[label]\n'a.ulg' = 'pd'\n", "label: unknown key (did you mean 'labels'?)"),
])
def test_manifest_checked(tmp_path, text, fragment):
    path = tmp_path / "m.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=f"^{path}: ") as caught:
        read_manifest(path)
    assert fragment in str(caught.value)
    result = invoke("analyse", str(SAMPLES), "--manifest", str(path))
    assert result.exit_code == 2
    assert_one_line_error(result.stderr, fragment)


def test_manifests_read(tmp_path):
    toml = tmp_path / "m.toml"
    toml.write_text("[labels]\n'a.ulg' = 'pd'\n'sub/b.ulg' = 'bs-smc'\n")
    assert read_manifest(toml) == {"a.ulg": "pd", "sub/b.ulg": "bs-smc"}
    table = tmp_path / "m.csv"
    table.write_bytes(b"file,label\na.ulg,caf\xc3\xa9\n")
    assert read_manifest(table) == {"a.ulg": "café"}
    table.write_bytes(b"file,label\na.ulg,caf\xe9\n")
    with pytest.raises(ConfigError, match="manifest is not UTF-8 text"):
        read_manifest(table)


def test_schema_mechanism():
    schema = {"name": Field(str, required=False), "rate_hz": Field(float),
              "axes": schema_of(ChainGains), "labels": TableOf(Field(str), required=False)}
    good = {"rate_hz": 5, "axes": dict(alpha1=1, k1=2.0, alpha2=3, k2=4, alpha3=5, k3=6), "labels": {"a": "b"}}
    assert check(good, schema, "f.toml") is good
    cases = [({**good, "rate_hz": float("inf")}, "f.toml: rate_hz: expected a finite number, got inf"),
             ({**good, "axes": {**good["axes"], "alpha4": 1}}, "f.toml: axes.alpha4: unknown key (did you mean"),
             ({**good, "labels": {"a": ["x"]}}, "f.toml: labels.a: expected a string, got ['x']"),
             ({"axes": good["axes"]}, "f.toml: rate_hz: missing (expected a finite number)"),
             ({**good, "zzz": 1}, "f.toml: zzz: unknown key (valid keys: name, rate_hz, axes, labels)")]
    for doc, message in cases:
        with pytest.raises(ConfigError) as caught:
            check(doc, schema, "f.toml")
        assert str(caught.value).startswith(message), str(caught.value)


# ----- 16: one output convention -----

def test_info_json_is_always_a_list_with_failures(tmp_path):
    bad = tmp_path / "bad.ulg"
    bad.write_bytes(b"x")
    only_bad = invoke("info", "--format", "json", str(bad))
    assert only_bad.exit_code == 2
    message = assert_one_line_error(only_bad.stderr, f"{bad}: not a ULog file")[len(ERROR_PREFIX):]
    assert strict_loads(only_bad.stdout) == [{"source": str(bad), "error": message}]
    mixed = invoke("info", "--json", str(SAMPLE), str(bad))
    assert mixed.exit_code == 2
    entries = strict_loads(mixed.stdout)
    assert [e["source"] for e in entries] == [str(SAMPLE), str(bad)]
    assert entries[0]["controller"] == "bs-smc" and entries[0]["streams"]["position"]["samples"] > 0
    assert "error" not in entries[0] and entries[1] == {"source": str(bad), "error": message}
    assert mixed.stderr == only_bad.stderr


def test_json_alias_matches_format_json():
    for command in (["info", str(SAMPLE)], ["replay", str(SAMPLE)]):
        alias, long = invoke(*command, "--json"), invoke(*command, "--format", "json")
        assert alias.exit_code == long.exit_code == 0
        assert strict_loads(alias.stdout) == strict_loads(long.stdout)
    text = invoke("replay", str(SAMPLE))
    assert text.exit_code == 0 and text.stdout.startswith("log flown by bs-smc (fair-bs-smc)")
    contradiction = invoke("analyse", str(SAMPLES), "--json", "--format", "csv")
    assert contradiction.exit_code == 2
    assert_one_line_error(contradiction.stderr, "--json contradicts --format csv")


def test_require_runs_message(tmp_path):
    from flightlab.analysis.analyse import Analysis, require_runs

    empty = Analysis(pd.DataFrame(), pd.DataFrame(), pd.DataFrame(), [("a.ulg", "not a quadrotor (rover)"),
                                                                     ("b.ulg", "truncated")])
    with pytest.raises(MissingDataError, match=r"no log could be analysed \(a.ulg: not a quadrotor \(rover\); "
                                               r"1 more skipped\)"):
        require_runs(empty, tmp_path)
