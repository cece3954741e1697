"""A study's statistics: the paired effect per cell, Holm over the family, simultaneous bands,
the crossover along each factor, and the crash share.

Effects are stated for the study's first controller ``a`` against its second ``b``, as
``100 (a / b - 1)`` [%] of the geometric mean metric, from the paired log-ratios
(:func:`flightlab.analysis.stats.compare_paired`), with the Hodges-Lehmann difference ``a - b``.

- **Crashes**: a pair where either controller crashed leaves the metric's effect and counts in
  the crash share; the crash shares are compared by McNemar's exact test on the discordant
  pairs. A cell's metric effect is shown only when at least :data:`MIN_FLOWN` of its pairs flew.
- **Multiplicity**: a cell's verdict uses Holm's correction over cells x metrics (x axes x
  states for IAE), separately for the mean test and the rank test.
- **Bands over a factor**: each cell's percent CI at the Sidak level ``(1 - alpha)^(1/K)`` over
  the K cells of the metric: simultaneous for any correlation between the cells (Sidak's
  inequality; the cells share seeds).
- **Crossover**: the mean paired log-ratio per level of a factor (averaged over the other
  factors' levels), fitted by a cubic smoothing spline (GCV; linear interpolation below 5
  levels) over the cells, which share seeds; where its sign changes is the crossover. Its CI
  and a simultaneous (max-|t|) band of the curve come from resampling the seeds (pairs) with
  replacement: every resample keeps a pair's cells together.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy import stats

from flightlab.analysis.stats import ALPHA, EQUIVALENCE_MARGIN, compare_paired, holm
from flightlab.study.run import AXES, STATES
from flightlab.study.spec import Study

MIN_FLOWN = 0.8
"""Share of a cell's pairs that must fly (both controllers) for its metric effect to be shown."""

RESAMPLES = 1000
"""Resamples of the pairs for the crossover and the curve's band."""

GRID_POINTS = 200
"""Points along a factor where the fitted curve is evaluated."""


@dataclass(frozen=True)
class Metric:
    """One compared quantity: its name, the state it is measured on, its row column."""

    name: str
    state: str
    column: str


def study_metrics(study: Study) -> list[Metric]:
    """The metrics a study compares, in display order."""
    out = []
    if "iae" in study.metrics:
        out += [Metric(f"IAE {axis}", state, prefix + axis) for state, prefix in STATES.items() for axis in AXES]
    if "chattering" in study.metrics:
        out.append(Metric("chattering", "-", "chattering"))
    if "delay_margin" in study.metrics:
        out.append(Metric("delay margin", "-", "delay_margin"))
    return out


@dataclass
class StudyEffects:
    """Everything :func:`study_effects` finds.

    Attributes
    ----------
    cells : DataFrame
        One row per cell and metric: factor values, pairs, pairs flown, the effect (``pct``,
        ``pct_low``, ``pct_high``; ``hl`` ...), the simultaneous band (``band_low``,
        ``band_high``), p-values and their Holm adjustment, verdict and finding.
    crashes : DataFrame
        One row per cell: each controller's crash share and McNemar's p.
    curves : list of dict
        Per factor and metric: the fitted curve (percent) with its band, the crossover and its CI.
    holm_family : str
    """

    a: str
    b: str
    cells: pd.DataFrame
    crashes: pd.DataFrame
    curves: list[dict] = field(default_factory=list)
    holm_family: str = ""


def pair_table(rows: list[dict], study: Study) -> pd.DataFrame:
    """One row per cell and pair: both controllers' metrics side by side (suffixes ``_a``, ``_b``)."""
    frame = pd.DataFrame(rows)
    (a, _), (b, _) = study.controllers
    keys = ["cell", "pair", "seed", *(f"f_{f.name}" for f in study.factors)]
    metrics = ["crashed", *(m.column for m in study_metrics(study))]
    left, right = (frame[frame.controller == c][keys + metrics] for c in (a, b))
    return left.merge(right, on=keys, suffixes=("_a", "_b"), how="inner")


def mcnemar_p(a_only: int, b_only: int) -> float:
    """McNemar's exact test: two-sided binomial p of the discordant pairs (1 without any)."""
    n = a_only + b_only
    return 1.0 if n == 0 else float(stats.binomtest(a_only, n, 0.5).pvalue)


def _cell_rows(pairs: pd.DataFrame, study: Study, metrics: list[Metric]) -> tuple[list[dict], list[dict]]:
    rows, crashes = [], []
    factors = [f"f_{f.name}" for f in study.factors]
    for cell, group in pairs.groupby("cell", sort=True):
        ca, cb = group["crashed_a"].astype(bool), group["crashed_b"].astype(bool)
        values = {f: float(group[f].iloc[0]) for f in factors}
        crashes.append({"cell": cell, **values, "pairs": len(group), "crash_a": float(ca.mean()),
                        "crash_b": float(cb.mean()), "mcnemar_p": mcnemar_p(int((ca & ~cb).sum()),
                                                                           int((cb & ~ca).sum()))})
        flew = group[~ca & ~cb]
        for metric in metrics:
            row = {"cell": cell, **values, "metric": metric.name, "state": metric.state, "pairs": len(group),
                   "flown": len(flew), "shown": len(flew) >= max(2, MIN_FLOWN * len(group))}
            if row["shown"]:
                xa = flew[f"{metric.column}_a"].to_numpy(float)
                xb = flew[f"{metric.column}_b"].to_numpy(float)
                r = compare_paired(xa, xb)
                row.update(p=r.p, rank_p=r.rank_p, tost_p=r.tost_p, pct=r.percent.estimate, pct_low=r.percent.low,
                           pct_high=r.percent.high, hl=r.difference.estimate, hl_low=r.difference.low,
                           hl_high=r.difference.high, mean_a=float(xa.mean()), mean_b=float(xb.mean()),
                           sd_log=float(np.std(np.log(xa / xb), ddof=1)) if np.all(xa > 0) and np.all(xb > 0)
                           else np.nan)
            rows.append(row)
    return rows, crashes


def _band(table: pd.DataFrame) -> pd.DataFrame:
    """The Sidak-simultaneous percent interval of every shown cell, per metric."""
    table["band_low"] = np.nan
    table["band_high"] = np.nan
    for (metric, state), group in table[table["shown"].astype(bool)].groupby(["metric", "state"]):
        level = (1.0 - ALPHA) ** (1.0 / len(group))
        for index, row in group.iterrows():
            n = row["flown"]
            se = row["sd_log"] / np.sqrt(n)
            centre = np.log1p(row["pct"] / 100.0)
            half = float(stats.t.ppf(0.5 + level / 2.0, n - 1)) * se
            table.loc[index, ["band_low", "band_high"]] = 100.0 * np.expm1([centre - half, centre + half])
    return table


def _verdict(row: pd.Series, a: str, b: str) -> tuple[str, str]:
    where = f"{row['metric']}" + (f", {row['state']} state" if row["state"] != "-" else "")
    if not row["shown"]:
        return "not shown", (f"{where}: not shown, only {row['flown']} of {row['pairs']} pairs flew "
                             f"(at least {MIN_FLOWN:.0%} needed)")
    effect = (f"{a} vs {b} {row['pct']:+.1f} % (95 % CI {row['pct_low']:+.1f} to {row['pct_high']:+.1f} %; "
              f"Hodges-Lehmann {a} - {b} = {row['hl']:.4g}); paired t p = {row['p']:.3g} "
              f"(Holm {row['p_holm']:.3g}), signed-rank p = {row['rank_p']:.3g} (Holm {row['rank_p_holm']:.3g})")
    if row["p_holm"] < ALPHA:
        lower = a if row["pct"] < 0 else b
        return "lower", f"{where}: {lower} is lower; {effect}"
    if row["tost_p"] < ALPHA:
        return "equivalent", f"{where}: equivalent within ±{100 * EQUIVALENCE_MARGIN:.0f} %; {effect}"
    return "inconclusive", f"{where}: inconclusive; {effect}"


LAMBDAS = np.logspace(-6, 4, 41)
"""Candidate smoothing parameters of the spline, searched by GCV (relative to the levels' span cubed)."""


def smoother(x: np.ndarray, y: np.ndarray, w: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """The linear map (len(grid), len(x)) from values at ``x`` to the fitted curve at ``grid``.

    A cubic smoothing spline whose parameter minimises the generalised cross-validation score of
    ``y`` (weights ``w``, e.g. the pairs behind each value); linear interpolation below 5 points.
    Linear in the values, so one map fits every resample at once.
    """
    n = len(x)
    if n < 5:
        return np.stack([np.interp(grid, x, column) for column in np.eye(n)], axis=1)
    from scipy.interpolate import make_smoothing_spline

    span = float(x[-1] - x[0]) ** 3
    best, best_lam = np.inf, LAMBDAS[0]
    for lam in LAMBDAS * span:
        hat = make_smoothing_spline(x, np.eye(n), w=w, lam=lam)(x)     # (n, n): fitted values per unit value
        residual = y - hat @ y
        score = n * float(np.sum(w * residual**2)) / max(n - float(np.trace(hat)), 1e-9) ** 2
        if score < best:
            best, best_lam = score, lam
    return make_smoothing_spline(x, np.eye(n), w=w, lam=best_lam)(grid)


def _crossings(grid: np.ndarray, curve: np.ndarray) -> list[float]:
    """Where ``curve`` changes sign along ``grid`` (linear between grid points)."""
    s = np.sign(curve)
    idx = np.flatnonzero(s[:-1] * s[1:] < 0)
    return [float(grid[i] - curve[i] * (grid[i + 1] - grid[i]) / (curve[i + 1] - curve[i])) for i in idx]


def factor_curve(pairs: pd.DataFrame, factor: str, column: str, resamples: int = RESAMPLES,
                 seed: int = 0) -> dict | None:
    """The mean paired log-ratio of ``column`` as a smooth function of ``factor`` (see the module
    docstring): the fit in percent on a grid, its max-|t| band, the crossover and its CI.

    Returns None when the factor has fewer than 2 distinct values with flown pairs.
    """
    flew = pairs[~pairs["crashed_a"].astype(bool) & ~pairs["crashed_b"].astype(bool)]
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.log(flew[f"{column}_a"].to_numpy(float) / flew[f"{column}_b"].to_numpy(float))
    ratio[~np.isfinite(ratio)] = np.nan     # a zero (a delay margin of 0) has no log-ratio
    table = pd.DataFrame({"x": flew[f"f_{factor}"].to_numpy(float), "seed": flew["seed"].to_numpy(), "r": ratio})
    # x by seed: the mean log-ratio of pair `seed` at level x (over the other factors' levels)
    matrix = table.groupby(["x", "seed"])["r"].mean().unstack("seed")
    if len(matrix) < 2:
        return None
    x = matrix.index.to_numpy(float)
    values = matrix.to_numpy(float)                    # (levels, seeds), NaN where a pair crashed
    counts = np.sum(np.isfinite(values), axis=1)
    if np.any(counts == 0):
        keep = counts > 0
        x, values, counts = x[keep], values[keep], counts[keep]
        if len(x) < 2:
            return None
    grid = np.linspace(x.min(), x.max(), GRID_POINTS)
    with np.errstate(all="ignore"):
        means = np.nanmean(values, axis=1)
        fit = smoother(x, means, counts.astype(float), grid)
        curve = fit @ means
        rng = np.random.default_rng(seed)
        picks = rng.integers(0, values.shape[1], (resamples, values.shape[1]))
        resampled = np.nanmean(values[:, picks], axis=2)            # (levels, resamples)
        ok = np.all(np.isfinite(resampled), axis=0)
        boots = (fit @ resampled[:, ok]).T                           # (resamples, grid)
    crossings = [found[0] for found in (_crossings(grid, b) for b in boots) if found]
    sd = boots.std(axis=0, ddof=1)
    sd = np.where(sd > 0, sd, np.nan)
    c = float(np.nanquantile(np.nanmax(np.abs(boots - curve) / sd, axis=1), 1.0 - ALPHA))
    found = _crossings(grid, curve)
    out = {"grid": grid.tolist(), "pct": (100.0 * np.expm1(curve)).tolist(),
           "band_low": (100.0 * np.expm1(curve - c * np.nan_to_num(sd))).tolist(),
           "band_high": (100.0 * np.expm1(curve + c * np.nan_to_num(sd))).tolist(),
           "band_critical": c, "levels": x.tolist(), "crossover": found[0] if found else None,
           "crossovers": found, "crossover_share": len(crossings) / max(len(boots), 1),
           "crossover_ci": None}
    if found and crossings:
        lo, hi = np.quantile(crossings, [ALPHA / 2.0, 1.0 - ALPHA / 2.0])
        out["crossover_ci"] = [float(lo), float(hi)]
    return out


def study_effects(rows: list[dict], study: Study, resamples: int = RESAMPLES) -> StudyEffects:
    """The statistics of a flown study (its rows from :func:`flightlab.study.run.fly_study`)."""
    (a, _), (b, _) = study.controllers
    metrics = study_metrics(study)
    pairs = pair_table(rows, study)
    cell_rows, crash_rows = _cell_rows(pairs, study, metrics)
    table = pd.DataFrame(cell_rows, columns=None if cell_rows else ["cell", "metric", "state", "pairs", "flown",
                                                                    "shown"])
    for column in ("p", "rank_p", "tost_p", "pct", "pct_low", "pct_high", "hl", "hl_low", "hl_high", "sd_log"):
        if column not in table:
            table[column] = np.nan
    table["p_holm"] = holm(table["p"])
    table["rank_p_holm"] = holm(table["rank_p"])
    tested = int(table["p"].notna().sum())
    family = (f"Holm's correction over {tested} tests per test kind: {table['cell'].nunique()} cells x "
              f"{len(metrics)} metrics" + (" (3 axes x 2 states of IAE)" if "iae" in study.metrics else ""))
    table = _band(table)
    verdicts = [_verdict(row, a, b) for _, row in table.iterrows()]
    table["verdict"] = [v for v, _ in verdicts]
    table["finding"] = [t for _, t in verdicts]
    curves = []
    for factor in study.factors:
        for metric in metrics:
            curve = factor_curve(pairs, factor.name, metric.column, resamples)
            if curve is not None:
                curves.append({"factor": factor.name, "label": factor.label, "metric": metric.name,
                               "state": metric.state, **curve})
    return StudyEffects(a, b, table, pd.DataFrame(crash_rows), curves, family)


def crossover_text(curve: dict, a: str, b: str) -> str:
    """One sentence on a curve's crossover."""
    where = f"{curve['metric']}" + (f" ({curve['state']} state)" if curve["state"] != "-" else "")
    pct = np.array(curve["pct"])
    span = f"{a} vs {b} from {pct[0]:+.1f} % at {curve['grid'][0]:g} to {pct[-1]:+.1f} % at {curve['grid'][-1]:g}"
    if curve["crossover"] is None:
        return (f"{where} along {curve['factor']}: no crossover, {span} "
                f"({100 * curve['crossover_share']:.0f} % of resamples cross)")
    ci = curve["crossover_ci"]
    ci_text = f"95 % CI {ci[0]:.2f} to {ci[1]:.2f}" if ci else "CI undefined"
    return (f"{where} along {curve['factor']}: the sign changes at {curve['crossover']:.2f} ({ci_text}; "
            f"{100 * curve['crossover_share']:.0f} % of resamples cross); {span}")


def power_samples(rows: list[dict], study: Study) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """Per metric, the pairs of every cell where both flew, each cell's log metric centred on its
    own mean and moved to the study's (so the factors' effects do not count as run-to-run
    variance): ``(name, a, b)`` for :func:`flightlab.analysis.power.power_table`."""
    pairs = pair_table(rows, study)
    flew = pairs[~pairs["crashed_a"].astype(bool) & ~pairs["crashed_b"].astype(bool)]
    out = []
    for metric in study_metrics(study):
        if not (flew[[f"{metric.column}_a", f"{metric.column}_b"]].astype(float) > 0).all().all():
            continue    # no log-ratio: power is stated for ratios of geometric means
        logs = {s: np.log(flew[f"{metric.column}_{s}"].astype(float)) for s in ("a", "b")}
        centred = {s: v - v.groupby(flew["cell"]).transform("mean") + v.mean() for s, v in logs.items()}
        name = metric.name + (f" ({metric.state})" if metric.state != "-" else "")
        out.append((name, np.exp(centred["a"].to_numpy()), np.exp(centred["b"].to_numpy())))
    return out
