"""The HTML report: content, escaping, and how it renders in headless Chromium."""
from __future__ import annotations

import os
import re
import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

from flightlab.cli import app
from flightlab.report.build import build_report
from flightlab.sim.log import write_sim_ulog
from flightlab.sim.runner import simulate

REPO = Path(__file__).resolve().parent.parent
ARTIFACTS = REPO / "test-artifacts"
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
HOSTILE = "<script>alert(1)</script>"


@pytest.fixture(scope="module")
def sample_report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report") / "sample.html"
    result = CliRunner().invoke(app, ["report", str(REPO / "sample_logs"), "-o", str(out)])
    assert result.exit_code == 0, result.output
    return out


def test_report_contents(sample_report):
    html = sample_report.read_text()
    for number in range(2, 14):
        assert f"id='fig-{number}'" in html and f"<b>Figure {number}.</b>" in html
    assert "id='table-2'" in html and "1351.63" in html and "662.48" in html
    assert "Content-Security-Policy" in html and "script-src" not in html.split("default-src 'none'")[0]
    assert "<script" not in html.lower()
    # no resource is referenced from anywhere (SVG namespace URIs are names, not requests)
    refs = re.findall(r"""(?:src|href)\s*=\s*["']([^"']+)""", html)
    assert all(r.startswith(("#", "data:")) for r in refs), refs
    assert "bs-smc_paper-smooth_run08.ulg.gz (median IAE)" in html
    assert "id='overlay-positions'" in html and "id='iae-distribution'" in html and "id='replay-pd'" in html
    assert "Welch t-test" in html and "sha256" in html and "flightlab report" in html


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


def test_log_strings_are_escaped(tmp_path):
    out = build_report(_hostile_folder(tmp_path), tmp_path / "odd.html", jobs=1, command_line="test")
    html = out.read_text()
    assert "<script" not in html.lower() and "<img" not in html.lower() and "<b>bold" not in html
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


def _browser(playwright):
    return playwright.chromium.launch(
        executable_path=CHROMIUM,
        args=["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
              "--disable-background-networking", "--disable-component-update", "--disable-sync"])


def _need_chromium():
    if not CHROMIUM:
        if os.environ.get("CI") == "true":
            pytest.fail("chromium is not installed (.ci/run installs it)")
        pytest.skip("chromium is not installed")


def test_report_in_headless_chromium(sample_report, tmp_path):
    _need_chromium()
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = _browser(p)
        page = browser.new_page(viewport={"width": 1280, "height": 900})
        requests, problems = [], []
        page.on("request", lambda r: requests.append(r.url))
        page.on("console", lambda m: problems.append(m.text) if m.type in ("error", "warning") else None)
        page.on("pageerror", lambda e: problems.append(str(e)))
        page.goto(sample_report.as_uri())
        page.wait_for_load_state("load")
        for key in [f"fig-{n}" for n in range(2, 14)] + ["table-2"]:
            box = page.locator(f"#{key}").bounding_box()
            assert box and box["width"] > 300 and box["height"] > 100, key
            if key.startswith("fig-"):
                svg = page.locator(f"#{key} svg").bounding_box()
                assert svg and svg["width"] > 300 and svg["height"] > 200, key
        ARTIFACTS.mkdir(exist_ok=True)
        page.screenshot(path=str(ARTIFACTS / "report.png"), full_page=False)
        page.locator("#fig-4").screenshot(path=str(ARTIFACTS / "report-fig4.png"))
        browser.close()
    assert requests == [sample_report.as_uri()]
    assert problems == []
    assert (ARTIFACTS / "report.png").stat().st_size > 10_000


def test_hostile_report_runs_no_script(tmp_path):
    _need_chromium()
    from playwright.sync_api import sync_playwright

    out = build_report(_hostile_folder(tmp_path), tmp_path / "odd.html", jobs=1, command_line="test")
    with sync_playwright() as p:
        browser = _browser(p)
        page = browser.new_page()
        dialogs = []
        page.on("dialog", lambda d: (dialogs.append(d.message), d.dismiss()))
        page.goto(out.as_uri())
        page.wait_for_load_state("load")
        assert page.get_by_text(HOSTILE).count() > 0   # shown as text
        browser.close()
    assert dialogs == []
