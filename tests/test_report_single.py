"""The single-flight report: sections, one-line notes where data is missing, sizes, and rendering."""
from __future__ import annotations

import re

from typer.testing import CliRunner

from browser import ARTIFACTS, CHART_FRAMES_JS, LoadedPage, launch, need_chromium
from flightlab.cli import app
from flightlab.report.interactive import read_chart_data
from flightlab.report.single import build_flight_report
from flightlab.io.simlog import write_sim_log
from flightlab.sim.runner import simulate

from conftest import REPO
SAMPLE = REPO / "sample_logs" / "bs-smc_paper-calibrated_run00.ulg.gz"
SECTIONS = ("tracking", "attitude", "rates", "motors", "setpoints", "battery", "vibration", "modes", "estimator",
            "metrics", "parameters")


def test_cli_single_flight_report_of_a_simulated_log(tmp_path):
    out = tmp_path / "one.html"
    result = CliRunner().invoke(app, ["report", str(SAMPLE), "-o", str(out)])
    assert result.exit_code == 0, result.output
    html = out.read_text()
    for key in SECTIONS:
        assert f"<h2 id='section-{key}'>" in html, key
    for figure in ("tracking", "attitude", "rates", "motors", "setpoints", "mode-timeline", "estimator"):
        assert f"id='{figure}'" in html, figure
    # the simulator logs its battery, but no accelerometer, attitude setpoints or default parameters
    assert "No battery data" not in html and "id='battery'" in html
    assert "No accelerometer data in this log (sensor_combined)." in html
    assert "No setpoints (vehicle_attitude_setpoint) in this log" in html
    assert "The log carries no default parameter values" in html
    assert "replayed (bs-smc)" in html and "iae_paper_x" in html and "AUTO" not in html.split("id='modes'")[0]


def test_single_flight_report_of_an_mcap_log(tmp_path):
    log = write_sim_log(simulate("pd", seed=3, wind="none"), tmp_path / "pd.mcap")
    html = build_flight_report(log, tmp_path / "pd.html", command_line="test", interactive=False).read_text()
    assert "<script" not in html.lower() and "id='motors'" in html and "replayed (pd)" in html


def test_real_log_sections(real_logs, tmp_path):
    log = real_logs / "ulog" / "quadrotor_local.ulg"
    html = build_flight_report(log, tmp_path / "q.html", command_line="test").read_text()
    for figure in ("battery", "vibration", "attitude", "rates", "estimator", "mode-timeline"):
        assert f"id='{figure}'" in html, figure
    params = html.split("<table id='parameters'>")[1].split("</table>")[0]
    assert "<td class='name'>MPC_XY_VEL_MAX_DN</td>" not in params    # only parameters that differ
    assert re.search(r"<td class='name'>MAV_TYPE</td><td>2</td><td>0</td>", params)
    assert "horizontal position invalid" in html


def test_largest_real_log_report_size(real_logs, tmp_path):
    largest = max((real_logs / "ulog").glob("*.ulg"), key=lambda p: p.stat().st_size)
    out = build_flight_report(largest, tmp_path / "largest.html", command_line="test")
    assert out.stat().st_size <= 5 * 2**20


IN_BROWSER = ("battery_brownout.ulg", "motor_failure.ulg", "sample.ulg")
"""Real logs whose pages a browser renders: the newest firmware's full topic set, an older one's
(actuator_controls, ekf2_innovations) and one without a land detector; every real log's page is built."""


def test_every_real_ulog_renders(real_logs, tmp_path):
    need_chromium()
    from playwright.sync_api import sync_playwright

    ARTIFACTS.mkdir(exist_ok=True)
    logs = sorted((real_logs / "ulog").glob("*.ulg"))
    assert logs and set(IN_BROWSER) <= {log.name for log in logs}
    pages = {log.name: build_flight_report(log, tmp_path / f"{log.stem}.html", command_line="test") for log in logs}
    for name, out in pages.items():   # every page carries its charts and their data
        charts, sources = read_chart_data(out.read_text())
        assert charts and sources, name
    with sync_playwright() as p:
        browser = launch(p)
        for log in (real_logs / "ulog" / name for name in IN_BROWSER):
            out = pages[log.name]
            loaded = LoadedPage(browser, out)
            page = loaded.page
            charts = page.evaluate("JSON.parse(document.getElementById('flightlab-charts').textContent)"
                                   ".charts.map((c) => [c.key, c.panels.length])")
            assert charts, log.name
            for chart in page.evaluate(CHART_FRAMES_JS, charts):
                assert chart["width"] > 300 and chart["height"] > 100, (log.name, chart["key"])
                for i, (width, height) in enumerate(chart["frames"]):
                    assert width > 200 and height > 40, (log.name, chart["key"], i)
            page.screenshot(path=str(ARTIFACTS / f"flight-{log.stem}.png"))
            assert loaded.violations() == [], log.name
            assert loaded.requests == [out.as_uri()], log.name
            assert loaded.problems == [], (log.name, loaded.problems[:3])
            page.close()
        browser.close()
