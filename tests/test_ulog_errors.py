"""Bad ULog input gives one clear error naming the file, or loads what is there."""
from __future__ import annotations

import numpy as np
import pytest
from typer.testing import CliRunner

import flightlab
from flightlab.cli import app
from flightlab.errors import LogFormatError, MissingDataError
from flightlab.io.ulog.writer import Topic, write_ulog


def _attitude_only(path):
    data = np.zeros(50, dtype=[("timestamp", "u8"), ("q", "f4", (4,))])
    data["timestamp"] = 1_000_000 + 10_000 * np.arange(50)
    data["q"][:, 0] = 1.0
    write_ulog(path, [Topic("vehicle_attitude", data)], {"sys_name": "PX4"}, {"MAV_TYPE": 2})


@pytest.mark.parametrize("content, message", [
    (b"", "empty file"),
    (b"hello world, not a log\n" * 10, "not a ULog file"),
    (b"ULog\x01\x12\x35\x01", "truncated inside the ULog header"),
])
def test_bad_files(tmp_path, content, message):
    path = tmp_path / "bad.ulg"
    path.write_bytes(content)
    with pytest.raises(LogFormatError, match=message) as info:
        flightlab.load(path)
    assert str(path) in str(info.value)


def test_missing_file_and_folder(tmp_path):
    with pytest.raises(LogFormatError, match="no such file"):
        flightlab.load(tmp_path / "nope.ulg")
    with pytest.raises(LogFormatError, match="is a folder"):
        flightlab.load(tmp_path)


def test_no_position_data(tmp_path):
    path = tmp_path / "attitude_only.ulg"
    _attitude_only(path)
    with pytest.raises(MissingDataError, match="no position data.*topics found: vehicle_attitude"):
        flightlab.load(path)


def test_truncated_log_loads_what_is_there(real_logs, tmp_path):
    data = (real_logs / "ulog" / "sample.ulg").read_bytes()
    cut = tmp_path / "cut.ulg"
    cut.write_bytes(data[: len(data) // 2])
    full, half = flightlab.load(real_logs / "ulog" / "sample.ulg"), flightlab.load(cut)
    assert any("truncated" in w for w in half.meta.warnings)
    assert not any("truncated" in w for w in full.meta.warnings)
    assert 0.3 * full.meta.duration_s < half.meta.duration_s < 0.7 * full.meta.duration_s
    n = len(half.streams["position"])
    assert np.array_equal(half.streams["position"]["x"].to_numpy(),
                          full.streams["position"]["x"].to_numpy()[:n])


def test_cli_error_is_one_line_exit_2(tmp_path):
    path = tmp_path / "bad.ulg"
    path.write_bytes(b"nope")
    result = CliRunner().invoke(app, ["export", str(path)])
    assert result.exit_code == 2
    assert result.output.strip().splitlines() == [
        f"flightlab: error: {path}: not a ULog file (the header does not start with the ULog magic bytes)"]
    result = CliRunner().invoke(app, ["info", str(path)])
    assert result.exit_code == 2 and "Traceback" not in result.output
