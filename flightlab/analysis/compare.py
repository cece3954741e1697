"""Analyse a folder of logs: per-run metrics, grouping by controller, Table 2 statistics."""
from __future__ import annotations

import csv
import os
import tomllib
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats

from flightlab.analysis.metrics import Window, flight_metrics
from flightlab.errors import ConfigError, FlightlabError
from flightlab.io import find_logs
from flightlab.io.cache import load_cached

PUBLISHED = {
    "bs-smc": {"iae_x": 1351.63, "iae_y": 1128.32, "iae_z": 493.70, "sigma_x": 0.077, "sigma_y": 0.07, "sigma_z": 0.06},
    "pd": {"iae_x": 1471.82, "iae_y": 1289.06, "iae_z": 662.48, "sigma_x": 0.12, "sigma_y": 0.12, "sigma_z": 0.21},
}
"""The paper's Table 2 (IAE in its convention: sum of abs(e_k) at 100 Hz; sigma in m)."""

TABLE_AXES = ("x", "y", "z")


@dataclass
class Analysis:
    """Result of :func:`analyse`.

    Attributes
    ----------
    runs : DataFrame
        One row per analysed log: file, group, label source, and every metric.
    table2 : DataFrame
        Per group and axis: runs, mean IAE (paper convention), std of IAE across runs, 95 % CI of
        the mean, sigma (std across runs of each run's mean absolute error [m]).
    tests : DataFrame
        Between two groups per axis: Welch t-test and Mann-Whitney U p-values.
    skipped : list of (str, str)
        Files not analysed and why.
    window : Window
    findings : list of dict
        Conclusions drawn from the comparison, each with a ``text`` sentence.
    """

    runs: pd.DataFrame
    table2: pd.DataFrame
    tests: pd.DataFrame
    skipped: list[tuple[str, str]] = field(default_factory=list)
    window: Window = field(default_factory=Window)
    findings: list = field(default_factory=list)


def read_manifest(path: str | Path) -> dict[str, str]:
    """File name -> group label from a CSV (``file,label``) or TOML (``[labels]`` table) manifest."""
    path = Path(path)
    try:
        if path.suffix == ".toml":
            doc = tomllib.loads(path.read_text())
            return {str(k): str(v) for k, v in doc.get("labels", doc).items()}
        with path.open(newline="") as fh:
            return {row[0].strip(): row[1].strip() for row in csv.reader(fh) if len(row) >= 2 and row[0] != "file"}
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(path, f"cannot read manifest ({exc})") from None


def group_of(path: Path, root: Path, controller: str | None, manifest: dict[str, str]) -> tuple[str, str]:
    """Group label and where it came from: the log's metadata, the manifest, or the sub-folder."""
    if controller:
        return controller, "log metadata"
    for key in (path.name, str(path.relative_to(root))):
        if key in manifest:
            return manifest[key], "manifest"
    parts = path.relative_to(root).parts
    if len(parts) > 1:
        return parts[0], "sub-folder"
    return "unlabelled", "none"


def analyse_file(path: Path, root: Path, manifest: dict[str, str], window: Window,
                 cache_dir: Path | None = None) -> dict:
    """Metrics of one log, or raise FlightlabError saying why it cannot be analysed."""
    flight = load_cached(path, cache_dir)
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
            "sha256": meta.sha256, **metrics}


def _analyse_one(path: Path, root: Path, manifest: dict[str, str], window: Window,
                 cache_dir: Path | None) -> tuple[str, object]:
    """("ok", row) or ("skip", reason): a batch never stops at one file."""
    try:
        return "ok", analyse_file(path, root, manifest, window, cache_dir)
    except FlightlabError as exc:
        return "skip", exc.problem
    except Exception as exc:  # a bug in a reader must not lose the other files' results
        return "skip", f"unexpected error ({type(exc).__name__}: {exc}); please report it"


def analyse(folder: str | Path, manifest: str | Path | None = None, window: Window = Window(),
            progress: Callable[[Path], None] | None = None, cache_dir: Path | None = None,
            jobs: int | None = None) -> Analysis:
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
    """
    root = Path(folder)
    if not root.is_dir():
        raise ConfigError(root, "not a folder")
    labels = read_manifest(manifest) if manifest else {}
    files = find_logs(root)
    jobs = jobs or os.cpu_count() or 1
    outcomes: dict[Path, tuple[str, object]] = {}
    if jobs > 1 and len(files) > 2:
        with ProcessPoolExecutor(max_workers=min(jobs, len(files))) as pool:
            futures = {pool.submit(_analyse_one, p, root, labels, window, cache_dir): p for p in files}
            for future in as_completed(futures):
                outcomes[futures[future]] = future.result()
                if progress:
                    progress(futures[future])
    else:
        for path in files:
            outcomes[path] = _analyse_one(path, root, labels, window, cache_dir)
            if progress:
                progress(path)
    rows = [outcomes[p][1] for p in files if outcomes[p][0] == "ok"]
    skipped = [(str(p.relative_to(root)), outcomes[p][1]) for p in files if outcomes[p][0] == "skip"]
    runs = pd.DataFrame(rows)
    return Analysis(runs, table2(runs), group_tests(runs), skipped, window)


def table2(runs: pd.DataFrame) -> pd.DataFrame:
    """Table 2 per group: mean IAE (paper convention), spread across runs, 95 % CI, sigma."""
    records = []
    if runs.empty:
        return pd.DataFrame()
    for group, frame in runs.groupby("group", sort=True):
        rec = {"group": group, "runs": len(frame)}
        for axis in TABLE_AXES:
            iae = frame[f"iae_paper_{axis}"].to_numpy()
            mean = float(np.mean(iae))
            sd = float(np.std(iae, ddof=1)) if len(iae) > 1 else np.nan
            half = float(stats.t.ppf(0.975, len(iae) - 1) * sd / np.sqrt(len(iae))) if len(iae) > 1 else np.nan
            rec.update({f"iae_{axis}": mean, f"iae_sd_{axis}": sd, f"ci95_{axis}": half,
                        f"sigma_{axis}": float(np.std(frame[f"mean_abs_{axis}"], ddof=1)) if len(iae) > 1 else np.nan})
        records.append(rec)
    return pd.DataFrame(records).set_index("group")


def group_tests(runs: pd.DataFrame) -> pd.DataFrame:
    """Welch t-test and Mann-Whitney U p-values per axis between exactly two groups."""
    if runs.empty or runs["group"].nunique() != 2:
        return pd.DataFrame()
    (ga, a), (gb, b) = list(runs.groupby("group", sort=True))
    rows = []
    for axis in TABLE_AXES:
        xa, xb = a[f"iae_paper_{axis}"].to_numpy(), b[f"iae_paper_{axis}"].to_numpy()
        if len(xa) < 2 or len(xb) < 2:
            continue
        rows.append({"axis": axis, "groups": f"{ga} vs {gb}",
                     "welch_p": float(stats.ttest_ind(xa, xb, equal_var=False).pvalue),
                     "mannwhitney_p": float(stats.mannwhitneyu(xa, xb, alternative="two-sided").pvalue)})
    return pd.DataFrame(rows).set_index("axis") if rows else pd.DataFrame()


def table2_text(analysis: Analysis) -> str:
    """Table 2 with the published values beside it, as aligned text."""
    t2 = analysis.table2
    lines = [f"Table 2: IAE = sum of |e_k| at 100 Hz (cm s) over {analysis.window.describe()}; "
             "sigma = std across runs of each run's mean |e| [m]"]
    header = f"{'indicator':<10}" + "".join(f"{g:>22}" for g in t2.index) + \
        "".join(f"{'sigma ' + g:>14}" for g in t2.index)
    lines.append(header)
    for axis in TABLE_AXES:
        cells = []
        for g in t2.index:
            pub = PUBLISHED.get(g, {}).get(f"iae_{axis}")
            cells.append(f"{t2.loc[g, f'iae_{axis}']:9.1f} ±{t2.loc[g, f'ci95_{axis}']:5.1f}"
                         + (f" ({pub:7.1f})" if pub else " " * 10))
        sig = [f"{t2.loc[g, f'sigma_{axis}']:7.3f}" + (f" ({PUBLISHED[g][f'sigma_{axis}']:.3f})"
                                                        if g in PUBLISHED else "") for g in t2.index]
        lines.append(f"{'IAE ' + axis:<10}" + "".join(f"{c:>22}" for c in cells) + "".join(f"{s:>14}" for s in sig))
    lines.append("(published values in parentheses; ± is the 95 % confidence half-width of the mean)")
    if not analysis.tests.empty:
        for axis, row in analysis.tests.iterrows():
            lines.append(f"IAE {axis}: {row['groups']}: Welch t-test p = {row['welch_p']:.3g}, "
                         f"Mann-Whitney U p = {row['mannwhitney_p']:.3g}")
    return "\n".join(lines)
