"""Min/max envelope decimation: peaks survive, and a decimated figure looks like the full one."""
from __future__ import annotations

from pathlib import Path

import matplotlib
import numpy as np
from PIL import Image

from flightlab.io import load
from flightlab.report.charts import Book
from flightlab.report.comparison import fill_book, series_chart
from flightlab.report.decimate import envelope, envelope_time
from flightlab.report.runs import GroupPlot, RunPlot
from flightlab.report.static import chart_png

from conftest import REPO


def test_envelope_keeps_extremes_in_order():
    t = np.arange(10_000) / 100.0
    y = np.sin(t)
    y[1234] = 5.0    # a one-sample spike
    y[7777] = -4.0
    y[5000:5100] = np.nan
    e, te = envelope(y, 100), envelope_time(t, 100)
    assert len(e) == len(te) == 200
    assert np.nanmax(e) == 5.0 and np.nanmin(e) == -4.0
    assert np.isnan(e[100:102]).all()      # an all-NaN column stays a gap
    assert np.all(np.diff(te) > 0) and te[0] == t[0] and te[-1] == t[-1]
    block = y[:100]
    assert list(e[:2]) == [block.min(), block.max()] if block.argmin() < block.argmax() else [block.max(), block.min()]


def test_short_lines_are_not_decimated():
    y = np.arange(50.0)
    assert np.array_equal(envelope(y, 100), y)


def _pixels(path: Path) -> np.ndarray:
    return np.asarray(Image.open(path).convert("RGB"), dtype=np.int16)


def test_decimated_figure_matches_full_data(tmp_path):
    """Figure 7 (controls, the most chattering signal) of three runs, from decimated and full data."""
    names = sorted(p.name for p in (REPO / "sample_logs").glob("bs-smc_*"))[:3]
    images = []
    for decimate in (True, False):
        group = GroupPlot("bs-smc", names[1])
        for name in names:
            table = load(REPO / "sample_logs" / name).table()
            group.runs.append(RunPlot.from_table(name, table, bold=name == names[1], decimate=decimate))
        book = Book()
        fill_book(book, [group])
        path = tmp_path / f"fig7-{decimate}.png"
        with matplotlib.rc_context({"lines.antialiased": False}):   # compare geometry, not edge blending
            chart_png(series_chart("fig-7", [group], "controls"), book, path)
        images.append(_pixels(path))
    decimated, full = images
    assert decimated.shape == full.shape
    differ = np.abs(decimated - full).max(axis=2) > 0
    assert differ.mean() < 0.01, f"{100 * differ.mean():.2f} % of pixels differ"
