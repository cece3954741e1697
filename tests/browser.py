"""Headless Chromium for the report tests: launch, and load a page under its own CSP."""
from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
from conftest import REPO
ARTIFACTS = REPO / "test-artifacts"

WATCH_CSP = ("window.__violations = [];"
             "document.addEventListener('securitypolicyviolation',"
             " (e) => window.__violations.push(e.violatedDirective + ' ' + e.blockedURI));")

PANEL_JS = """(name) => {
  const model = window.flightlabDocument.get_model_by_name(name);
  const view = Bokeh.index.find_one(model);
  const rect = view.el.getBoundingClientRect(), frame = view.frame.bbox;
  return {x0: rect.left + frame.x0, y0: rect.top + frame.y0, x1: rect.left + frame.x1, y1: rect.top + frame.y1,
          start: model.x_range.start, end: model.x_range.end};
}"""

CHART_FRAMES_JS = """(charts) => charts.map(([key, panels]) => {
  const box = document.getElementById(key + '-chart').getBoundingClientRect();
  const frames = [];
  for (let i = 0; i < panels; i++) {
    const view = Bokeh.index.find_one(window.flightlabDocument.get_model_by_name(key + '-p' + i));
    frames.push([view.frame.bbox.width, view.frame.bbox.height]);
  }
  return {key: key, width: box.width, height: box.height, frames: frames};
})"""
"""Every chart's box and its panels' plot-frame sizes [px] in one call: ``charts`` is a list of
(chart key, panel count)."""

LEGEND_JS = """(name) => {
  const model = window.flightlabDocument.get_model_by_name(name);
  const legend = model.above[0], view = Bokeh.index.find_one(model), legendView = Bokeh.index.find_one(legend);
  const rect = view.el.getBoundingClientRect(), box = legendView.bbox;
  return {x: rect.left + box.x0 + 12, y: rect.top + box.y0 + box.height / 2};
}"""


def need_chromium():
    if not CHROMIUM:
        if os.environ.get("CI") == "true":
            pytest.fail("chromium is not installed (.ci/run installs it)")
        pytest.skip("chromium is not installed")


def launch(playwright):
    return playwright.chromium.launch(
        executable_path=CHROMIUM,
        args=["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
              "--disable-background-networking", "--disable-component-update", "--disable-sync"])


class LoadedPage:
    """A report opened in a fresh page, recording requests, console problems and CSP violations."""

    def __init__(self, browser, path: Path, width: int = 1280) -> None:
        self.page = browser.new_page(viewport={"width": width, "height": 900})
        self.page.set_default_timeout(180_000)
        self.requests, self.problems = [], []
        self.page.on("request", lambda r: self.requests.append(r.url))
        self.page.on("console", lambda m: self.problems.append(m.text) if m.type in ("error", "warning") else None)
        self.page.on("pageerror", lambda e: self.problems.append(str(e)))
        self.page.add_init_script(WATCH_CSP)
        self.page.goto(path.as_uri())
        self.page.wait_for_load_state("load")
        if self.page.evaluate("typeof window.flightlabCharts !== 'undefined'"):
            self.page.evaluate("window.flightlabCharts.then(() => true)")

    def violations(self) -> list[str]:
        return self.page.evaluate("window.__violations")
