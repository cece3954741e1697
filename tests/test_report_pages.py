"""``report DIR --pages``: the static site of a folder's flights; ``report A B ...``: flights overlaid."""
from __future__ import annotations

import hashlib
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from browser import LoadedPage, launch, need_chromium
from conftest import REPO
from flightlab.cli import app
from flightlab.report.interactive import read_chart_data
from flightlab.report.overlay import CLIMB_M, LIFT_M
from flightlab.report.site import build_site, page_path
from flightlab.sources import resolve_source

SAMPLES = REPO / "sample_logs"
LOGS = ("bs-smc_paper-calibrated_run00.ulg.gz", "pd_paper-calibrated_run00.ulg.gz", "pd_paper-calibrated_run01.ulg.gz")
MB = 2**20


def invoke(*args: str):
    return CliRunner().invoke(app, [str(a) for a in args])


def one_line_error(result, fragment: str) -> None:
    lines = result.stderr.strip().splitlines()
    assert result.exit_code == 2 and len(lines) == 1, result.stderr
    assert lines[0].startswith("flightlab: error: ") and fragment in lines[0], lines[0]


def folder_of(tmp_path: Path, names=LOGS) -> Path:
    logs = tmp_path / "logs"
    logs.mkdir(exist_ok=True)
    for name in names:
        shutil.copy(SAMPLES / name, logs / name)
    return logs


def build(logs: Path, site: Path, cache: Path):
    return build_site(resolve_source(str(logs)), site, cache_dir=cache, jobs=1, command_line="test")


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("site")
    logs = folder_of(root)
    (logs / "broken.ulg").write_bytes(b"not a log at all")
    result = invoke("report", logs, "--pages", "-o", root / "site", "--jobs", "1", "--no-cache")
    assert result.exit_code == 0, result.output
    assert "3 flight pages built, 0 unchanged, 1 logs skipped" in result.stdout
    return root / "site"


def hrefs(html: str) -> list[str]:
    return re.findall(r"""(?:href|src)=['"]([^'"#]+)['"]""", html)


def index_rows(html: str) -> list[str]:
    return re.findall(r"<tr><td class='name'><a href='([^']+)'>", html)


def test_index_has_one_row_per_log_and_lists_the_bad_one(site):
    html = (site / "index.html").read_text()
    pages = index_rows(html)
    assert len(pages) == len(LOGS) and all(p.startswith("flights/") for p in pages)
    for name in LOGS:
        assert f">{name}</a></td>" in html
    skipped = html.split("<ul id='skipped'>")[1].split("</ul>")[0]
    assert "broken.ulg</code>: not a ULog file" in skipped
    assert sorted(p.name for p in (site / "flights").iterdir()) == sorted(Path(p).name for p in pages)
    # date, vehicle, duration, controller, firmware, mode time, warnings, IAE x/y/z
    row = html.split(">pd_paper-calibrated_run00.ulg.gz</a></td>")[1].split("</tr>")[0]
    assert re.findall(r"<td[^>]*>([^<]*)</td>", row)[:7] == ["–", "quadrotor", "73.0", "pd", "flightlab 0.1.0",
                                                            "AUTO_TAKEOFF 6 s, OFFBOARD 67 s", "0"]
    assert "<td data-v='1026.45" in row and ">1026.5</td>" in row


def test_every_link_resolves_both_ways(site):
    pages = [site / "index.html", site / "comparison.html", *(site / "flights").glob("*.html")]
    assert len(pages) == 2 + len(LOGS)
    for page in pages:
        links = hrefs(page.read_text())
        assert links, page
        for link in links:
            assert (page.parent / link).is_file(), (page, link)
    for flight in (site / "flights").glob("*.html"):
        assert "href='../index.html'" in flight.read_text()
    assert "href='comparison.html'" in (site / "index.html").read_text()
    assert "href='index.html'" in (site / "comparison.html").read_text()


def test_pages_share_one_asset_pinned_by_its_hash(site):
    (asset,) = (site / "assets").iterdir()
    digest = hashlib.sha256(asset.read_bytes()).hexdigest()
    assert asset.name == f"flightlab-{digest[:16]}.js"
    for flight in (site / "flights").glob("*.html"):
        html = flight.read_text()
        assert flight.stat().st_size <= 1 * MB
        assert f"<script src='../assets/{asset.name}'></script>" in html
        policy = re.search(r'content="([^"]+)"', html).group(1)
        assert "script-src 'self'" in policy and "default-src 'none'" in policy
        assert len(re.findall(r"<script>", html)) == 0      # nothing inline runs; the data block is JSON


def test_a_static_site_runs_no_script_file_and_its_pages_are_rebuilt_when_made_interactive(tmp_path):
    logs, site, cache = folder_of(tmp_path, LOGS[:2]), tmp_path / "site", tmp_path / "cache"
    static = build_site(resolve_source(str(logs)), site, cache_dir=cache, jobs=1, command_line="t", interactive=False)
    assert sorted(static.built) == sorted(LOGS[:2])
    assert not list(site.glob("assets/*.js"))
    for page in [*(site / "flights").glob("*.html"), site / "comparison.html"]:
        html = page.read_text()
        assert "<script" not in html.lower() and "<svg" in html, page.name
        assert page.name == "comparison.html" or page.stat().st_size <= 1 * MB, page.name
    interactive = build(logs, site, cache)
    assert sorted(interactive.built) == sorted(LOGS[:2])
    (asset,) = (site / "assets").glob("*.js")
    assert all(f"../assets/{asset.name}" in p.read_text() for p in (site / "flights").glob("*.html"))


def test_rerun_rebuilds_only_the_changed_pages(tmp_path):
    logs, site, cache = folder_of(tmp_path, LOGS[:2]), tmp_path / "site", tmp_path / "cache"
    first = build(logs, site, cache)
    assert sorted(first.built) == sorted(LOGS[:2]) and first.comparison
    stamps = {p.name: p.stat().st_mtime_ns for p in (site / "flights").iterdir()}
    index_stamp = (site / "index.html").stat().st_mtime_ns

    again = build(logs, site, cache)
    assert again.built == [] and sorted(again.kept) == sorted(LOGS[:2]) and not again.comparison
    assert {p.name: p.stat().st_mtime_ns for p in (site / "flights").iterdir()} == stamps
    assert (site / "index.html").stat().st_mtime_ns > index_stamp

    shutil.copy(SAMPLES / LOGS[2], logs / LOGS[2])
    added = build(logs, site, cache)
    assert added.built == [LOGS[2]] and added.comparison
    now = {p.name: p.stat().st_mtime_ns for p in (site / "flights").iterdir()}
    assert {k: v for k, v in now.items() if k in stamps} == stamps and len(now) == 3

    shutil.copy(SAMPLES / "bs-smc_paper-calibrated_run05.ulg.gz", logs / LOGS[0])     # other bytes, same name
    changed = build(logs, site, cache)
    assert changed.built == [LOGS[0]]
    (logs / LOGS[1]).unlink()
    removed = build(logs, site, cache)
    assert removed.built == [] and len(removed.removed) == 1 and len(list((site / "flights").iterdir())) == 2
    assert f">{LOGS[1]}</a>" not in (site / "index.html").read_text()


def aligned_columns(html: str) -> dict[str, dict[str, np.ndarray]]:
    return {name: cols for name, cols in read_chart_data(html)[1].items() if name.startswith("flight")}


def test_two_flights_aligned_at_takeoff_take_off_at_zero(tmp_path):
    out = tmp_path / "cmp.html"
    result = invoke("report", SAMPLES / LOGS[0], SAMPLES / LOGS[1], "-o", out, "--no-cache")
    assert result.exit_code == 0, result.output
    html = out.read_text()
    assert "take-off at 0.25 s" in html and "take-off at 0.54 s" in html
    flights = aligned_columns(html)
    assert sorted(flights) == ["flight0", "flight1"]
    for name, start in (("flight0", -0.25), ("flight1", -0.54)):
        t, z = flights[name]["t"], flights[name]["z"]
        assert t[0] == pytest.approx(start, abs=1e-5)
        ground = z[t <= 0].min()
        assert z[t <= 0].max() - ground <= LIFT_M                    # on the ground up to t = 0 ...
        climbed = t[np.flatnonzero(z - ground > CLIMB_M)[0]]
        assert 0 < climbed < 2.0                                     # ... and climbing right after
    # both flights fly the same mission: their references coincide once aligned at the first setpoint
    setpoint = tmp_path / "sp.html"
    assert invoke("report", SAMPLES / LOGS[0], SAMPLES / LOGS[1], "--align", "setpoint", "-o", setpoint,
                  "--no-cache").exit_code == 0
    assert "first setpoint at 0.00 s" in setpoint.read_text()
    assert "Every parameter has the same value in every flight." in html


def test_real_flights_aligned_at_takeoff(real_logs, tmp_path):
    out = tmp_path / "real.html"
    logs = [real_logs / "ulog" / "battery_brownout.ulg", real_logs / "ulog" / "quadrotor_local.ulg"]
    assert invoke("report", *logs, "-o", out, "--no-cache").exit_code == 0
    html = out.read_text()
    assert "take-off at 5.60 s" in html and "take-off at 7.40 s" in html
    flights = aligned_columns(html)
    assert flights["flight0"]["t"][0] == pytest.approx(-5.60215, abs=1e-4)
    assert flights["flight1"]["t"][0] == pytest.approx(-7.399663, abs=1e-4)
    assert re.search(r"(\d+) parameters differ between the flights", html)


@pytest.mark.parametrize("args, fragment", [
    (["{a}", "{samples}"], "sample_logs: a folder: with more than one SOURCE, each must be a log file"),
    (["{a}", "{tmp}/missing.ulg"], "missing.ulg: no such file"),
    (["{a}", "{b}", "--pages"], "--pages does not apply to flights overlaid"),
    (["{a}", "{b}", "--jobs", "2"], "--jobs does not apply to flights overlaid"),
    (["{a}", "{b}", "-c", "pd"], "--controller does not apply to flights overlaid"),
    (["{a}", "--align", "setpoint"], "--align applies to flights overlaid (two or more logs)"),
    (["{a}", "--pages"], "--pages applies to a folder, not to one log"),
    (["{samples}", "--pages", "-o", "{tmp}/file.txt"], "exists and is not a folder"),
])
def test_bad_combinations_exit_2_in_one_line(tmp_path, args, fragment):
    (tmp_path / "file.txt").write_text("x")
    names = {"{a}": str(SAMPLES / LOGS[0]), "{b}": str(SAMPLES / LOGS[1]), "{samples}": str(SAMPLES),
             "{tmp}": str(tmp_path)}
    filled = []
    for arg in args:
        for key, value in names.items():
            arg = arg.replace(key, value)
        filled.append(arg)
    if "-o" not in filled:
        filled += ["-o", str(tmp_path / "out.html")]
    one_line_error(invoke("report", *filled), fragment)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file.txt"]


def test_browser_index_sorts_and_filters(site):
    need_chromium()
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = launch(p)
        index = LoadedPage(browser, site / "index.html")
        page = index.page

        def column(i: int) -> list[str]:
            return page.eval_on_selector_all(
                "#flights tbody tr:not([hidden])", f"rows => rows.map(r => r.cells[{i}].textContent)")

        iae = [h.strip() for h in page.eval_on_selector_all("#flights th", "hs => hs.map(h => h.textContent)")
               ].index("IAE x")
        page.click(f"#flights th:nth-child({iae + 1})")
        ascending = [float(v) for v in column(iae)]
        assert ascending == sorted(ascending) and len(ascending) == len(LOGS)
        page.click(f"#flights th:nth-child({iae + 1})")
        assert [float(v) for v in column(iae)] == sorted(ascending, reverse=True)
        page.click("#flights th:nth-child(1)")
        assert column(0) == sorted(LOGS)
        page.fill("#filter", "pd run01")
        assert column(0) == ["pd_paper-calibrated_run01.ulg.gz"] and page.text_content("#shown") == "1 of 3 flights"
        page.fill("#filter", "")
        assert len(column(0)) == 3
        assert index.violations() == [] and index.problems == []
        flight = LoadedPage(browser, next((site / "flights").glob("pd_*.html")))
        assert flight.violations() == [] and flight.problems == []
        (asset,) = (site / "assets").iterdir()
        assert flight.requests[1:] == [asset.as_uri()]                  # the shared script file, nothing else
        assert flight.page.evaluate("window.flightlabDocument.all_models.size") > 100
        browser.close()


def test_a_site_of_object_storage_downloads_each_object_once(tmp_path, monkeypatch):
    """An fsspec URL as the folder: each object is downloaded once (its hash then comes from the
    source index), a rerun downloads and rebuilds nothing, and an added object only that one."""
    import fsspec
    from fsspec.implementations.memory import MemoryFileSystem

    fs = fsspec.filesystem("memory")
    upload = lambda name: fs.pipe_file(f"/site-fleet/{name}", (SAMPLES / name).read_bytes())  # noqa: E731
    reads, cat_file = [], MemoryFileSystem.cat_file
    monkeypatch.setattr(MemoryFileSystem, "cat_file",
                        lambda self, path, *args, **kwargs: reads.append(Path(path).name) or cat_file(self, path, *args,
                                                                                                     **kwargs))
    site, cache = tmp_path / "site", tmp_path / "cache"
    run = lambda: build_site(resolve_source("memory://site-fleet"), site, cache_dir=cache, jobs=1,  # noqa: E731
                             command_line="test")
    try:
        for name in LOGS[:2]:
            upload(name)
        first = run()
        assert sorted(first.built) == sorted(LOGS[:2]) and first.comparison
        assert sorted(reads) == sorted(LOGS[:2])
        again = run()
        assert again.built == [] and sorted(again.kept) == sorted(LOGS[:2]) and not again.comparison
        assert len(reads) == 2
        upload(LOGS[2])
        added = run()
        assert added.built == [LOGS[2]] and added.comparison and reads[2:] == [LOGS[2]]
        html = (site / "index.html").read_text()
        assert sorted(index_rows(html)) == sorted(page_path(name) for name in LOGS)
        assert all((site / link).is_file() for link in hrefs(html))
    finally:
        fs.rm("/site-fleet", recursive=True)
