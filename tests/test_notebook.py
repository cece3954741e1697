"""Notebook API: HTML summaries, DataFrames and figures; the README's notebook example runs."""
from __future__ import annotations

import re
import subprocess
import sys

import numpy as np
import pytest
from matplotlib.figure import Figure

import flightlab
from flightlab.errors import ConfigError

from conftest import REPO


def _readme_notebook_example() -> str:
    text = (REPO / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    (example,) = [b for b in blocks if ".plot(" in b]
    return example


def test_readme_notebook_example_runs(tmp_path, monkeypatch):
    (tmp_path / "sample_logs").symlink_to(REPO / "sample_logs")
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(compile(_readme_notebook_example(), "README.md", "exec"), namespace)
    flight, result = namespace["flight"], namespace["result"]
    html = flight._repr_html_()
    assert "bs-smc_paper-calibrated_run00.ulg.gz" in html and "73.00 s" in html and "controller" in html
    assert namespace["table"].shape == flight.table().shape and namespace["table"] is not flight.table()
    assert isinstance(namespace["fig"], Figure) and (tmp_path / "positions.png").stat().st_size > 10_000
    summary = result._repr_html_()
    assert "bs-smc (10 runs)" in summary and "pd (10 runs)" in summary and "(1351.6)" in summary
    assert len(namespace["runs"]) == 20 and set(namespace["runs"]["group"]) == {"bs-smc", "pd"}
    axes = namespace["fig"].axes
    assert len(axes) == 3 and [t.get_text() for t in axes[0].get_xticklabels()] == ["bs-smc", "pd"]


def test_flight_plots_draw_the_data():
    flight = flightlab.load(REPO / "sample_logs" / "pd_paper-calibrated_run01.ulg.gz")
    table = flight.to_pandas(rate_hz=50.0)
    fig = flight.plot("attitude", rate_hz=50.0)
    roll_line = fig.axes[0].get_lines()[0]
    np.testing.assert_allclose(roll_line.get_ydata(), np.degrees(table["roll"]))  # drawn in degrees
    errors = flight.plot("errors").axes[2].get_lines()[0].get_ydata()
    full = flight.to_pandas()
    np.testing.assert_allclose(errors, full["z"] - full["z_ref"])
    path = flight.plot("path").axes[0]
    np.testing.assert_allclose(path.get_lines()[0].get_xdata(), full["y"])
    assert len(flight.plot(["pwm_1", "pwm_2"]).axes) == 2
    assert flight.to_pandas(stream="position").equals(flight.streams["position"])
    with pytest.raises(ConfigError, match="unknown plot kind 'bogus'"):
        flight.plot("bogus")
    with pytest.raises(ConfigError, match="no column 'nope'"):
        flight.plot(["nope"])


def test_notebook_helpers_keep_matplotlib_unloaded_until_a_figure_is_drawn():
    code = ("import sys, flightlab; f = flightlab.load('sample_logs/pd_paper-calibrated_run00.ulg.gz'); "
            "f._repr_html_(); f.to_pandas(); assert 'matplotlib' not in sys.modules, 'matplotlib loaded'; "
            "f.plot(); assert 'matplotlib' in sys.modules")
    subprocess.run([sys.executable, "-c", code], cwd=REPO, check=True)
