"""A simulated flight opens in pyulog's own command-line tools (plain .ulg by default)."""
from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

import flightlab
from flightlab.cli import app


def _tool(name: str) -> str:
    found = shutil.which(name) or str(Path(sys.executable).with_name(name))
    assert Path(found).exists(), f"pyulog's {name} is not installed"
    return found


@pytest.fixture(scope="module")
def simulated(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("sim")
    result = CliRunner().invoke(app, ["simulate", "-c", "pd", "--runs", "1", "-o", str(out)])
    assert result.exit_code == 0, result.output
    (log,) = out.iterdir()
    return log


def test_simulate_writes_plain_ulog(simulated):
    assert simulated.name == "pd_paper-calibrated_run00.ulg"
    assert simulated.read_bytes()[:7] == b"ULog\x01\x12\x35"


def test_pyulog_tools_read_a_simulated_log(simulated, tmp_path):
    info = subprocess.run([_tool("ulog_info"), str(simulated)], capture_output=True, text=True, check=True).stdout
    for topic in ("vehicle_local_position", "vehicle_attitude", "trajectory_setpoint", "actuator_outputs",
                  "vehicle_status", "flightlab_true_state"):
        assert f" {topic} (0, " in info
    assert "flightlab_controller: pd" in info and "No Dropouts" in info
    subprocess.run([_tool("ulog2csv"), "-m", "vehicle_local_position,trajectory_setpoint", "-o", str(tmp_path),
                    str(simulated)], capture_output=True, text=True, check=True, cwd=tmp_path)
    position = pd.read_csv(tmp_path / f"{simulated.stem}_vehicle_local_position_0.csv")
    setpoint = pd.read_csv(tmp_path / f"{simulated.stem}_trajectory_setpoint_0.csv")
    flight = flightlab.load(simulated)
    pos = flight.streams["position"]
    assert len(position) == len(pos) == 7301
    assert position["timestamp"].iloc[0] == flight.meta.t0_us
    # pyulog's CSV holds the NED values flightlab reads as paper frame (z up)
    np.testing.assert_allclose(position["x"], pos["x"], rtol=0, atol=1e-6)
    np.testing.assert_allclose(-position["z"], pos["z"], rtol=0, atol=1e-6)
    np.testing.assert_allclose(-setpoint["position[2]"], flight.streams["reference"]["z_ref"], rtol=0, atol=1e-6)
    assert (position[["xy_valid", "z_valid"]] == 1).all().all()
    # the paper's mission climbs to a hover height above 1 m
    assert setpoint["position[2]"].min() < -1.0
