"""One settings object for a batch: built once from the shared options of ``analyse`` and ``report``,
passed whole to the library and to the workers; keyword arguments build it from Python."""
from __future__ import annotations

import operator
import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

from flightlab.analysis.analyse import analyse
from flightlab.analysis.task import TaskSettings, settings_with
from flightlab.analysis.window import Window
from flightlab.cli import app
from flightlab.cli.batch_options import FOLDER_ONLY
from flightlab.errors import ConfigError

SAMPLES = Path(__file__).resolve().parent.parent / "sample_logs"
LOG = SAMPLES / "pd_paper-calibrated_run00.ulg.gz"
SHARED = ("manifest", "window", "cache", "jobs", "mapping", "reader", "engine", "scheduler", "workers",
          "out_dataset", "verify")
"""The options both batch commands take."""


@pytest.fixture(scope="module")
def three_runs(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("three_runs")
    for name in ("bs-smc_paper-calibrated_run00.ulg.gz", "pd_paper-calibrated_run00.ulg.gz", "pd_paper-calibrated_run01.ulg.gz"):
        shutil.copy(SAMPLES / name, folder / name)
    return folder


def one_line_error(stderr: str) -> str:
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("flightlab: error: "), stderr
    return lines[0]


# ----- the object -----

def test_settings_are_frozen_normalised_and_checked(tmp_path):
    settings = TaskSettings(mapping="m.toml", cache_dir=str(tmp_path), dataset=tmp_path / "runs")
    assert settings.mapping == Path("m.toml") and settings.cache_dir == tmp_path
    assert settings.dataset == str(tmp_path / "runs")
    with pytest.raises(AttributeError):
        settings.reader = "pyulog"  # type: ignore[misc]
    for fields, fragment in [({"reader": "ulog2"}, "unknown ULog reader 'ulog2'"),
                             ({"engine": "spark"}, "unknown engine 'spark'"),
                             ({"scheduler": "tcp://h:8786"}, "--scheduler needs --engine dask"),
                             ({"jobs": 0}, "jobs must be at least 1")]:
        with pytest.raises(ConfigError, match=fragment):
            TaskSettings(**fields)


def test_overrides_replace_fields_and_unknown_ones_are_refused():
    base = TaskSettings(window=Window("whole"), jobs=2)
    assert settings_with(base, reader="pyulog") == TaskSettings(window=Window("whole"), jobs=2, reader="pyulog")
    assert settings_with(None) == TaskSettings() and settings_with(base) is base
    with pytest.raises(TypeError, match="worker"):
        settings_with(base, workers=2)
    with pytest.raises(ConfigError, match="unknown ULog reader"):
        settings_with(base, reader="nope")


def test_keyword_arguments_and_a_settings_object_give_the_same_analysis(three_runs, tmp_path):
    window = Window.parse("10:40")
    by_keywords = analyse(three_runs, window=window, jobs=1, cache_dir=tmp_path)
    by_object = analyse(three_runs, settings=TaskSettings(window=window, jobs=1, cache_dir=tmp_path))
    by_name = analyse(three_runs, settings=TaskSettings(window=window), engine="local", jobs=1)
    assert by_keywords.window == window and len(by_keywords.runs) == 3
    for other in (by_object, by_name):
        assert other.runs.equals(by_keywords.runs) and other.table2.equals(by_keywords.table2)
    assert not analyse(three_runs, jobs=1).runs.equals(by_keywords.runs)   # the window did apply


def test_worker_processes_read_with_the_settings_reader(three_runs, monkeypatch):
    """Two worker processes and no environment variable: the reader travels in the settings."""
    monkeypatch.setenv("FLIGHTLAB_ULOG_READER", "fast")   # a leftover variable no longer chooses anything
    readers = []
    analyse(three_runs, jobs=2, reader="pyulog", extract=operator.attrgetter("meta.reader"),
            on_result=lambda result: readers.append(result.extra))
    assert readers == ["pyulog"] * 3


# ----- the command line -----

@pytest.fixture
def captured(monkeypatch):
    """The settings the commands pass to the library (the work itself is not done)."""
    import flightlab.analysis.analyse
    import flightlab.report.build
    import flightlab.report.single

    seen = {}

    class Stop(Exception):
        pass

    def keep(name):
        def record(*args, settings=None, **kwargs):
            seen[name] = settings
            raise Stop
        return record

    monkeypatch.setattr(flightlab.analysis.analyse, "analyse", keep("analyse"))
    monkeypatch.setattr(flightlab.report.build, "build_report", keep("report"))
    monkeypatch.setattr(flightlab.report.single, "build_flight_report", keep("flight"))
    return seen


def test_both_commands_build_the_same_settings_from_the_same_options(three_runs, tmp_path, captured, monkeypatch):
    monkeypatch.setenv("FLIGHTLAB_CACHE", str(tmp_path / "cache"))
    mapping = tmp_path / "m.toml"
    options = ["--window", "5:50", "--jobs", "1", "--mapping", str(mapping), "--reader", "pyulog",
               "--out-dataset", str(tmp_path / "runs"), "--verify"]
    runner = CliRunner()
    runner.invoke(app, ["analyse", str(three_runs), *options])
    runner.invoke(app, ["report", str(three_runs), "-o", str(tmp_path / "r.html"), *options])
    expected = TaskSettings(window=Window("span", 5.0, 50.0), mapping=mapping, reader="pyulog",
                            cache_dir=tmp_path / "cache", jobs=1, dataset=str(tmp_path / "runs"), verify=True)
    assert captured["analyse"] == expected and captured["report"] == expected
    runner.invoke(app, ["report", str(LOG), "-o", str(tmp_path / "f.html"), "--no-cache", "--reader", "pyulog"])
    assert captured["flight"] == TaskSettings(reader="pyulog")


def test_shared_options_are_declared_once():
    """Each shared option has the same flags, help, type and default in both commands."""
    import typer

    commands = typer.main.get_command(app).commands
    params = {name: {p.name: p for p in commands[name].params} for name in ("analyse", "report")}
    for name in SHARED:
        a, r = params["analyse"][name], params["report"][name]
        assert (a.opts, a.help, a.default, type(a.type)) == (r.opts, r.help, r.default, type(r.type)), name
    assert "deprecated" in params["analyse"]["workers"].help.lower()


@pytest.mark.parametrize("name", FOLDER_ONLY)
def test_report_of_one_log_rejects_folder_only_options(name, tmp_path):
    flag = {"out_dataset": "--out-dataset"}.get(name, f"--{name}")
    value = {"manifest": [str(tmp_path / "m.toml")], "jobs": ["2"], "workers": ["2"], "engine": ["local"],
             "scheduler": ["tcp://h:8786"], "out_dataset": [str(tmp_path / "runs")], "verify": [],
             "mode": ["fleet"], "pages": []}[name]
    result = CliRunner().invoke(app, ["report", str(LOG), "-o", str(tmp_path / "f.html"), flag, *value])
    assert result.exit_code == 2 and result.stdout == ""
    assert one_line_error(result.stderr) == f"flightlab: error: {flag} applies to a folder, not to one log"
    assert not (tmp_path / "f.html").exists() and not (tmp_path / "runs").exists()


def test_report_of_a_folder_rejects_the_controller_of_one_log(three_runs, tmp_path):
    result = CliRunner().invoke(app, ["report", str(three_runs), "-o", str(tmp_path / "f.html"), "-c", "pd"])
    assert result.exit_code == 2 and result.stdout == ""
    assert one_line_error(result.stderr) == "flightlab: error: --controller applies to one log, not to a folder"
    assert not (tmp_path / "f.html").exists()


def test_workers_is_a_deprecated_alias_of_jobs(three_runs, captured):
    runner = CliRunner()
    result = runner.invoke(app, ["analyse", str(three_runs), "--workers", "3"])
    assert captured["analyse"].jobs == 3
    assert result.stderr.splitlines()[0] == "flightlab: warning: --workers is deprecated; use --jobs"
    runner.invoke(app, ["analyse", str(three_runs), "--workers", "2", "--jobs", "2"])
    assert captured["analyse"].jobs == 2
    captured.clear()
    result = runner.invoke(app, ["analyse", str(three_runs), "--workers", "2", "--jobs", "1"])
    assert result.exit_code == 2 and "analyse" not in captured
    assert "--workers 2 contradicts --jobs 1" in result.stderr.splitlines()[-1]


def test_dask_engine_without_the_extra_is_one_line(three_runs, monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name in ("dask", "distributed") else real(name, *a))
    for command in ("analyse", "report"):
        result = CliRunner().invoke(app, [command, str(three_runs), "--engine", "dask"])
        assert result.exit_code == 2 and result.stdout == ""
        assert one_line_error(result.stderr) == \
            "flightlab: error: --engine dask needs the dask extra: pip install 'flightlab[dask]'"
    with pytest.raises(ConfigError, match="needs the dask extra"):
        analyse(three_runs, engine="dask")


def test_a_dataset_row_key_changes_with_flightlabs_code(monkeypatch):
    """A run dataset's rows are reused only by the code that computed them."""
    from flightlab import code_digest

    before = TaskSettings().key()
    assert TaskSettings().key() == before
    monkeypatch.setattr(code_digest, "code_digest", lambda: "an edited metrics module")
    assert TaskSettings().key() != before
