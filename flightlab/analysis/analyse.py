"""Analyse a folder of logs: per-run metrics, grouping by controller, Table 2 statistics."""
from __future__ import annotations

from collections.abc import Callable
from contextlib import nullcontext
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from flightlab.analysis.batch import run_batch
from flightlab.analysis.run import PAIR_KEYS, group_of  # noqa: F401 - public API
from flightlab.analysis.task import LogResult, TaskSettings, settings_and_engine
from flightlab.analysis.window import Window
from flightlab.engine import Engine
from flightlab.errors import MissingDataError
from flightlab.flight import Flight
from flightlab.paper import PUBLISHED, STATES, TABLE_AXES
from flightlab.sources import Listing, resolve_source
from flightlab.sources.manifest import read_manifest  # noqa: F401 - public API

TABLE2_METRICS = ("runs", "crashed") + tuple(f"{kind}_{axis}" for axis in TABLE_AXES
                                              for kind in ("iae", "iae_sd", "ci95", "sigma"))
"""The columns of :func:`table2`: the runs that flew the mission and those that crashed, then per
axis mean IAE, its spread, 95 % CI, sigma (``--fail-if "crashed > 0"`` fails a campaign with a crash)."""


@dataclass
class Analysis:
    """Result of :func:`analyse`.

    Attributes
    ----------
    runs : DataFrame
        One row per analysed log: file, group, label source, and every metric.
    table2 : DataFrame
        Per group and axis: runs, mean IAE (paper convention), std of IAE across runs, 95 % CI of
        the mean, sigma (std across runs of each run's mean absolute error [m]), on the estimated
        state (``iae_x`` ...) and, for simulated logs, on the true state (``true_iae_x`` ...).
    tests : DataFrame
        Between two groups, per axis and state: which tests applied and why (paired t and
        Wilcoxon signed-rank for paired runs, else Welch and Mann-Whitney U), p-values with
        Holm's correction, effect sizes with 95 % CIs, TOST, verdict and finding
        (:func:`flightlab.analysis.findings.compare_groups`).
    skipped : list of (str, str)
        Files not analysed and why.
    window : Window
    repeatability : DataFrame
        Per axis and state: sigma of each group, their ratio and its bootstrap CI.
    findings : list of dict
        Statements generated from ``tests`` and ``repeatability`` only, each with a ``text``.
    reused : list of str
        Runs whose rows came from the run dataset instead of a new analysis.
    """

    runs: pd.DataFrame
    table2: pd.DataFrame
    tests: pd.DataFrame
    skipped: list[tuple[str, str]] = field(default_factory=list)
    window: Window = field(default_factory=Window)
    repeatability: pd.DataFrame = field(default_factory=pd.DataFrame)
    findings: list[dict] = field(default_factory=list)
    reused: list[str] = field(default_factory=list)

    def _repr_html_(self) -> str:
        from flightlab.notebook import analysis_html

        return analysis_html(self)

    def to_pandas(self) -> pd.DataFrame:
        """The per-run table (a copy)."""
        return self.runs.copy()

    def plot(self, metric: str = "iae_paper"):
        """A matplotlib figure of a metric across runs; see :func:`flightlab.notebook.analysis_plot`."""
        from flightlab.notebook import analysis_plot

        return analysis_plot(self, metric)


def analyse(source: str | Path | Listing, manifest: str | Path | None = None, *,
            settings: TaskSettings | None = None, engine: Engine | str | None = None,
            progress: Callable[[str], None] | None = None, extract: Callable[[Flight], Any] | None = None,
            on_result: Callable[[LogResult], None] | None = None, **overrides: Any) -> Analysis:
    """Analyse every log of a SOURCE; bad files are skipped with the reason.

    Parameters
    ----------
    source : str, Path or Listing
        A folder (searched recursively), a glob, a manifest or an fsspec URL
        (:func:`flightlab.sources.resolve_source`), or a listing resolved already.
    manifest : str or Path, optional
        CSV or TOML file -> label map (see :func:`read_manifest`).
    settings : TaskSettings, optional
        The batch's settings (window, mapping, reader, cache_dir, engine, jobs, scheduler,
        dataset, verify); default: :class:`~flightlab.analysis.task.TaskSettings`' defaults (no
        cache, the local engine on every CPU).
    engine : Engine or str, optional
        A running engine to use (it is not closed), or the name of one to start for this
        analysis (``settings.engine``); default: the one ``settings`` names.
    progress : callable, optional
        Called with each log's path or URL when it is done.
    extract : callable, optional
        Run on each flight on the worker; its result goes to ``on_result``.
    on_result : callable, optional
        Called with each freshly analysed run's :class:`~flightlab.analysis.task.LogResult`.
    **overrides
        Fields of ``settings`` to replace, e.g. ``window=Window("whole")``, ``cache_dir=path``,
        ``jobs=2``, ``reader="pyulog"`` (:func:`~flightlab.analysis.task.settings_with`).

    Raises
    ------
    ConfigError
        Invalid settings, or a SOURCE that cannot be resolved.
    """
    from flightlab.analysis.dataset import RunDataset
    from flightlab.sources.index import SourceIndex

    settings, engine = settings_and_engine(settings, engine, overrides)
    listing = source if isinstance(source, Listing) else resolve_source(source, manifest)
    remote = settings.cache_dir is not None and any(not e.local for e in listing.entries)
    index = SourceIndex(settings.cache_dir) if remote else None
    runs_dataset = RunDataset(settings.dataset, settings.key()) if settings.dataset is not None else None
    try:
        warm = (getattr(extract, "func", extract).__module__,) if extract is not None else ()
        with settings.open_engine(warm) if engine is None else nullcontext(engine) as running:
            batch = run_batch(listing, settings, running, index, runs_dataset, extract, progress, on_result)
    finally:
        if index is not None:
            index.close()
    if runs_dataset is not None:
        runs_dataset.finish(batch.rows, batch.hashes)
    runs = pd.DataFrame(batch.rows)
    from flightlab.analysis.findings import compare_groups  # scipy: only once there is data

    comparison = compare_groups(complete_pairs(runs))
    return Analysis(runs, table2(runs), comparison.tests, batch.skipped, settings.window, comparison.repeatability,
                    comparison.findings, batch.reused)


def require_runs(analysis: Analysis, folder: str | Path) -> Analysis:
    """``analysis`` if it holds at least one run; else MissingDataError saying why nothing was analysed."""
    if not analysis.runs.empty:
        return analysis
    if not analysis.skipped:
        raise MissingDataError(folder, "no log could be analysed (no .ulg, .ulg.gz or .mcap files found)")
    name, reason = analysis.skipped[0]
    more = f"; {len(analysis.skipped) - 1} more skipped" if len(analysis.skipped) > 1 else ""
    raise MissingDataError(folder, f"no log could be analysed ({name}: {reason}{more})")


def crashed(runs: pd.DataFrame) -> pd.Series:
    """Which runs crashed before the end of their mission (``crashed_at`` set)."""
    if "crashed_at" not in runs:
        return pd.Series(False, index=runs.index)
    return runs["crashed_at"].notna()


def complete_pairs(runs: pd.DataFrame) -> pd.DataFrame:
    """The runs the tests compare: without the runs that crashed (their IAE covers only the span
    before the crash) and without the other runs of a crashed run's pair (same pair id and
    scenario), so that the pairs left are whole."""
    down = crashed(runs)
    if not down.any():
        return runs
    keys = ["pair_id"] + (["scenario"] if "scenario" in runs else [])
    if "pair_id" not in runs:
        return runs[~down]
    lost = pd.MultiIndex.from_frame(runs.loc[down & runs["pair_id"].notna(), keys].astype(str))
    partner = pd.MultiIndex.from_frame(runs[keys].astype(str)).isin(lost) & runs["pair_id"].notna().to_numpy()
    return runs[~down & ~partner]


def table2(runs: pd.DataFrame) -> pd.DataFrame:
    """Table 2 per group: mean IAE (paper convention), spread across runs, 95 % CI, sigma.

    ``runs`` counts the runs that flew their mission; ``crashed`` those that crashed, which are
    left out of the statistics (their IAE covers only the span before the crash).

    Columns :data:`TABLE2_METRICS` are on the estimated state; the same with a ``true_`` prefix
    on the true state follow, for groups whose logs all carry it. Runs of several scenarios give
    one row per group and scenario, labelled ``GROUP @ SCENARIO``.
    """
    from scipy import stats  # imported here: the command line starts without scipy

    records = []
    if runs.empty:
        return pd.DataFrame()
    labels = runs["group"]
    if "scenario" in runs and runs["scenario"].nunique() > 1:
        labels = runs["group"].astype(str) + " @ " + runs["scenario"].fillna("none").astype(str)
    down = crashed(runs)
    for group, frame in runs.groupby(labels, sort=True):
        rec = {"group": group, "runs": int((~down[frame.index]).sum()), "crashed": int(down[frame.index].sum())}
        frame = frame[~down[frame.index]]
        if frame.empty:
            records.append(rec)
            continue
        for prefix in STATES.values():
            for axis in TABLE_AXES:
                column = f"{prefix}iae_paper_{axis}"
                if column not in frame or not np.isfinite(frame[column].to_numpy(float)).all():
                    continue
                iae = frame[column].to_numpy(float)
                n = len(iae)
                sd = float(np.std(iae, ddof=1)) if n > 1 else np.nan
                half = float(stats.t.ppf(0.975, n - 1) * sd / np.sqrt(n)) if n > 1 else np.nan
                sigma = float(np.std(frame[f"{prefix}mean_abs_{axis}"], ddof=1)) if n > 1 else np.nan
                rec.update({f"{prefix}iae_{axis}": float(np.mean(iae)), f"{prefix}iae_sd_{axis}": sd,
                            f"{prefix}ci95_{axis}": half, f"{prefix}sigma_{axis}": sigma})
        records.append(rec)
    return pd.DataFrame(records).set_index("group")


def crash_note(t2: pd.DataFrame) -> str | None:
    """One sentence on the runs that crashed per group of a Table 2, None if none did."""
    if "crashed" not in t2 or not t2["crashed"].sum():
        return None
    counts = ", ".join(f"{g} {int(r['crashed'])} of {int(r['runs'] + r['crashed'])}" for g, r in t2.iterrows())
    return (f"Crashed before the end of the mission: {counts} runs; left out of Table 2, "
            "and with their pairs out of the tests")


STATE_LABELS = {"": "estimated state (what the controller saw, as in the paper)",
                "true_": "true state (simulated logs only)"}


def table2_text(analysis: Analysis) -> str:
    """Table 2 per state with the published values beside it, the tests and the findings, as text."""
    t2 = analysis.table2
    lines = [f"Table 2: IAE = sum of |e_k| at 100 Hz (cm s) over {analysis.window.describe()}; "
             "sigma = std across runs of each run's mean |e| [m]"]
    for prefix, label in STATE_LABELS.items():
        if f"{prefix}iae_x" not in t2:
            continue
        lines.append(f"-- {label}")
        heads = [str(g) for g in t2.index] + [f"sigma {g}" for g in t2.index]
        rows = []
        for axis in TABLE_AXES:
            cells = []
            for g in t2.index:
                pub = PUBLISHED.get(g, {}).get(f"iae_{axis}")
                cells.append(f"{t2.loc[g, f'{prefix}iae_{axis}']:7.1f} ±{t2.loc[g, f'{prefix}ci95_{axis}']:5.1f}"
                             + (f" ({pub:7.1f})" if pub else ""))
            cells += [f"{t2.loc[g, f'{prefix}sigma_{axis}']:.3f}" + (f" ({PUBLISHED[g][f'sigma_{axis}']:.3f})"
                                                                    if g in PUBLISHED else "") for g in t2.index]
            rows.append((f"IAE {axis}", cells))
        widths = [max(len(h), *(len(r[1][i]) for r in rows)) for i, h in enumerate(heads)]
        # every column one space apart at least, however long the group names
        lines.append(f"{'indicator':<10}" + "".join(f"  {h:>{w}}" for h, w in zip(heads, widths)))
        lines.extend(f"{name:<10}" + "".join(f"  {c:>{w}}" for c, w in zip(cells, widths)) for name, cells in rows)
    lines.append("(published values in parentheses, measured by the paper on its estimated state; "
                 "± is the 95 % confidence half-width of the mean)")
    if (note := crash_note(t2)) is not None:
        lines.append(note)
    if not analysis.tests.empty:
        lines.append("")
        tests = analysis.tests.copy()
        if "scenario" in tests:
            tests["groups"] = tests["groups"] + " [" + tests["scenario"].astype(str) + "]"
        pairs = tests.drop_duplicates("groups")
        lines.extend(f"Tests {row['groups']}: {row['pairing']}" for _, row in pairs.iterrows())
        lines.append(f"{tests['holm_family'].iloc[0]}")
        width = max(18, 2 + int(tests["groups"].str.len().max()))
        lines.append(f"{'indicator':<10}{'groups':>{width}}{'state':>10}{'test':>16}{'p':>10}{'Holm p':>10}{'rank test':>22}"
                     f"{'p':>10}{'Holm p':>10}{'diff %':>9}{'95 % CI':>18}")
        for axis, row in tests.iterrows():
            ci = f"{row['pct_low']:.1f} to {row['pct_high']:.1f}"
            lines.append(f"{'IAE ' + axis:<10}{row['groups']:>{width}}{row['state']:>10}{row['test']:>16}{row['p']:>10.3g}"
                         f"{row['p_holm']:>10.3g}{row['rank_test']:>22}{row['rank_p']:>10.3g}"
                         f"{row['rank_p_holm']:>10.3g}{row['pct']:>+9.1f}{ci:>18}")
        lines.append("(diff % = a / b - 1 of the geometric means, for the groups a vs b of the row)")
    lines.extend(controller_text(analysis.runs))
    if analysis.findings:
        lines.append("")
        lines.append("Findings (generated from the tests above):")
        lines.extend(f"- {f['text']}" for f in analysis.findings)
    return "\n".join(lines)


CONTROLLER_COLUMNS = (("chatter_motors", "chattering [%^2]", "{:.4g}"),
                      ("smc_outside_share", "|S| > Phi [%]", "{:.1%}"),
                      ("smc_sign_changes_per_s", "S sign changes [1/s]", "{:.2f}"))
"""The controller metrics :func:`controller_text` and the report tabulate: column, heading, format."""


def controller_summary(runs: pd.DataFrame) -> pd.DataFrame:
    """Per group, the mean over its runs of each of :data:`CONTROLLER_COLUMNS` the runs carry."""
    columns = [c for c, _, _ in CONTROLLER_COLUMNS if c in runs]
    if runs.empty or not columns:
        return pd.DataFrame()
    return runs.groupby("group", sort=True)[columns].mean()


def controller_text(runs: pd.DataFrame) -> list[str]:
    """Lines of the controller metrics per group (none without them)."""
    from flightlab.analysis.control_metrics import CHATTER_BAND_HZ

    summary = controller_summary(runs)
    if summary.empty:
        return []
    shown = [(c, h, f) for c, h, f in CONTROLLER_COLUMNS if c in summary]
    lines = ["", f"Controller metrics (mean over runs): chattering = power of each motor command [% of the "
                 f"PWM range] in {CHATTER_BAND_HZ[0]:g}-{CHATTER_BAND_HZ[1]:g} Hz, mean of the motors; "
                 "|S| > Phi = share of samples outside the sliding-mode boundary layer (replayed S)",
             f"{'group':<12}" + "".join(f"{h:>24}" for _, h, _ in shown)]
    for group, row in summary.iterrows():
        lines.append(f"{str(group):<12}" + "".join(f"{'–' if pd.isna(row[c]) else f.format(row[c]):>24}"
                                                    for c, _, f in shown))
    return lines
