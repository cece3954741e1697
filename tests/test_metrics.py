"""Metrics on analytic error signals; windows with NaN references."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from flightlab.analysis.metrics import error_metrics
from flightlab.analysis.window import Window
from flightlab.analysis.thresholds import check_thresholds
from flightlab.errors import ConfigError

T = np.arange(7300) / 100.0


def test_constant_error():
    m = error_metrics(T, np.full(7300, 0.2))
    assert m["iae_paper"] == pytest.approx(0.2 * 7300)       # sum of |e_k| over 7300 samples
    assert m["iae"] == pytest.approx(0.2 * 73.0)             # integral in m s
    assert m["ise"] == pytest.approx(0.04 * 73.0)
    assert m["rmse"] == pytest.approx(0.2) and m["max"] == pytest.approx(0.2)
    assert m["itae"] == pytest.approx(0.2 * 0.01 * 0.01 * 7299 * 7300 / 2)


def test_ramp_and_sine():
    ramp = error_metrics(T, -0.01 * T)
    assert ramp["iae"] == pytest.approx(0.01 * 0.01 * 0.01 * 7299 * 7300 / 2)
    assert ramp["max"] == pytest.approx(0.7299)
    sine = error_metrics(T, 0.5 * np.sin(2 * np.pi * T))   # 73 whole periods
    assert sine["iae"] == pytest.approx(0.5 * 2 / np.pi * 73.0, rel=1e-3)  # 100 samples a period
    assert sine["rmse"] == pytest.approx(0.5 / np.sqrt(2), rel=1e-4)


def test_other_grid_rate_keeps_the_paper_convention():
    t50 = np.arange(3650) / 50.0
    assert error_metrics(t50, np.full(3650, 0.2), rate_hz=50.0)["iae_paper"] == pytest.approx(0.2 * 7300)


def test_windows_and_nan_references():
    table = pd.DataFrame({"t": T, "x_ref": np.where(T < 10, np.nan, 0.0), "y_ref": 0.0, "z_ref": 0.0})
    assert Window("reference").mask(table).sum() == 6300
    assert Window.parse("20:30").mask(table).sum() == 1001
    assert Window.parse("whole").mask(table).all()
    assert "full position reference" in Window().describe()
    e = np.where(T < 10, np.nan, 0.1)
    assert error_metrics(T, e)["samples"] == 6300
    with pytest.raises(ConfigError, match="START:END"):
        Window.parse("soon")


def test_the_reference_window_leaves_out_the_take_off_modes():
    from flightlab.flight import ModeSegment

    table = pd.DataFrame({"t": T, "x_ref": 0.0, "y_ref": 0.0, "z_ref": 0.0})
    modes = [ModeSegment(0.0, 6.0, 17, "AUTO_TAKEOFF"), ModeSegment(6.0, 40.0, 14, "OFFBOARD"),
             ModeSegment(40.0, 45.0, 22, "AUTO_VTOL_TAKEOFF"), ModeSegment(45.0, 73.0, 3, "AUTO_MISSION")]
    mask = Window("reference").mask(table, modes)
    assert mask.sum() == 7300 - 600 - 500 and not mask[T < 6].any() and mask[(T >= 6) & (T < 40)].all()
    assert Window("whole").mask(table, modes).all() and Window.parse("0:10").mask(table, modes).sum() == 1001
    # a take-off the log ends in (a crash during it) leaves nothing, its last sample included
    assert not Window("reference").mask(table, [ModeSegment(0.0, float(T[-1]), 17, "AUTO_TAKEOFF")]).any()


def test_thresholds():
    t2 = pd.DataFrame({"iae_x": [1200.0, 1600.0]}, index=["bs-smc", "pd"])
    assert check_thresholds(t2, ["iae_x > 1500"]) == ["pd: iae_x = 1600 > 1500"]
    assert check_thresholds(t2, ["iae_x <= 1600"]) == ["bs-smc: iae_x = 1200 <= 1600", "pd: iae_x = 1600 <= 1600"]
    with pytest.raises(ConfigError):
        check_thresholds(t2, ["iae_x is big"])
