"""The static figures of a page: charts written straight to SVG (:mod:`flightlab.report.svg`)."""
from __future__ import annotations

import base64
import io
import math
import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image

from flightlab.report.charts import Book, Chart, Line, Panel
from flightlab.report.svg import DATA_MARGIN, NICE_STEPS, _clip_id, chart_svg, nice_ticks, tick_labels

NS = {"s": "http://www.w3.org/2000/svg"}


def _svg(chart: Chart, book: Book) -> ET.Element:
    return ET.fromstring(chart_svg(chart, book))


def _pieces(d: str) -> list[np.ndarray]:
    """The points of each ``M x y l dx dy dx dy ...`` piece of path data (a move, relative steps)."""
    out = []
    for piece in d.split("M")[1:]:
        start, _, steps = piece.partition("l")
        numbers = [np.array(re.findall(r"-?[0-9.]+", part), float).reshape(-1, 2) for part in (start, steps)]
        out.append(np.cumsum(np.vstack(numbers), axis=0))
    return out


def _frame(root: ET.Element, index: int = 0) -> tuple[float, float, float, float]:
    rect = root.findall("s:clipPath/s:rect", NS)[index]
    return tuple(float(rect.get(k)) for k in ("x", "y", "width", "height"))


@settings(max_examples=300, deadline=None)
@given(low=st.floats(-1e6, 1e6), span=st.floats(1e-3, 1e6), length=st.floats(50, 2000),
       spacing=st.sampled_from([28.0, 60.0]))
def test_ticks_are_nice_inside_the_range_and_as_dense_as_their_spacing_allows(low, span, length, spacing):
    high = low + span
    values, step = nice_ticks(low, high, length, spacing)
    mantissa = step / 10 ** math.floor(math.log10(step) + 1e-12)
    assert any(math.isclose(mantissa, s, rel_tol=1e-9) for s in NICE_STEPS)
    assert step * length / span >= spacing * (1 - 1e-9)                  # far enough apart
    smaller = [s * 10 ** math.floor(math.log10(step) + 1e-12) for s in (*NICE_STEPS, 5.0 / 10)]
    finer = max((s for s in smaller if s < step * (1 - 1e-9)), default=None)
    assert finer is None or finer * length / span < spacing * (1 + 1e-9)  # and no nice step finer would do
    assert np.all(values >= low - 1e-9 * max(abs(low), span)) and np.all(values <= high + 1e-9 * max(abs(high), span))
    assert np.allclose(np.diff(values), step)
    assert len(values) >= math.floor(span / step)                        # every multiple of the step inside


def test_tick_labels_carry_the_decimals_of_their_step():
    assert tick_labels(np.array([-0.5, -0.25, 0.0, 0.25]), 0.25) == ["\u22120.50", "\u22120.25", "0.00", "0.25"]
    assert tick_labels(np.array([0.0, 20.0, 40.0]), 20.0) == ["0", "20", "40"]
    assert tick_labels(np.array([-1e-17, 0.1]), 0.1) == ["0.0", "0.1"]   # no "-0.0" from rounding
    assert tick_labels(np.array([1.5e9, 1.5e9 + 20]), 20.0) == ["1500000000", "1500000020"]
    assert tick_labels(np.array([0.0, 2.5e-6, 5e-6]), 2.5e-6) == ["0.0000000", "0.0000025", "0.0000050"]
    values, step = nice_ticks(1e12, 1e12 + 5, 600, 60)
    labels = tick_labels(values, step)
    assert len(set(labels)) == len(labels) == 11 and labels[1] == "1000000000000.5"   # a tiny span far from 0


def test_a_lone_sample_is_a_dot_and_any_key_names_its_clip_paths():
    book = Book()
    book.add("s", {"t": np.array([0.0, 1.0, 2.0]), "y": np.array([1.0, np.nan, 2.0])})
    text = chart_svg(Chart("c", [Panel("y", [Line("s", "t", "y", key="k")])]), book)
    (path,) = [p for p in ET.fromstring(text).iter("{%s}path" % NS["s"]) if p.get("id") == "k"]
    assert path.get("d").count("h0") == 2 and path.get("stroke-linecap") == "round"
    for key in ("a key", "a key'\"<b>&#)", "a_key"):     # "a key" and "a_key" stay apart
        root = ET.fromstring(chart_svg(Chart(key, [Panel("y", [Line("s", "t", "y")])]), book))
        (clip,) = root.findall("s:clipPath", NS)
        assert re.fullmatch(r"[A-Za-z0-9_-]+", clip.get("id"))
        assert root.find("s:g[@clip-path]", NS).get("clip-path") == f"url(#{clip.get('id')})"
    assert _clip_id("a key", 0) != _clip_id("a_key", 0)


def test_a_line_is_drawn_where_its_data_are():
    t = np.linspace(0.0, 10.0, 501)
    y = np.sin(t)
    y[200:210] = np.nan                                              # a gap breaks the line
    book = Book()
    book.add("s", {"t": t, "y": y})
    root = _svg(Chart("c", [Panel("y", [Line("s", "t", "y", key="the-line")])]), book)
    (path,) = [p for p in root.iter("{%s}path" % NS["s"]) if p.get("id") == "the-line"]
    pieces = _pieces(path.get("d"))
    assert len(pieces) == 2
    left, top, width, height = _frame(root)
    x0, x1 = -DATA_MARGIN * 10, 10 * (1 + DATA_MARGIN)
    y0, y1 = -1 - DATA_MARGIN * 2, 1 + DATA_MARGIN * 2
    for points in pieces:
        data_t = x0 + (points[:, 0] - left) / width * (x1 - x0)
        data_y = y0 + (top + height - points[:, 1]) / height * (y1 - y0)
        # each drawn point is a sample, to the 0.1 px the coordinates are written with
        nearest = np.abs(t[:, None] - data_t[None, :]).argmin(axis=0)
        assert np.abs(data_t - t[nearest]) == pytest.approx(0, abs=0.06 * (x1 - x0) / width)
        assert np.abs(data_y - np.sin(t[nearest])).max() < 0.06 * (y1 - y0) / height
    assert 190 <= len(pieces[0]) <= 200 and pieces[1][0, 0] > pieces[0][-1, 0]


def test_points_closer_than_half_a_pixel_collapse_but_the_ends_stay():
    t = np.linspace(0.0, 1.0, 100_000)
    book = Book()
    book.add("s", {"t": t, "y": np.ones_like(t)})
    root = _svg(Chart("c", [Panel("y", [Line("s", "t", "y", key="flat")])]), book)
    (path,) = [p for p in root.iter("{%s}path" % NS["s"]) if p.get("id") == "flat"]
    (points,) = _pieces(path.get("d"))
    left, _, width, _ = _frame(root)
    assert len(points) < 2.1 * width                                  # about one point per half pixel
    span = width / (1 + 2 * DATA_MARGIN)
    assert points[0, 0] == pytest.approx(left + DATA_MARGIN * span, abs=0.06)
    assert points[-1, 0] == pytest.approx(left + (1 + DATA_MARGIN) * span, abs=0.06)


def test_an_equal_aspect_map_keeps_a_circle_round():
    a = np.linspace(0, 2 * np.pi, 400)
    book = Book()
    book.add("s", {"e": 3.0 * np.cos(a) + 100.0, "n": 3.0 * np.sin(a)})
    chart = Chart("m", [Panel("North [m]", [Line("s", "e", "n", key="path")])], xlabel="East [m]",
                  equal_aspect=True, panel_height=420)
    root = _svg(chart, book)
    (path,) = [p for p in root.iter("{%s}path" % NS["s"]) if p.get("id") == "path"]
    (points,) = _pieces(path.get("d"))
    extent = points.max(axis=0) - points.min(axis=0)
    assert extent[0] == pytest.approx(extent[1], abs=0.3)
    left, top, width, height = _frame(root)
    assert (points.max(axis=0) - points.min(axis=0)).max() < min(width, height)


def test_an_image_is_its_grid_with_the_highest_row_on_top():
    book = Book()
    z = np.array([[0.0, 1.0, 2.0], [3.0, np.nan, 5.0]])              # rows along y, the second row higher
    book.add("s", {"x": np.array([0.0, 1.0, 2.0]), "y": np.array([10.0, 20.0]), "z": z.ravel()})
    root = _svg(Chart("img", [Panel("f [Hz]", [Line("s", "x", "y", kind="image", z="z", key="grid")])]), book)
    (image,) = root.iter("{%s}image" % NS["s"])
    assert image.get("id") == "grid" and image.get("preserveAspectRatio") == "none"
    png = base64.b64decode(image.get("href").split(",", 1)[1])
    pixels = np.asarray(Image.open(io.BytesIO(png)).convert("RGBA"))
    assert pixels.shape == (2, 3, 4)
    assert pixels[1, 0, :3].tolist() == [0x44, 0x01, 0x54]            # lowest value, bottom left: viridis' first
    assert pixels[0, 2, :3].tolist() == [0xFD, 0xE7, 0x24]            # highest, top right: its last
    assert pixels[0, 1, 3] == 0                                       # NaN: transparent
    left, top, width, height = _frame(root)                           # the cells fill the frame
    assert float(image.get("x")) == pytest.approx(left, abs=0.06)
    assert float(image.get("width")) == pytest.approx(width, abs=0.11)


def test_stacked_panels_share_x_and_label_it_once():
    book = Book()
    book.add("a", {"t": np.array([0.0, 5.0]), "y": np.array([1.0, 2.0])})
    book.add("b", {"t": np.array([2.0, 10.0]), "y": np.array([0.0, 1.0])})
    chart = Chart("s", [Panel("a", [Line("a", "t", "y", label="first")]),
                        Panel("b", [Line("b", "t", "y", label="second", dash="dashed")])])
    text = chart_svg(chart, book)
    root = ET.fromstring(text)
    assert [e.text for e in root.iter("{%s}text" % NS["s"])].count("time [s]") == 1
    labels = [e.text for e in root.iter("{%s}text" % NS["s"])]
    assert labels.count("10") == 1                                    # tick labels under the last panel only
    assert "first" in labels and "second" in labels                   # one legend for the figure
    ids = re.findall(r"id='([^']+)'", text)
    assert len(ids) == len(set(ids)) == 2 and all(i.startswith("s-") for i in ids)
    assert "stroke-dasharray" in text


def test_category_ticks_label_their_positions():
    book = Book()
    book.add("s", {"t": np.array([0.0, 1.0, 2.0]), "y": np.array([0.0, 1.0, 1.0])})
    chart = Chart("f", [Panel("mode", [Line("s", "t", "y", kind="step")], yticks=[(0.0, "off"), (1.0, "on")])])
    root = _svg(chart, book)
    labels = [e.text for e in root.iter("{%s}text" % NS["s"])]
    assert "off" in labels and "on" in labels
    _, top, _, height = _frame(root)
    on = next(e for e in root.iter("{%s}text" % NS["s"]) if e.text == "on")
    # y range is the categories +-0.5: "on" sits a quarter of the way down
    assert float(on.get("y")) == pytest.approx(top + height / 4 + 10.5 * 0.35, abs=0.06)
