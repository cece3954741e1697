"""Reduce a line to what a figure can show: the min/max envelope per pixel column.

A line of n samples drawn into a figure w pixels wide cannot show more than two values per
column: the lowest and the highest. :func:`envelope` keeps exactly those, in the order they
occur, so peaks and chattering amplitude survive while the point count drops to 2 w.
"""
from __future__ import annotations

import numpy as np

PLOT_COLUMNS = 1400
"""Columns a bold line is decimated to: two per pixel of the 700-pixel plot area of a figure
8 in wide at 100 dpi (a column that straddles two pixels then still has its own extremes)."""

SPREAD_COLUMNS = 700
"""Columns for the thin lines of the other runs of a group (one per pixel; drawn 0.6 px wide in grey)."""


def envelope_index(n: int, columns: int = PLOT_COLUMNS) -> tuple[int, int]:
    """Samples per column and column count for a line of ``n`` samples (1 and n: no reduction)."""
    per = int(np.ceil(n / columns)) if columns > 0 else 1
    if per <= 2:
        return 1, n
    return per, int(np.ceil(n / per))


def envelope_time(t: np.ndarray, columns: int = PLOT_COLUMNS) -> np.ndarray:
    """Time axis of :func:`envelope` for samples at times ``t`` [s].

    A column's two points sit at the times of its first and last sample, so the decimated
    line spans exactly the original time range.
    """
    t = np.asarray(t, dtype=np.float64)
    per, bins = envelope_index(len(t), columns)
    if per == 1:
        return t
    first = np.arange(bins) * per
    last = np.minimum(first + per - 1, len(t) - 1)
    return np.column_stack([t[first], t[last]]).ravel()


def envelope(values: np.ndarray, columns: int = PLOT_COLUMNS) -> np.ndarray:
    """Min and max of each column of ``values``, in the order they occur (2 per column).

    Parameters
    ----------
    values : ndarray
        Samples on a uniform time grid (NaN allowed: an all-NaN column stays NaN, a gap).
    columns : int
        Pixel columns.

    Returns
    -------
    ndarray
        ``2 * bins`` values, aligned with :func:`envelope_time` of the same length; the input
        itself where it has no more than two samples per column.
    """
    values = np.asarray(values, dtype=np.float64)
    per, bins = envelope_index(len(values), columns)
    if per == 1:
        return values
    padded = np.full(per * bins, np.nan)
    padded[: len(values)] = values
    block = padded.reshape(bins, per)
    empty = np.isnan(block).all(axis=1)
    lo = np.argmin(np.where(np.isnan(block), np.inf, block), axis=1)
    hi = np.argmax(np.where(np.isnan(block), -np.inf, block), axis=1)
    rows = np.arange(bins)
    first = np.where(lo <= hi, block[rows, lo], block[rows, hi])
    second = np.where(lo <= hi, block[rows, hi], block[rows, lo])
    first[empty] = np.nan
    second[empty] = np.nan
    return np.column_stack([first, second]).ravel()


def decimated_book(book, charts, columns: int = PLOT_COLUMNS):
    """The sources ``charts`` draw from ``book``, each reduced to ``columns`` min/max columns.

    A source is reduced where its lines share one x column that never decreases and it holds
    more than two samples per column: the x column by :func:`envelope_time`, every other column
    by :func:`envelope`. Other sources are kept whole.

    Parameters
    ----------
    book : flightlab.report.charts.Book
    charts : list of flightlab.report.charts.Chart
    columns : int
        Pixel columns.

    Returns
    -------
    flightlab.report.charts.Book
        A new book; ``book`` is left as it is.
    """
    used = book.used_by(charts)
    xs: dict[str, set[str]] = {}
    for chart in charts:
        for panel in chart.panels:
            for line in panel.lines:
                xs.setdefault(line.source, set()).add(line.x)
    for name, cols in used.sources.items():
        (x,) = xs[name] if len(xs[name]) == 1 else (None,)
        t = cols.get(x) if x is not None else None
        if t is None or envelope_index(len(t), columns)[0] == 1 or not np.all(np.diff(t) >= 0):
            continue
        used.sources[name] = {c: (envelope_time(v, columns) if c == x else envelope(v, columns)).astype(np.float32)
                              for c, v in cols.items()}
    return used
