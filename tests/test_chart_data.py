"""The packed chart data of interactive pages: what the browser decodes is what was drawn, to the
quantisation step each source asked for."""
from __future__ import annotations

import numpy as np

from flightlab.report.charts import LINE_LEVELS, SPREAD_LEVELS
from flightlab.report.interactive import EXACT_UP_TO, pack_sources, unpack_sources


def _noisy_line(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return (np.sin(np.linspace(0, 20, n)) + 0.05 * rng.standard_normal(n)).astype(np.float32)


def test_each_source_decodes_within_half_a_step_of_its_own_levels():
    line, spread = _noisy_line(5000, 1), _noisy_line(5000, 2)
    spread[100:120] = np.nan
    short = np.array([1.2345678, -3.5, 7e-4], dtype=np.float32)
    sources = {"rep": {"y": line}, "others": {"y": spread}, "marks": {"y": short}}
    decoded = unpack_sources(*pack_sources(sources, {"rep": LINE_LEVELS, "others": SPREAD_LEVELS}))
    for name, levels in (("rep", LINE_LEVELS), ("others", SPREAD_LEVELS)):
        values = sources[name]["y"]
        step = (np.nanmax(values) - np.nanmin(values)) / (levels - 1)
        got = decoded[name]["y"]
        assert np.array_equal(np.isnan(got), np.isnan(values))
        error = np.nanmax(np.abs(got - values))
        rounding = 2 * np.finfo(np.float32).eps * np.nanmax(np.abs(values))  # decoded values are float32
        assert error <= 0.5 * step + rounding and error > 0.25 * step   # the step asked for, not a finer one
    assert len(short) <= EXACT_UP_TO and np.array_equal(decoded["marks"]["y"], short)


def test_fewer_levels_pack_smaller():
    sources = {"others": {"y": _noisy_line(20000, 3)}}
    fine = pack_sources(sources, {"others": LINE_LEVELS})[2]
    coarse = pack_sources(sources, {"others": SPREAD_LEVELS})[2]
    assert len(coarse) < 0.8 * len(fine)
