"""The comparison report's findings: the forest plot and statistics table against `analyse --format json`,
Table 2 on both states, in headless Chromium in both modes; the single-flight PWM line, the mapping
vehicle message and the text Table 2 header."""
from __future__ import annotations

import json
import re

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from browser import ARTIFACTS, LoadedPage, launch, need_chromium
from conftest import REPO
from flightlab.analysis.analyse import Analysis, table2_text
from flightlab.cli import app

MODES = ("interactive", "static")

MODELS = ("const all = window.flightlabDocument.all_models;"
          "const models = all instanceof Map ? [...all.values()] : [...all];")

CI_VALUES_JS = "(n) => {" + MODELS + """
  const out = [];
  for (let i = 0; i < n; i++) {
    const r = models.find((m) => m.tags && m.tags[0] === "forest-ci-" + i);
    out.push(r ? Array.from(r.data_source.data.x) : null);
  }
  return out;
}"""

POINTS_JS = "(tag) => {" + MODELS + """
  const r = models.find((m) => m.tags && m.tags[0] === tag);
  return r ? {x: Array.from(r.data_source.data.x), y: Array.from(r.data_source.data.y)} : null;
}"""

BOX_JS = """(id) => { const e = document.getElementById(id); if (!e) return null;
  const b = e.getBoundingClientRect(); return {x0: b.left, x1: b.right}; }"""


@pytest.fixture(scope="module")
def analysed():
    result = CliRunner().invoke(app, ["analyse", str(REPO / "sample_logs"), "--format", "json"])
    assert result.exit_code == 0, result.output
    return json.loads(result.output[result.output.index("{"):])


@pytest.fixture(scope="module", params=MODES)
def report(request, tmp_path_factory):
    out = tmp_path_factory.mktemp("findings") / f"sample-{request.param}.html"
    args = ["report", str(REPO / "sample_logs"), "-o", str(out)] + (["--static"] if request.param == "static" else [])
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    return request.param, out


def test_every_finding_carries_one_effect_test_and_outcome(analysed):
    from flightlab.analysis.findings import OUTCOMES

    everything = analysed["findings"]
    assert [f["kind"] for f in everything[12:]] == ["chattering", "regime"]
    for f in everything[12:]:   # what the controllers did: the same keys, on their own effect scales
        assert f["outcome"] in OUTCOMES and f["test"] and f["effect"]["unit"] == "%"
        assert f["effect"]["ci"][0] <= f["effect"]["estimate"] <= f["effect"]["ci"][1]
    findings = everything[:12]
    assert {f["kind"] for f in findings} == {"iae", "repeatability"}
    for f in findings:
        e = f["effect"]
        assert f["outcome"] in OUTCOMES and f["test"] and f["metric"].endswith(f["axis"])
        assert e["ci"][0] <= e["estimate"] <= e["ci"][1] and e["unit"] == "%"
        assert e["equivalence"] == pytest.approx([100 * (1 / 1.05 - 1), 5.0])
        if f["kind"] == "iae":   # the same numbers as the test rows, on the same scale
            assert (e["estimate"], e["ci"]) == (f["percent"], f["percent_ci"]) and e["published"] == f["published_percent"]
            assert f["p_holm"] >= f["p"] and f["test"] == "paired t-test"
        else:
            assert e["estimate"] == pytest.approx(100 * (f["ratio"] - 1))
            assert e["ci"] == pytest.approx([100 * (r - 1) for r in f["ratio_ci"]])
            assert f["p_holm"] >= f["p"] and f["test"] == "Pitman-Morgan (paired variances)"
    outcome = {(f["metric"], f["state"]): f["outcome"] for f in findings}
    # the sample campaign: bs-smc lower on x and z (estimated) supports the claim; in the true state x is
    # inconclusive and y equivalent within 5 %
    assert outcome[("IAE x", "estimated")] == "supports" and outcome[("IAE z", "estimated")] == "supports"
    assert outcome[("IAE y", "true")] == "equivalent" and outcome[("IAE x", "true")] == "inconclusive"


def page_text_has_controller_section(path, findings) -> bool:
    """The controller findings appear in the report's controller section, not in the forest plot."""
    from html import escape

    text = path.read_text()
    section = text[text.index("What the controllers did"):]
    return bool(findings) and all(escape(f["text"]) in section for f in findings)


def test_forest_plot_and_tables_in_chromium(report, analysed):
    need_chromium()
    from playwright.sync_api import sync_playwright

    mode, path = report
    findings = analysed["findings"][:12]   # Table 2's; the controller findings have their own section
    assert page_text_has_controller_section(path, analysed["findings"][12:])
    with sync_playwright() as p:
        browser = launch(p)
        loaded = LoadedPage(browser, path)
        page = loaded.page
        page.locator("#forest").scroll_into_view_if_needed()
        if mode == "interactive":
            drawn = page.evaluate(CI_VALUES_JS, len(findings) + 1)
            assert drawn[-1] is None   # one interval per finding, no more
            for f, x in zip(findings, drawn):
                assert x == pytest.approx(f["effect"]["ci"], rel=1e-6), f["text"]
            estimates = page.evaluate(POINTS_JS, "forest-estimate-0")["x"] + page.evaluate(POINTS_JS, "forest-estimate-1")["x"]
            assert estimates == pytest.approx([f["effect"]["estimate"] for f in findings], rel=1e-6)
            published = page.evaluate(POINTS_JS, "forest-published-0")["x"] + page.evaluate(POINTS_JS, "forest-published-1")["x"]
            assert published == pytest.approx([f["effect"]["published"] for f in findings], rel=1e-6)
        else:
            # the SVG's pixels back to percent, from the equivalence band's known edges
            band = page.evaluate(BOX_JS, "forest-band-0")
            low, high = findings[0]["effect"]["equivalence"]
            scale = (band["x1"] - band["x0"]) / (high - low)
            assert page.evaluate(BOX_JS, f"forest-ci-{len(findings)}") is None
            for i, f in enumerate(findings):
                box = page.evaluate(BOX_JS, f"forest-ci-{i}")
                lo, hi = (low + (box[k] - band["x0"]) / scale for k in ("x0", "x1"))
                # projecting caps reach half the line width (2.5 pt) past each end
                assert lo == pytest.approx(f["effect"]["ci"][0], abs=1.2) and hi == pytest.approx(f["effect"]["ci"][1], abs=1.2)
        verdicts = page.locator("#verdicts tr").all_inner_texts()[1:]
        assert len(verdicts) == len(findings)
        assert all(f["outcome"] in row and f["test"] in row for f, row in zip(findings, verdicts))
        stats = page.locator("#statistics tr").all_inner_texts()[1:]
        assert len(stats) == len(findings)
        for f, row in zip(findings, stats):
            assert f["state"] in row and f["test"] in row and f"{f['effect']['estimate']:.1f}" in row
            if f["p"] is not None:
                assert f"{f['p']:.3g}" in row and f"{f['p_holm']:.3g}" in row
        assert "Welch" not in page.locator("#statistics").inner_text()   # paired runs: paired tests only
        assert "estimated state" in page.locator("#table-2 caption").inner_text()
        assert "true state" in page.locator("#table-2-true caption").inner_text()
        true_x = {r["group"]: r["true_iae_x"] for r in analysed["table2"]}
        assert f"{true_x['bs-smc']:.1f}" in page.locator("#table-2-true").inner_text()
        assert page.locator("#findings-text").evaluate("e => e.open") is False   # sentences folded below
        ARTIFACTS.mkdir(exist_ok=True)
        page.locator("#forest").screenshot(path=str(ARTIFACTS / f"findings-forest-{mode}.png"))
        page.locator(".glance").screenshot(path=str(ARTIFACTS / f"findings-glance-{mode}.png"))
        page.locator("#table-2").screenshot(path=str(ARTIFACTS / f"table2-estimated-{mode}.png"))
        page.locator("#table-2-true").screenshot(path=str(ARTIFACTS / f"table2-true-{mode}.png"))
        assert loaded.violations() == []
        browser.close()
    assert loaded.problems == [] and loaded.requests == [path.as_uri()]
    assert (ARTIFACTS / f"findings-forest-{mode}.png").stat().st_size > 10_000
    assert path.stat().st_size <= 8 * 2**20


@pytest.mark.parametrize("log", ["motor_failure.ulg", "sample_px4_events.ulg"])   # nan %, and 14.3 % of PX4's
def test_single_flight_summary_says_why_pwm_is_not_compared(real_logs, tmp_path, log):
    from flightlab.report.single import build_flight_report

    html = build_flight_report(real_logs / "ulog" / log, tmp_path / "e.html", command_line="t",
                               interactive=False).read_text()
    summary = html.split("<table id='summary'>")[1].split("</table>")[0]
    assert "not compared: flown by another controller (the vehicle&#x27;s own controller)" in summary
    assert "nan" not in summary


def test_pwm_line_for_each_reason():
    from flightlab.flight import Flight, FlightMeta
    from flightlab.report.single import pwm_match

    def flight(choice, streams, controller=None):
        return Flight(FlightMeta(source="x.ulg", format="ulog", sha256="0", duration_s=1.0, t0_us=0,
                                 output_choice=choice, controller=controller), streams)

    pwm = {"pwm": pd.DataFrame({"t": [0.0], "pwm_1": [1500.0]})}
    summary = {"within_1pct_all": np.nan}
    assert pwm_match(flight("no actuator_outputs in the log", {}), "pd", summary) == "not compared: no PWM logged"
    assert pwm_match(flight("instance 0: 0-2047, not PWM", {}), "pd", summary) == \
        "not compared: outputs are not PWM (instance 0: 0-2047, not PWM)"
    assert pwm_match(flight("instance 0", pwm, "bs-smc"), "pd", summary) == \
        "not compared: flown by another controller (bs-smc)"
    assert pwm_match(flight("instance 0", pwm, "pd"), "pd", summary).startswith("not compared: no sample")
    assert pwm_match(flight("instance 0", pwm, "pd"), "pd", {"within_1pct_all": 0.987}) == "98.7 %"


def test_mapping_without_vehicle_says_how_to_fix_it(tmp_path):
    from test_mapping import POSITION, _mapping, _mocap

    folder = tmp_path / "cf"
    folder.mkdir()
    _mocap(folder / "run0.mcap", reference_every=1)
    mapping = _mapping(folder, POSITION + '[reference]\ntopic = "/planner/target"\ntime = "t"\nx = "x"\ny = "y"\n'
                       'z = "z"\n', "flightlab-mapping.toml")
    result = CliRunner().invoke(app, ["analyse", str(folder), "--no-cache", "--jobs", "1"])
    assert result.exit_code == 2
    assert (f'not a quadrotor (unknown): the log states no vehicle type; add vehicle = "quadrotor" at the top '
            f"level of the mapping {mapping}") in result.output
    mapping.write_text('vehicle = "quadrotor"\n' + mapping.read_text())
    assert CliRunner().invoke(app, ["analyse", str(folder), "--no-cache", "--jobs", "1"]).exit_code == 0


def test_one_group_table2_header_keeps_columns_apart():
    row = {"runs": 3}
    for prefix in ("",):
        for axis in "xyz":
            row |= {f"{prefix}iae_{axis}": 1234.5, f"{prefix}ci95_{axis}": 12.3, f"{prefix}sigma_{axis}": 0.012}
    t2 = pd.DataFrame([{"group": "crazyflie", **row}]).set_index("group")
    text = table2_text(Analysis(pd.DataFrame(), t2, pd.DataFrame()))
    header = [line for line in text.splitlines() if line.startswith("indicator")][0]
    assert header.split() == ["indicator", "crazyflie", "sigma", "crazyflie"]
    assert "crazyfliesigma" not in text
    cells = [line for line in text.splitlines() if line.startswith("IAE x")][0]
    assert cells.index("0.012") + len("0.012") == len(header)   # the sigma column ends under its heading


def _finding(groups, metric, state, estimate, ci, outcome, of="the geometric mean IAE", published=None):
    return {"groups": list(groups), "metric": metric, "state": state, "outcome": outcome, "test": "paired t-test",
            "p": 0.01, "p_holm": 0.03, "pairing": "paired", "text": "",
            "effect": {"quantity": f"{groups[0]} / {groups[1]} - 1", "of": of, "unit": "%", "estimate": estimate,
                       "ci": ci, "confidence": 0.95, "published": published, "equivalence": [-4.76, 5.0]}}


def test_forest_plot_of_three_groups_names_every_pair():
    from flightlab.report.charts import Book, forest_chart
    from flightlab.report.html import statistics_html

    pairs = [("bs-smc", "pd"), ("bs-smc", "px4"), ("pd", "px4")]
    findings = [_finding(p, "IAE x", "estimated", 10.0 * k, [10.0 * k - 3, 10.0 * k + 3], "difference")
                for k, p in enumerate(pairs)]
    findings.append(_finding(pairs[2], "sigma x", "estimated", 1.0, [None, float("inf")], "inconclusive", of="sigma"))
    book = Book()
    chart = forest_chart("forest", book, findings)
    assert [p.title for p in chart.panels] == ["effect on the geometric mean IAE", "effect on sigma"]
    assert [label for _, label in chart.panels[0].yticks] == [f"{a} vs {b}: IAE x, estimated" for a, b in pairs]
    intervals = [ln for p in chart.panels for ln in p.lines if ln.key and ln.key.startswith("forest-ci-")]
    assert [ln.key for ln in intervals] == [f"forest-ci-{i}" for i in range(4)]
    assert list(book.column(intervals[1], "x")) == [7.0, 13.0]
    # an unbounded interval reaches the plot's edges: 1.1 times the largest finite value drawn
    assert list(book.column(intervals[3], "x")) == pytest.approx([-25.3, 25.3])
    assert chart.xlabel.startswith("first / second group - 1 [%]")
    table = statistics_html(findings)
    assert table.count("<tr>") == 5 and "pd vs px4" in table and "bs-smc vs px4" in table


def test_fleet_report_draws_the_forest_plot(tmp_path):
    from flightlab.report.build import build_report

    html = build_report(REPO / "sample_logs", tmp_path / "fleet.html", command_line="t", interactive=False,
                        mode="fleet").read_text()
    assert html.index("id='forest'") < html.index("id='verdicts'") < html.index("id='table-2'")
    assert len(set(re.findall(r"id='forest-ci-(\d+)'", html))) == 12 and "id='table-2-true'" in html


def test_real_bag_mapped_without_vehicle_says_how_to_fix_it(real_logs, tmp_path):
    folder = tmp_path / "crazyflie"
    folder.mkdir()
    (folder / "simple_protobuf_vec3.mcap").symlink_to(real_logs / "mcap" / "simple_protobuf_vec3.mcap")
    mapping = folder / "flightlab-mapping.toml"
    mapping.write_text((REPO / "docs" / "examples" / "vec3-points.toml").read_text()
                       .replace('controller = "mocap"', 'controller = "crazyflie"'))
    result = CliRunner().invoke(app, ["analyse", str(folder), "--window", "whole", "--no-cache", "--jobs", "1"])
    assert result.exit_code == 2
    assert f'add vehicle = "quadrotor" at the top level of the mapping {mapping} (docs/mcap-mapping.md)' in result.output
