"""The comparison report: content, escaping, and how it renders in headless Chromium, in both modes."""
from __future__ import annotations

import re
from pathlib import Path

import pytest
from typer.testing import CliRunner

from browser import ARTIFACTS, LEGEND_JS, PANEL_JS, LoadedPage, launch, need_chromium
from flightlab.cli import app
from flightlab.report.build import build_report
from flightlab.report.page import script_hash
from flightlab.io.simlog import write_sim_ulog
from flightlab.sim.runner import simulate

from conftest import REPO
HOSTILE = "<script>alert(1)</script>"
MODES = ("interactive", "static")


@pytest.fixture(scope="module", params=MODES)
def sample_report(request, tmp_path_factory):
    out = tmp_path_factory.mktemp("report") / f"sample-{request.param}.html"
    args = ["report", str(REPO / "sample_logs"), "-o", str(out)] + (["--static"] if request.param == "static" else [])
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    return request.param, out


def shipped_csp(html: str) -> str:
    return re.search(r"http-equiv='Content-Security-Policy' content=\"([^\"]+)\"", html).group(1)


def check_scripts(html: str, mode: str) -> None:
    """Static pages run no script; interactive ones only their own inline scripts, each hashed in the CSP."""
    policy = shipped_csp(html)
    assert "default-src 'none'" in policy and "unsafe-eval" not in policy
    executable = re.findall(r"<script>(.*?)</script>", html, flags=re.S)
    if mode == "static":
        assert "<script" not in html.lower() and "script-src" not in policy
        return
    allowed = re.search(r"script-src ([^;]+)", policy).group(1).split()
    assert len(executable) == 3 and sorted(allowed) == sorted(script_hash(s) for s in executable)
    tags = re.findall(r"<script[^>]*>", html, flags=re.I)
    assert all(t in ("<script>", "<script type='application/json' id='flightlab-charts'>") for t in tags), tags


def test_report_contents(sample_report):
    mode, path = sample_report
    html = path.read_text()
    for number in range(2, 14):
        assert f"id='fig-{number}'" in html and f"<b>Figure {number}.</b>" in html
    assert "id='table-2'" in html and "1351.63" in html and "662.48" in html
    check_scripts(html, mode)
    # no resource is referenced from anywhere (SVG namespace URIs are names, not requests)
    refs = re.findall(r"""(?:src|href)\s*=\s*["']([^"']+)""", html.split("<script>")[0])
    assert all(r.startswith(("#", "data:")) for r in refs), refs
    assert "bs-smc_paper-calibrated_run01.ulg.gz (median IAE)" in html
    assert "id='overlay-positions'" in html and "id='iae-distribution'" in html and "id='replay-pd'" in html
    assert "<td class='name'>paired t-test</td>" in html and "Welch" not in html   # the findings' own tests
    assert "sha256" in html and "flightlab report" in html
    assert "bs-smc: solid; pd: dashed" in html   # overlays: colour and dash per controller
    assert "<td class='name'>bs-smc</td>" in html   # the group cell does not wrap
    assert path.stat().st_size <= 8 * 2**20
    if mode == "interactive":  # as a site's page, its scripts in the shared asset file: <= 1 MB
        scripts = re.findall(r"<script>(.*?)</script>", html, flags=re.S)
        assert len(html.encode()) - sum(len(s.encode()) for s in scripts) <= 2**20


def _hostile_folder(tmp_path: Path) -> Path:
    folder = tmp_path / "odd & <folder>"
    folder.mkdir()
    for run in range(2):
        result = simulate("pd", seed=run, wind="none")
        result.settings["controller"] = HOSTILE
        result.settings["gains"] = "\"quoted' & <b>bold</b>"
        write_sim_ulog(result, folder / f"odd $x$ <b>&amp; 'run' {run}.ulg")
    (folder / "<img src=x onerror=alert(2)>.ulg").write_bytes(b"junk")
    return folder


@pytest.fixture(scope="module")
def hostile_folder(tmp_path_factory):
    return _hostile_folder(tmp_path_factory.mktemp("hostile"))


@pytest.mark.parametrize("mode", MODES)
def test_log_strings_are_escaped(hostile_folder, tmp_path, mode):
    out = build_report(hostile_folder, tmp_path / "odd.html", jobs=1, command_line="test",
                       interactive=mode == "interactive")
    html = out.read_text()
    check_scripts(html, mode)
    outside_scripts = re.sub(r"<script>.*?</script>", "", html, flags=re.S)
    assert "<script" not in outside_scripts.replace("<script type='application/json' id='flightlab-charts'>", "")
    assert "<img" not in html.lower() and "<b>bold" not in html
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in html
    assert "&lt;img src=x onerror=alert(2)&gt;.ulg" in html   # the skipped file, listed as text
    assert "odd $x$ &lt;b&gt;&amp;amp; &#x27;run&#x27; 0.ulg" in html


def test_real_logs_report(real_logs, tmp_path):
    out = build_report(real_logs / "ulog", tmp_path / "real.html", jobs=1, command_line="test")
    html = out.read_text()
    assert "id='fig-2'" in html and "id='fig-7'" in html   # one group: the unlabelled real flights
    skipped = html.split("id='skipped'>")[1].split("</ul>")[0]
    for name in ("sample.ulg", "sample_appended_multiple.ulg", "quadrotor_local.ulg", "sample_log_small.ulg"):
        assert name in skipped
    assert "not a quadrotor" in skipped and "vehicle&#x27;s own controller" in html
    assert "true IAE" not in html   # real logs have no true state: neither the columns nor their note


def test_findings_are_shown_first(tmp_path, monkeypatch):
    from flightlab.analysis import analyse as analyse_module

    real = analyse_module.analyse

    def with_findings(*args, **kwargs):
        result = real(*args, **kwargs)
        result.findings = [dict(result.findings[0], text="BS+SMC tracks x better than PD <by far>.",
                                test="<b>t</b>")]
        return result

    monkeypatch.setattr("flightlab.report.build.analyse", with_findings)
    html = build_report(REPO / "sample_logs", tmp_path / "f.html", command_line="test", interactive=False).read_text()
    assert html.index("<h2>Findings</h2>") < html.index("<h2>Table 2</h2>")
    assert "<li>BS+SMC tracks x better than PD &lt;by far&gt;.</li>" in html and "<b>t</b>" not in html
    assert html.index("id='forest'") < html.index("id='verdicts'") < html.index("id='findings'")


def test_report_in_headless_chromium(sample_report):
    need_chromium()
    from playwright.sync_api import sync_playwright

    mode, path = sample_report
    with sync_playwright() as p:
        browser = launch(p)
        loaded = LoadedPage(browser, path)
        page = loaded.page
        for key in [f"fig-{n}" for n in range(2, 14)] + ["table-2", "overlay-positions", "iae-distribution"]:
            box = page.locator(f"#{key}").bounding_box()
            assert box and box["width"] > 300 and box["height"] > 100, key
            if key.startswith("fig-"):
                inner = page.locator(f"#{key} svg" if mode == "static" else f"#{key}-chart").bounding_box()
                assert inner and inner["width"] > 300 and inner["height"] > 200, key
        ARTIFACTS.mkdir(exist_ok=True)
        page.screenshot(path=str(ARTIFACTS / f"report-{mode}.png"), full_page=False)
        page.locator("#fig-7").screenshot(path=str(ARTIFACTS / f"report-{mode}-fig7.png"))
        assert loaded.violations() == []
        browser.close()
    assert loaded.requests == [path.as_uri()]
    assert loaded.problems == []
    assert (ARTIFACTS / f"report-{mode}.png").stat().st_size > 10_000


@pytest.mark.parametrize("sample_report", ["interactive"], indirect=True)
def test_zoom_is_linked_and_legend_hides(sample_report):
    need_chromium()
    from playwright.sync_api import sync_playwright

    _, path = sample_report
    with sync_playwright() as p:
        browser = launch(p)
        page = LoadedPage(browser, path).page
        page.locator("#fig-2").scroll_into_view_if_needed()
        before = [page.evaluate(PANEL_JS, f"fig-2-p{i}") for i in range(3)]
        box = before[0]
        y = (box["y0"] + box["y1"]) / 2
        page.mouse.move(box["x0"] + 0.3 * (box["x1"] - box["x0"]), y)
        page.mouse.down()
        page.mouse.move(box["x0"] + 0.5 * (box["x1"] - box["x0"]), y, steps=5)
        page.mouse.up()
        after = [page.evaluate(PANEL_JS, f"fig-2-p{i}") for i in range(3)]
        width = before[0]["end"] - before[0]["start"]
        for a in after:   # every panel now shows about a fifth of the time axis, the same span
            assert 0.1 * width < a["end"] - a["start"] < 0.3 * width
            assert (a["start"], a["end"]) == (after[0]["start"], after[0]["end"])
        legend = page.evaluate(LEGEND_JS, "fig-2-p0")
        visible = "(n) => window.flightlabDocument.get_model_by_name(n).above[0].items[0].renderers.map(r => r.visible)"
        assert page.evaluate(visible, "fig-2-p0") == [True, True, True]
        page.mouse.click(legend["x"], legend["y"])
        assert page.evaluate(visible, "fig-2-p0") == [False, False, False]   # hidden in all three panels
        browser.close()


def test_hostile_report_runs_no_script(hostile_folder, tmp_path):
    need_chromium()
    from playwright.sync_api import sync_playwright

    out = build_report(hostile_folder, tmp_path / "odd.html", jobs=1, command_line="test")
    with sync_playwright() as p:
        browser = launch(p)
        page = browser.new_page()
        page.set_default_timeout(180_000)
        dialogs = []
        page.on("dialog", lambda d: (dialogs.append(d.message), d.dismiss()))
        page.goto(out.as_uri())
        page.wait_for_load_state("load")
        page.evaluate("window.flightlabCharts.then(() => true)")
        assert page.get_by_text(HOSTILE).count() > 0   # shown as text
        browser.close()
    assert dialogs == []


def test_table2_per_state_beside_the_published_values():
    import pandas as pd

    from flightlab.analysis.analyse import Analysis
    from flightlab.report.html import table2_html

    row = {f"{p}{k}_{a}": v for p in ("", "true_") for a in "xyz"
           for k, v in (("iae", 1300.0), ("ci95", 20.0), ("sigma", 0.08))}
    t2 = pd.DataFrame([{"group": "bs-smc", "runs": 10, **row}]).set_index("group")
    html = table2_html(Analysis(pd.DataFrame(), t2, pd.DataFrame()))
    assert "id='table-2' class='table-2' data-state='estimated'" in html
    assert "id='table-2-true' class='table-2' data-state='true'" in html
    assert "Table 2, true state (simulated logs only)" in html
    assert html.count("<th>bs-smc</th><th>published</th>") == 2 and html.count("<td class='pub'>1351.63</td>") == 2
