"""Analyse a folder of logs: per-run metrics, grouping by controller, Table 2 statistics."""
from __future__ import annotations

import csv
import io
import os
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from flightlab.analysis.metrics import flight_metrics
from flightlab.analysis.window import Window
from flightlab.config import Field, Schema, TableOf, read_text, read_toml
from flightlab.errors import ConfigError, FlightlabError, MissingDataError
from flightlab.io import find_logs
from flightlab.io.cache import load_cached

PUBLISHED = {
    "bs-smc": {"iae_x": 1351.63, "iae_y": 1128.32, "iae_z": 493.70, "sigma_x": 0.077, "sigma_y": 0.07, "sigma_z": 0.06},
    "pd": {"iae_x": 1471.82, "iae_y": 1289.06, "iae_z": 662.48, "sigma_x": 0.12, "sigma_y": 0.12, "sigma_z": 0.21},
}
"""The paper's Table 2 (IAE in its convention: sum of abs(e_k) at 100 Hz; sigma in m)."""

STATES = {"estimated": "", "true": "true_"}
"""State -> metric-column prefix: the estimate the controller saw (all logs), the true state
(simulated logs only)."""

PAIR_KEYS = ("flightlab_pair_id", "flightlab_seed")
"""Log info keys that identify run i of a paired campaign, in order of preference."""

TABLE_AXES = ("x", "y", "z")
TABLE2_METRICS = ("runs",) + tuple(f"{kind}_{axis}" for axis in TABLE_AXES
                                   for kind in ("iae", "iae_sd", "ci95", "sigma"))
"""The columns of :func:`table2`: run count, then per axis mean IAE, its spread, 95 % CI, sigma."""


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
    """

    runs: pd.DataFrame
    table2: pd.DataFrame
    tests: pd.DataFrame
    skipped: list[tuple[str, str]] = field(default_factory=list)
    window: Window = field(default_factory=Window)
    repeatability: pd.DataFrame = field(default_factory=pd.DataFrame)
    findings: list[dict] = field(default_factory=list)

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


MANIFEST_SCHEMA: Schema = {"labels": TableOf(Field(str))}
"""A TOML manifest: one ``[labels]`` table of file name (or path below the folder) -> group label."""


def read_manifest(path: str | Path) -> dict[str, str]:
    """File name -> group label from a CSV (``file,label``) or TOML (``[labels]`` table) manifest."""
    path = Path(path)
    if path.suffix == ".toml":
        return read_toml(path, MANIFEST_SCHEMA, "manifest")["labels"]
    text = read_text(path, "manifest")
    return {row[0].strip(): row[1].strip() for row in csv.reader(io.StringIO(text))
            if len(row) >= 2 and row[0] != "file"}


def pair_columns(info: dict) -> dict[str, object]:
    """``pair_key``, ``pair_id`` and ``conditions`` of a log from its info fields (None if absent)."""
    key = next((k for k in PAIR_KEYS if k in info), None)
    return {"pair_key": key, "pair_id": None if key is None else str(info[key]),
            "conditions": info.get("flightlab_conditions")}


def group_of(path: Path, root: Path, controller: str | None, manifest: dict[str, str]) -> tuple[str, str]:
    """Group label and where it came from: the log's metadata, the manifest, or the sub-folder."""
    if controller is not None and str(controller):
        return str(controller), "log metadata"
    for key in (path.name, str(path.relative_to(root))):
        if key in manifest:
            return str(manifest[key]), "manifest"
    parts = path.relative_to(root).parts
    if len(parts) > 1:
        return parts[0], "sub-folder"
    return "unlabelled", "none"


def analyse_file(path: Path, root: Path, manifest: dict[str, str], window: Window,
                 cache_dir: Path | None = None, mapping: Path | None = None) -> dict:
    """Metrics of one log, or raise FlightlabError saying why it cannot be analysed."""
    flight = load_cached(path, cache_dir, mapping)
    meta = flight.meta
    if not meta.is_quadrotor:
        raise FlightlabError(path, f"not a quadrotor ({meta.vehicle_type})")
    if window.kind == "reference" and not meta.reference_segments:
        raise FlightlabError(path, "no position-setpoint segment to evaluate tracking over")
    metrics = flight_metrics(flight, window)
    if not metrics["window_s"]:
        raise FlightlabError(path, "the evaluation window holds no samples")
    group, source = group_of(path, root, meta.controller, manifest)
    return {"file": str(path.relative_to(root)), "group": group, "label_source": source,
            "sha256": meta.sha256, "mapping": meta.mapping, **pair_columns(meta.info), **metrics}


def _analyse_one(path: Path, root: Path, manifest: dict[str, str], window: Window,
                 cache_dir: Path | None, mapping: Path | None = None) -> tuple[str, object]:
    """("ok", row) or ("skip", reason): a batch never stops at one file."""
    try:
        return "ok", analyse_file(path, root, manifest, window, cache_dir, mapping)
    except FlightlabError as exc:
        return "skip", exc.problem
    except Exception as exc:  # a bug in a reader must not lose the other files' results
        return "skip", f"unexpected error ({type(exc).__name__}: {exc}); please report it"


def analyse(folder: str | Path, manifest: str | Path | None = None, window: Window = Window(),
            progress: Callable[[Path], None] | None = None, cache_dir: Path | None = None,
            jobs: int | None = None, mapping: str | Path | None = None) -> Analysis:
    """Analyse every log below ``folder``; bad files are skipped with the reason.

    Parameters
    ----------
    folder : str or Path
    manifest : str or Path, optional
        CSV or TOML file -> label map (see :func:`read_manifest`).
    window : Window
    progress : callable, optional
        Called with each file's path when it is done.
    cache_dir : Path, optional
        Parse cache folder (None: parse every file).
    jobs : int, optional
        Worker processes (default: the number of CPUs; 1 runs in this process).
    mapping : str or Path, optional
        MCAP channel mapping for every MCAP file (default: each folder's ``flightlab-mapping.toml``).
    """
    root = Path(folder)
    if not root.is_dir():
        raise ConfigError(root, "not a folder")
    labels = read_manifest(manifest) if manifest else {}
    mapping = Path(mapping) if mapping is not None else None
    files = find_logs(root)
    jobs = jobs or os.cpu_count() or 1
    outcomes: dict[Path, tuple[str, object]] = {}
    if jobs > 1 and len(files) > 2:
        with ProcessPoolExecutor(max_workers=min(jobs, len(files))) as pool:
            futures = {pool.submit(_analyse_one, p, root, labels, window, cache_dir, mapping): p for p in files}
            for future in as_completed(futures):
                outcomes[futures[future]] = future.result()
                if progress:
                    progress(futures[future])
    else:
        for path in files:
            outcomes[path] = _analyse_one(path, root, labels, window, cache_dir, mapping)
            if progress:
                progress(path)
    rows = [outcomes[p][1] for p in files if outcomes[p][0] == "ok"]
    skipped = [(str(p.relative_to(root)), outcomes[p][1]) for p in files if outcomes[p][0] == "skip"]
    runs = pd.DataFrame(rows)
    from flightlab.analysis.findings import compare_groups  # scipy: only once there is data

    comparison = compare_groups(runs)
    return Analysis(runs, table2(runs), comparison.tests, skipped, window, comparison.repeatability,
                    comparison.findings)


def require_runs(analysis: Analysis, folder: str | Path) -> Analysis:
    """``analysis`` if it holds at least one run; else MissingDataError saying why nothing was analysed."""
    if not analysis.runs.empty:
        return analysis
    if not analysis.skipped:
        raise MissingDataError(folder, "no log could be analysed (no .ulg, .ulg.gz or .mcap files found)")
    name, reason = analysis.skipped[0]
    more = f"; {len(analysis.skipped) - 1} more skipped" if len(analysis.skipped) > 1 else ""
    raise MissingDataError(folder, f"no log could be analysed ({name}: {reason}{more})")


def table2(runs: pd.DataFrame) -> pd.DataFrame:
    """Table 2 per group: mean IAE (paper convention), spread across runs, 95 % CI, sigma.

    Columns :data:`TABLE2_METRICS` are on the estimated state; the same with a ``true_`` prefix
    on the true state follow, for groups whose logs all carry it.
    """
    from scipy import stats  # imported here: the command line starts without scipy

    records = []
    if runs.empty:
        return pd.DataFrame()
    for group, frame in runs.groupby("group", sort=True):
        rec = {"group": group, "runs": len(frame)}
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
        lines.append(f"{'indicator':<10}" + "".join(f"{g:>22}" for g in t2.index) +
                     "".join(f"{'sigma ' + g:>14}" for g in t2.index))
        for axis in TABLE_AXES:
            cells = []
            for g in t2.index:
                pub = PUBLISHED.get(g, {}).get(f"iae_{axis}")
                cells.append(f"{t2.loc[g, f'{prefix}iae_{axis}']:9.1f} ±{t2.loc[g, f'{prefix}ci95_{axis}']:5.1f}"
                             + (f" ({pub:7.1f})" if pub else " " * 10))
            sig = [f"{t2.loc[g, f'{prefix}sigma_{axis}']:7.3f}" + (f" ({PUBLISHED[g][f'sigma_{axis}']:.3f})"
                                                                   if g in PUBLISHED else "") for g in t2.index]
            lines.append(f"{'IAE ' + axis:<10}" + "".join(f"{c:>22}" for c in cells) + "".join(f"{s:>14}" for s in sig))
    lines.append("(published values in parentheses, measured by the paper on its estimated state; "
                 "± is the 95 % confidence half-width of the mean)")
    if not analysis.tests.empty:
        lines.append("")
        lines.append(f"Tests: {analysis.tests['pairing'].iloc[0]}")
        lines.append(f"{'indicator':<10}{'state':>10}{'test':>16}{'p':>10}{'Holm p':>10}{'rank test':>22}"
                     f"{'p':>10}{'Holm p':>10}{'diff %':>9}{'95 % CI':>18}")
        for axis, row in analysis.tests.iterrows():
            ci = f"{row['pct_low']:.1f} to {row['pct_high']:.1f}"
            lines.append(f"{'IAE ' + axis:<10}{row['state']:>10}{row['test']:>16}{row['p']:>10.3g}"
                         f"{row['p_holm']:>10.3g}{row['rank_test']:>22}{row['rank_p']:>10.3g}"
                         f"{row['rank_p_holm']:>10.3g}{row['pct']:>+9.1f}{ci:>18}")
        lines.append(f"(diff % = {analysis.tests['groups'].iloc[0].replace(' vs ', ' / ')} - 1 of the geometric means)")
    if analysis.findings:
        lines.append("")
        lines.append("Findings (generated from the tests above):")
        lines.extend(f"- {f['text']}" for f in analysis.findings)
    return "\n".join(lines)
