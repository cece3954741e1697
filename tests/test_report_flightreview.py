"""The flight page's Flight Review sections on real logs: series and values against pyulog's reading of
the same topics, the parity table against Flight Review's plot list, and both renderings in Chromium."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from pyulog import ULog

from browser import ARTIFACTS, LoadedPage, launch, need_chromium
from conftest import REPO
from flightlab.io.flight_topics import FLIGHT_PAGE_TOPICS, read_flight_topics
from flightlab.report.decimate import envelope, envelope_time
from flightlab.report.flight_sections import table
from flightlab.report.flight_sections.series import SeriesSection
from flightlab.report.flight_sections.spectra import SPECTROGRAM_COLUMNS, spectrogram
from flightlab.report.interactive import read_chart_data
from flightlab.report.single import build_flight_report

PARITY = REPO / "docs" / "flight-review-parity.md"
PLOTS = REPO / "tests" / "data" / "flight_review_plots.txt"
GPS_LOG = "quadrotor_local.ulg"      # PX4 v1.16, GPS receiver without a fix under interference
PAGE_LOGS = (GPS_LOG, "sample_log_small.ulg", "motor_failure.ulg", "sample_px4_events.ulg",
             "sample_appended_multiple.ulg")


def page_data(html: str) -> tuple[dict, dict]:
    """The interactive page's charts by key and its sources (decoded float32 columns)."""
    charts, sources = read_chart_data(html)
    return {c["key"]: c for c in charts}, sources


def assert_drawn(drawn: np.ndarray, values: np.ndarray, atol: float = 0.0) -> None:
    """``drawn`` is ``values`` as a page carries them: within half a 16-bit step of their range
    (:func:`flightlab.report.interactive.pack_sources`) and float32 rounding, NaN where they are."""
    values = np.asarray(values, dtype=np.float64)
    finite = values[np.isfinite(values)]
    step = (finite.max() - finite.min()) / 65534 if len(finite) else 0.0
    np.testing.assert_allclose(drawn, values, rtol=2e-7, atol=max(step / 2 * 1.001, atol))


@pytest.fixture(scope="module")
def pages(real_logs, tmp_path_factory):
    """log name -> (html, charts, sources) of its interactive flight page."""
    out = tmp_path_factory.mktemp("pages")
    built = {}
    for name in PAGE_LOGS:
        html = build_flight_report(real_logs / "ulog" / name, out / f"{name}.html", command_line="test").read_text()
        built[name] = (html, *page_data(html))
    return built


def _ulog(real_logs: Path, name: str, topics: list[str]) -> ULog:
    return ULog(str(real_logs / "ulog" / name), topics)


def _t0(html_path_log: Path) -> int:
    from flightlab.io import load

    return load(html_path_log).meta.t0_us


def _lines(chart: dict) -> list[dict]:
    return [line for panel in chart["panels"] for line in panel["lines"]]


def test_gps_noise_and_uncertainty_equal_the_topic(pages, real_logs):
    html, charts, sources = pages[GPS_LOG]
    gps = _ulog(real_logs, GPS_LOG, ["vehicle_gps_position"]).get_dataset("vehicle_gps_position").data
    t0 = _t0(real_logs / "ulog" / GPS_LOG)
    noise = charts["gps-noise"]
    assert [len(p["lines"]) for p in noise["panels"]] == [1, 1, 2]
    assert [ln["label"] for ln in _lines(noise)] == ["noise per ms", "jamming indicator", "jamming state",
                                                     "spoofing state"]
    for line, field in zip(_lines(noise), ("noise_per_ms", "jamming_indicator", "jamming_state", "spoofing_state")):
        src = sources[line["source"]]
        assert_drawn(src["v"], gps[field].astype(np.float32))
        assert_drawn(src["t"], (gps["timestamp"].astype(np.int64) - t0) / 1e6, atol=1e-4)
    # the interference: noise 60-84 per ms, the jamming indicator 4-32, and no fix at any time
    assert (gps["noise_per_ms"].min(), gps["noise_per_ms"].max()) == (60, 84)
    assert (gps["jamming_indicator"].min(), gps["jamming_indicator"].max()) == (4, 32)
    uncertainty = charts["gps-uncertainty"]
    assert len(_lines(uncertainty)) == 7
    sats = next(ln for ln in _lines(uncertainty) if ln["label"] == "satellites used")
    assert_drawn(sources[sats["source"]]["v"], gps["satellites_used"].astype(np.float32))
    assert "No GPS fix in this log (vehicle_gps_position): no GPS track." in html


def test_series_sections_equal_their_topics(pages, real_logs):
    _, charts, sources = pages[GPS_LOG]
    u = _ulog(real_logs, GPS_LOG, ["cpuload", "battery_status", "sensor_combined", "vehicle_imu_status"])
    cpu = u.get_dataset("cpuload").data
    lines = _lines(charts["cpu"])
    assert [ln["label"] for ln in lines] == ["CPU load", "RAM usage"]
    assert_drawn(sources[lines[0]["source"]]["v"], cpu["load"].astype(np.float32))
    assert_drawn(sources[lines[1]["source"]]["v"], cpu["ram_usage"].astype(np.float32))
    battery = u.get_dataset("battery_status").data
    power = charts["power"]
    assert [p["ylabel"] for p in power["panels"]] == ["voltage [V]", "current [A]", "discharged [mAh]",
                                                      "remaining [0..1]", "resistance [mΩ]"]
    resistance = power["panels"][-1]["lines"][0]
    assert_drawn(sources[resistance["source"]]["v"], battery["internal_resistance_estimate"] * 1e3)
    # 20,236 accelerometer samples: drawn as their min/max envelope, per axis
    accel = u.get_dataset("sensor_combined").data
    lines = _lines(charts["raw-accel"])
    assert len(lines) == 3 and len(accel["timestamp"]) == 20236
    for i, line in enumerate(lines):
        assert_drawn(sources[line["source"]]["v"],
                     envelope(accel[f"accelerometer_m_s2[{i}]"]).astype(np.float32))
    t0 = _t0(real_logs / "ulog" / GPS_LOG)
    assert_drawn(sources[lines[0]["source"]]["t"],
                 envelope_time((accel["timestamp"].astype(np.int64) - t0) / 1e6), atol=1e-4)
    imus = [d for d in u.data_list if d.name == "vehicle_imu_status"]
    vib = charts["vibration-metrics"]["panels"][0]["lines"]
    assert len(vib) == len(imus) == 2
    for line, d in zip(vib, sorted(imus, key=lambda d: d.multi_id)):
        assert_drawn(sources[line["source"]]["v"], d.data["accel_vibration_metric"].astype(np.float32))


def test_sampling_regularity_is_the_interval_between_samples(pages, real_logs):
    _, charts, sources = pages["sample_log_small.ulg"]
    u = _ulog(real_logs, "sample_log_small.ulg", ["sensor_combined", "estimator_status"])
    stamps = u.get_dataset("sensor_combined").data["timestamp"].astype(np.int64)
    delta, slip = _lines(charts["sampling"])
    assert_drawn(sources[delta["source"]]["v"], np.append(np.diff(stamps), 0).astype(np.float32))
    assert_drawn(sources[slip["source"]]["v"],
                 u.get_dataset("estimator_status").data["time_slip"] * 1e6)


def test_outputs_rc_and_vtol_controls(pages, real_logs):
    _, charts, sources = pages["sample_log_small.ulg"]
    u = _ulog(real_logs, "sample_log_small.ulg", ["actuator_controls_1", "input_rc", "actuator_outputs"])
    c1 = u.get_dataset("actuator_controls_1").data
    lines = _lines(charts["controls-1"])
    assert [ln["label"] for ln in lines] == ["roll", "pitch", "yaw", "thrust"]
    assert_drawn(sources[lines[3]["source"]]["v"], c1["control[3]"].astype(np.float32))
    rc = u.get_dataset("input_rc").data
    varying = [i for i in range(18) if f"values[{i}]" in rc and np.any(rc[f"values[{i}]"] != rc[f"values[{i}]"][0])]
    raw_panel = next(p for p in charts["rc"]["panels"] if p["ylabel"] == "raw RC [us]")
    assert [ln["label"] for ln in raw_panel["lines"]] == [f"channel {i + 1}" for i in varying]
    outputs = {p["ylabel"]: len(p["lines"]) for p in charts["outputs"]["panels"]}
    for instance, ylabel in ((0, "main outputs"), (1, "AUX outputs")):
        data = u.get_dataset("actuator_outputs", instance).data
        n = sum(np.any(data[f"output[{i}]"] != data[f"output[{i}]"][0]) for i in range(16))
        assert outputs.get(ylabel, 0) == n


def test_flags_are_the_ones_set_in_flight(pages, real_logs):
    _, charts, sources = pages[GPS_LOG]
    flags = _ulog(real_logs, GPS_LOG, ["failsafe_flags"]).get_dataset("failsafe_flags").data
    expected = [f.replace("_", " ") for f in flags if f != "timestamp" and not f.startswith("mode_req_")
                and flags[f].max() >= 1 and not (f in ("auto_mission_missing", "offboard_control_signal_lost")
                                                 and flags[f].min() >= 1)]
    assert expected
    assert sorted(ln["label"] for ln in _lines(charts["failsafe-flags"])) == sorted(expected)
    assert [ln["label"] for ln in _lines(charts["failsafe-state"])] == ["in failsafe", "user took over"]
    # an older log: the innovation-check bits of estimator_status, only those set
    _, old, _ = pages["sample_log_small.ulg"]
    status = _ulog(real_logs, "sample_log_small.ulg", ["estimator_status"]).get_dataset("estimator_status").data
    bits = status["innovation_check_flags"].astype(np.int64)
    candidates = [("health flags (vel, pos, hgt)", status["health_flags"]),
                  ("timeout flags (vel, pos, hgt)", status["timeout_flags"]),
                  ("velocity check", bits & 1), ("horizontal position check", (bits >> 1) & 1),
                  ("vertical position check", (bits >> 2) & 1), ("mag x, y, z checks", (bits >> 3) & 7),
                  ("yaw check", (bits >> 6) & 1), ("airspeed check", (bits >> 7) & 1),
                  ("sideslip check", (bits >> 8) & 1), ("height to ground check", (bits >> 9) & 1),
                  ("optical flow x, y checks", (bits >> 10) & 3)]
    expected = [label for label, v in candidates if v.max() > 0] or ["health flags (vel, pos, hgt)"]
    assert [ln["label"] for ln in _lines(old["estimator-flags"])] == expected


def test_logged_messages_and_folded_text(pages, real_logs):
    html = pages[GPS_LOG][0]
    u = _ulog(real_logs, GPS_LOG, [])
    table_html = html.split("<table id='messages'>")[1].split("</table>")[0]
    rows = re.findall(r"<tr><td>([-\d.]+)</td><td class='name'>(\w+)</td><td style='text-align:left'>(.*?)</td></tr>",
                      table_html)
    assert len(rows) == len(u.logged_messages) == 11
    from html import escape

    assert [r[2] for r in rows] == [escape(m.message) for m in u.logged_messages]
    assert [r[1] for r in rows] == [m.log_level_str() for m in u.logged_messages]
    assert "<details id='boot_console_output'>" in html and "<details id='perf_top_postflight'>" in html
    assert "<details id='hardfault_plain-3'><summary>Hard fault (3 of 3)" in pages["sample_appended_multiple.ulg"][0]


def test_text_of_the_log_is_the_same_from_either_parser(real_logs):
    from flightlab.io.ulog.file import read_bytes
    from flightlab.io.ulog.topics import _read_with_pyulog, read_topics

    for name in (GPS_LOG, "sample_px4_events.ulg"):
        path = real_logs / "ulog" / name
        fast, slow = read_topics(path, ()), _read_with_pyulog(path, read_bytes(path), ())
        assert fast.log_lines == slow.log_lines and fast.log_lines, name
        assert fast.info_multiple.keys() == slow.info_multiple.keys(), name


def test_spectrogram_of_a_tone_peaks_at_its_frequency():
    rate, tone = 400.0, 80.0
    t = np.arange(0, 120, 1 / rate)
    rng = np.random.default_rng(1)
    axes = [np.sin(2 * np.pi * tone * t) + 0.1 * rng.standard_normal(len(t)) for _ in range(3)]
    times, freq, grid = spectrogram(t, axes)
    assert grid.shape == (len(freq), len(times)) == (129, SPECTROGRAM_COLUMNS)
    assert np.all(np.abs(freq[np.argmax(grid, axis=0)] - tone) <= rate / 256)
    assert np.allclose(np.diff(times), times[1] - times[0], atol=1 / rate) and 0 < times[0] and times[-1] < 120
    assert len(spectrogram(t[:4000], [a[:4000] for a in axes])[0]) == (4000 - 256) // 128 + 1     # half-overlapping segments
    # the tone's power: amplitude 1 in three axes is 3 * 0.5 W spread over the Hann window's band
    assert 10 * np.log10(3 * 0.5 / (1.5 * rate / 256)) - 3 < grid.max() < 10 * np.log10(3 * 0.5 / (rate / 256)) + 1


def test_spectrograms_are_coarse_images(pages):
    for name, (html, charts, sources) in pages.items():
        for key in ("accel-spectrogram", "gyro-spectrogram"):
            (line,) = _lines(charts[key])
            assert line["kind"] == "image", (name, key)
            src = sources[line["source"]]
            assert len(src["psd"]) == len(src["t"]) * len(src["f"]) and len(src["t"]) <= SPECTROGRAM_COLUMNS
        assert len(html.encode()) <= 5 * 2**20, name


def _parity_rows() -> list[list[str]]:
    lines = PARITY.read_text().split("| Flight Review plot |")[1].splitlines()[2:]
    return [[cell.strip() for cell in line.strip().strip("|").split("|")] for line in lines if line.startswith("|")]


def test_parity_table_rows_are_flight_reviews_plots():
    names = [ln for ln in PLOTS.read_text().splitlines() if ln and not ln.startswith("#")]
    rows = _parity_rows()
    assert [r[0] for r in rows] == names
    assert "26c87079f2ae7b98aedd4344ff35a3f769c3de01" in PLOTS.read_text() and \
        "26c87079f2ae7b98aedd4344ff35a3f769c3de01" in PARITY.read_text()
    statuses = [r[3] for r in rows]
    assert set(statuses) <= {"shown", "not applicable", "missing"}
    summary = (f"{statuses.count('shown')} shown, {statuses.count('not applicable')} not applicable,\n"
               f"{statuses.count('missing')} missing")
    assert summary in PARITY.read_text()


def _ids(html: str) -> list[str]:
    """The element ids of a page (its scripts left out)."""
    return re.findall(r"""\sid=['"]([^'"]+)['"]""", re.sub(r"<script[^>]*>.*?</script>", "", html, flags=re.S))


def test_every_id_on_a_flight_page_is_its_own(pages, real_logs, tmp_path):
    """A section's heading and its figure used to share an id (``#tracking``): links and
    ``getElementById`` reached one of them only."""
    static = build_flight_report(real_logs / "ulog" / GPS_LOG, tmp_path / "static.html", interactive=False,
                                 command_line="test").read_text()
    for name, html in [*((n, v[0]) for n, v in pages.items()), (f"{GPS_LOG} static", static)]:
        ids = _ids(html)
        assert len(ids) > 40 and len(ids) == len(set(ids)), (name, sorted(i for i in set(ids) if ids.count(i) > 1))
        assert "section-tracking" in ids and "tracking" in ids, name


def test_shown_rows_are_on_a_real_page_and_missing_rows_in_no_real_log(pages, real_logs):
    rows = _parity_rows()
    for name, _, section, status, _ in rows:
        if status != "shown":
            continue
        key = section.lstrip("#")
        heading = f"<h2 id='section-{key}'>"
        assert any(heading in html or f"<table id='{key}'>" in html for html, _, _ in pages.values()), name
        assert any(key in charts or f"<table id='{key}'>" in html or heading in html and
                   html.split(heading)[1].split("<h2")[0].count("<table") for html, charts, _ in
                   pages.values()), name
    logs = sorted((real_logs / "ulog").glob("*.ulg"))
    for name, reads, _, status, _ in rows:
        if status != "missing":
            continue
        topics = re.findall(r"`([a-z0-9_]+)`", reads)
        assert topics, name
        for log in logs:
            assert not read_flight_topics(log, topics).topics, (name, log.name)


def test_every_topic_a_section_reads_is_read_for_the_page():
    sections = [v for v in vars(table).values() if isinstance(v, SeriesSection)]
    read = {s.topic for section in sections for panel in section.panels for s in panel.series}
    assert read <= set(FLIGHT_PAGE_TOPICS), read - set(FLIGHT_PAGE_TOPICS)


def test_mcap_page_shows_the_sections_of_its_px4_topics(real_logs, tmp_path):
    from flightlab.convert import convert

    mcap = tmp_path / "events.mcap"
    convert(real_logs / "ulog" / "sample_px4_events.ulg", mcap)
    html = build_flight_report(mcap, tmp_path / "events.html", command_line="test").read_text()
    charts, sources = page_data(html)
    ulog_charts = page_data(build_flight_report(real_logs / "ulog" / "sample_px4_events.ulg", tmp_path / "u.html",
                                                command_line="test").read_text())[0]
    for key in ("gps-noise", "gps-uncertainty", "cpu", "power", "raw-accel", "accel-spectrogram", "failsafe-flags"):
        assert key in charts and key in ulog_charts, key
        assert len(_lines(charts[key])) == len(_lines(ulog_charts[key])), key
    assert "Logged messages are read from ULog files only" in html


@pytest.mark.parametrize("interactive, names", [(True, (GPS_LOG, "sample_log_small.ulg")), (False, (GPS_LOG,))],
                         ids=["interactive", "static"])
def test_flight_page_renders_under_its_policy(real_logs, tmp_path, interactive, names):
    need_chromium()
    from playwright.sync_api import sync_playwright

    ARTIFACTS.mkdir(exist_ok=True)
    mode = "interactive" if interactive else "static"
    with sync_playwright() as p:
        browser = launch(p)
        for name in names:
            out = build_flight_report(real_logs / "ulog" / name, tmp_path / f"{name}-{mode}.html",
                                      interactive=interactive, command_line="test")
            loaded = LoadedPage(browser, out)
            page = loaded.page
            if interactive:
                images = page.evaluate("""() => Array.from(window.flightlabDocument.all_models)
                    .filter((m) => m.type === 'GlyphRenderer' && m.glyph.type === 'Image').length""")
                assert images == 4, name
                box = page.locator("#accel-spectrogram-chart").bounding_box()
                assert box and box["width"] > 300 and box["height"] > 200
            else:
                assert "<script" not in out.read_text().lower()
                assert page.locator("#accel-spectrogram svg image").count() == 1
            page.screenshot(path=str(ARTIFACTS / f"flightreview-{Path(name).stem}-{mode}.png"), full_page=True)
            assert loaded.violations() == [], name
            assert loaded.requests == [out.as_uri()], name
            assert loaded.problems == [], (name, loaded.problems[:3])
            page.close()
        browser.close()
