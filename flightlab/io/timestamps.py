"""Drop samples whose timestamps cannot be true, by one stated rule (docs/flight-format.md).

A damaged timestamp (one flipped bit, a stray write) shows up as a sample out of time
order, or as a sample far away in time from every other sample of the file. Real data
looks different: a logging gap is followed by more samples, and an appended data section
carries many samples of its own, so both are kept.

The rule, per topic instance:

0. **Type.** Timestamps are integer microseconds (ULog's ``uint64_t timestamp``, the MCAP
   readers' stamps). An instance whose timestamp field has another type (a damaged format
   definition reading it as a float) is ignored as a whole.
1. **Time order.** If the timestamps are not non-decreasing, keep the longest
   non-decreasing subsequence: the fewest samples are dropped that leave the rest in
   time order.
2. **Isolation**, for the topics that define the flight's time span (position and
   attitude, :data:`SPAN_TOPICS`): their samples are grouped into clusters separated by
   more than :data:`ISOLATION_S`, and a cluster in which no instance has more than one
   sample is dropped when some other cluster has an instance with more: a lone sample, or
   one sample of each at the same wrong time (a damaged compressed block gives several
   topics the same wrong time, so they cannot vouch for each other). Other topics keep such
   samples: sparse topics (a status published on change, an output instance logged once
   at boot) are real, and outside the flight's span they change nothing.
"""
from __future__ import annotations

from bisect import bisect_right
from collections.abc import Mapping

import numpy as np

ISOLATION_S = 2.0
"""Gap that separates two clusters of span-topic samples (rule 2) [s]."""

SPAN_TOPICS = frozenset({"vehicle_local_position", "vehicle_attitude"})
"""Topics whose first and last samples set t = 0 and the duration."""

_INT64_MAX = np.iinfo(np.int64).max


def as_microseconds(timestamps: np.ndarray) -> np.ndarray:
    """Timestamps as int64 [us]; unsigned values beyond the int64 range saturate."""
    values = np.asarray(timestamps)
    if values.dtype.kind == "u":
        return np.minimum(values, np.uint64(_INT64_MAX)).astype(np.int64)
    if values.dtype.kind == "f":
        values = np.nan_to_num(values, nan=float(_INT64_MAX), posinf=float(_INT64_MAX),
                               neginf=-float(_INT64_MAX))
        return np.clip(values, -9.2e18, 9.2e18).astype(np.int64)
    return values.astype(np.int64)


def ordered_mask(t: np.ndarray) -> np.ndarray:
    """Mask of a longest non-decreasing subsequence of ``t`` (all True if already ordered)."""
    n = len(t)
    keep = np.ones(n, dtype=bool)
    if n < 2 or bool(np.all(t[1:] >= t[:-1])):
        return keep
    tails: list[int] = []        # smallest tail value of a subsequence of each length
    tail_index: list[int] = []   # index of that tail
    parent = np.full(n, -1, dtype=np.int64)
    for k, value in enumerate(t.tolist()):
        length = bisect_right(tails, value)
        if length:
            parent[k] = tail_index[length - 1]
        if length == len(tails):
            tails.append(value)
            tail_index.append(k)
        else:
            tails[length] = value
            tail_index[length] = k
    keep[:] = False
    k = tail_index[-1]
    while k >= 0:
        keep[k] = True
        k = parent[k]
    return keep


def _lonely(t: np.ndarray, limit: float) -> np.ndarray:
    """Mask of the samples of the ordered series ``t`` with no other sample within ``limit``."""
    gaps = np.diff(t)
    lonely = np.ones(len(t), dtype=bool)
    lonely[1:] &= gaps > limit
    lonely[:-1] &= gaps > limit
    return lonely


def isolated(series: list[np.ndarray]) -> list[np.ndarray]:
    """Rule 2: masks of the samples to drop from each ordered timestamp series [us].

    The samples of all series are grouped into clusters: runs in time with no gap over
    :data:`ISOLATION_S`. A cluster in which no series has more than one sample is isolated
    (a lone sample, or one sample of each topic at the same wrong time: a damaged block) when
    another cluster is not; a file of single samples (a tiny test file) keeps them.
    Only a sample with no neighbour of its own series within the span can be in such a
    cluster, so a file without one is done after a difference per series.
    """
    limit = ISOLATION_S * 1e6
    series = [np.asarray(u, dtype=np.float64) for u in series]  # distances cannot overflow
    if not any(_lonely(u, limit).any() for u in series):
        return [np.zeros(len(u), dtype=bool) for u in series]
    t = np.concatenate(series + [np.zeros(0)])
    label = np.concatenate([np.full(len(u), k) for k, u in enumerate(series)] + [np.zeros(0, np.int64)])
    order = np.argsort(t, kind="stable")  # a merge of sorted runs
    cluster = np.zeros(len(t), dtype=np.int64)
    cluster[order[1:]] = np.cumsum(np.diff(t[order]) > limit)
    n_clusters = int(cluster.max()) + 1 if len(t) else 0
    per_series = np.bincount(cluster * len(series) + label, minlength=n_clusters * len(series))
    real = per_series.reshape(n_clusters, len(series)).max(axis=1, initial=0) > 1
    drop = ~real[cluster] if real.any() else np.zeros(len(t), dtype=bool)
    bounds = np.cumsum([0] + [len(u) for u in series])
    return [drop[a:b] for a, b in zip(bounds[:-1], bounds[1:])]


def clean_timestamps(topics: Mapping[str, list[Mapping[str, np.ndarray]]]
                     ) -> tuple[dict[str, list[dict[str, np.ndarray]]], list[str]]:
    """Apply the rule of this module to every topic instance.

    Parameters
    ----------
    topics : mapping
        Topic name -> instance tables, each with a ``timestamp`` column [us].

    Returns
    -------
    topics : dict
        The same tables, ``timestamp`` as int64 [us], without the dropped samples.
    warnings : list of str
        One line per topic instance that lost samples, with the count.
    """
    out: dict[str, list[dict[str, np.ndarray]]] = {name: list(instances) for name, instances in topics.items()}
    warnings = []
    stamped = []
    for name, instances in topics.items():
        for i, table in enumerate(instances):
            if "timestamp" not in table:
                continue
            kind = np.asarray(table["timestamp"]).dtype
            if kind.kind in "iu":
                stamped.append((name, i, table))
                continue
            out[name][i] = {k: np.asarray(v)[:0] for k, v in table.items()}
            warnings.append(f"{name} (instance {i}): timestamp field of type {kind}, not integer microseconds: "
                            "instance ignored")
    times, keeps = [], []
    for _, _, table in stamped:
        t = as_microseconds(table["timestamp"])
        keep = ordered_mask(t)
        times.append(t)
        keeps.append(keep)
    span = [j for j, (name, _, _) in enumerate(stamped) if name in SPAN_TOPICS]
    for j, drop in zip(span, isolated([times[j][keeps[j]] for j in span])):
        keeps[j][np.nonzero(keeps[j])[0][drop]] = False

    for (name, i, table), t, keep in zip(stamped, times, keeps):
        dropped = int(len(keep) - np.count_nonzero(keep))
        columns = {k: np.asarray(v) for k, v in table.items()}
        columns["timestamp"] = t
        if dropped:
            columns = {k: v[keep] if len(v) == len(keep) else v for k, v in columns.items()}
            warnings.append(f"{name} (instance {i}): dropped {dropped} of {len(keep)} samples whose "
                            "timestamp is out of time order or isolated from all other data")
        out[name][i] = columns
    return out, warnings
