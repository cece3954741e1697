"""A static site of a folder's flights: an index, one page per flight, the comparison page.

``flightlab report DIR --pages -o SITE`` writes::

    SITE/index.html                 one row per flight, sortable and filterable in the page
    SITE/flights/<log>.html         the flight report of each log (flightlab.report.single)
    SITE/comparison.html            the comparison (or fleet) report of the folder
    SITE/assets/flightlab-<hash>.js the scripts every interactive page loads, named by their hash
    SITE/site.json                  what each page was built from

Every page works from ``file://`` under a policy that allows no network access. A rerun
rebuilds only the pages whose key changed: a flight page's key covers the SHA-256 of its
log's bytes, :meth:`~flightlab.analysis.task.TaskSettings.key` (flightlab's code, the cache
format, window, mapping and parser: what the parse cache's key covers), the renderer and the
script file; the comparison page's key covers every flight's. Pages of logs no longer in
the folder are removed. The index is rebuilt every time.

The folder may be object storage (``s3://``, any fsspec URL): a remote object's hash comes
from the source index (:mod:`flightlab.sources.index`, unless ``--verify``), so an unchanged
object is neither downloaded nor rebuilt; an object the index does not know is downloaded,
hashed while its page is built, and recorded.
"""
from __future__ import annotations

import hashlib
import json
import re
import tempfile
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from html import escape
from pathlib import Path, PurePosixPath
from typing import Any

import numpy as np

from flightlab.analysis.batch import known_hash
from flightlab.analysis.metrics import flight_metrics
from flightlab.analysis.task import TaskSettings, settings_with
from flightlab.atomic import write_atomic
from flightlab.errors import ConfigError, FlightlabError, FlightlabWarning, MissingDataError
from flightlab.flight import Flight
from flightlab.io.cache import load_cached
from flightlab.io.files import sha256_hex
from flightlab.report.interactive import write_asset
from flightlab.report.page import RenderedCharts, Site, page, provenance, provenance_html
from flightlab.sources import Listing, SourceEntry, read_entry
from flightlab.sources.index import SourceIndex

INDEX, COMPARISON, STATE = "index.html", "comparison.html", "site.json"
FLIGHTS, ASSETS = "flights", "assets"
STATE_FORMAT = 1
"""Version of ``site.json``; a file of another version is ignored (every page is rebuilt)."""

IAE_COLUMNS = (("iae_paper_x", "IAE x"), ("iae_paper_y", "IAE y"), ("iae_paper_z", "IAE z"))

INDEX_SCRIPT = """(function () {
  "use strict";
  const table = document.getElementById("flights"), body = table.tBodies[0];
  const filter = document.getElementById("filter"), shown = document.getElementById("shown");
  const heads = Array.from(table.tHead.rows[0].cells);
  let sorted = -1, ascending = true;
  const value = (row, i) => row.cells[i].dataset.v ?? row.cells[i].textContent.trim();
  function compare(i, numeric) {
    return (a, b) => {
      const x = value(a, i), y = value(b, i);
      if (x === "" || y === "") return (x === "") - (y === "");
      const order = numeric ? Number(x) - Number(y) : x.localeCompare(y);
      return ascending ? order : -order;
    };
  }
  heads.forEach((th, i) => th.addEventListener("click", () => {
    ascending = sorted === i ? !ascending : true;
    sorted = i;
    Array.from(body.rows).sort(compare(i, th.dataset.type === "num")).forEach((row) => body.appendChild(row));
    heads.forEach((h) => h.removeAttribute("aria-sort"));
    th.setAttribute("aria-sort", ascending ? "ascending" : "descending");
  }));
  function apply() {
    const terms = filter.value.toLowerCase().split(/\\s+/).filter((t) => t);
    let count = 0;
    for (const row of body.rows) {
      const text = row.textContent.toLowerCase();
      row.hidden = !terms.every((t) => text.includes(t));
      count += row.hidden ? 0 : 1;
    }
    shown.textContent = count + " of " + body.rows.length + " flights";
  }
  filter.addEventListener("input", apply);
  apply();
})();
"""
"""Sorts the index by a clicked column (again: the other way) and shows only the rows holding
every word typed into the filter."""

INDEX_CSS = ("<style>#flights th { cursor: pointer; user-select: none; } "
             "#flights th[aria-sort=ascending]::after { content: ' ▲'; } "
             "#flights th[aria-sort=descending]::after { content: ' ▼'; } "
             "#filter { font-size: 1rem; padding: 0.2rem 0.4rem; width: 22rem; }</style>")


def page_path(name: str) -> str:
    """A flight page's path in the site for the log at ``name`` (below the folder): readable,
    and unique by a short hash of the name."""
    readable = re.sub(r"[^A-Za-z0-9._-]+", "_", name.replace("/", "__"))
    return f"{FLIGHTS}/{readable}-{hashlib.sha256(name.encode()).hexdigest()[:8]}.html"


def page_key(sha256: str, settings_key: str, interactive: bool, asset: str) -> str:
    """A flight page's key: what it is built from (the log's bytes by their SHA-256, the settings,
    the renderer and the script file)."""
    return hashlib.sha256(repr((sha256, settings_key, interactive, asset)).encode()).hexdigest()[:32]


@dataclass(frozen=True)
class PageJob:
    """One flight page to write: the log, its page's path in the site, and the SHA-256 of the
    log's bytes where it is known before reading it (a local file, an object the source index knows)."""

    entry: SourceEntry
    page: str
    sha256: str | None


def mode_times(flight: Flight) -> list[tuple[str, float]]:
    """Seconds spent in each flight mode, in the order the modes first occur."""
    times: dict[str, float] = {}
    for m in flight.meta.modes:
        times[m.name] = times.get(m.name, 0.0) + m.end - m.start
    return list(times.items())


def index_row(flight: Flight, settings: TaskSettings) -> dict[str, Any]:
    """What the index shows of a flight: date, vehicle, duration, controller, firmware, time per
    mode, warnings, and the IAE per axis where the window has a reference (else None)."""
    m = flight.meta
    iae: dict[str, float | None] = {c: None for c, _ in IAE_COLUMNS}
    if settings.window.kind != "reference" or m.reference_segments:
        try:
            metrics = flight_metrics(flight, settings.window)
        except FlightlabError:
            metrics = {}
        for column, _ in IAE_COLUMNS:
            value = metrics.get(column)
            iae[column] = float(value) if value is not None and np.isfinite(value) else None
    return {"date": m.start_time_utc, "vehicle": m.vehicle_type, "duration_s": float(m.duration_s),
            "controller": m.controller, "firmware": m.firmware, "modes": mode_times(flight),
            "warnings": list(m.warnings), **iae}


def flight_page_task(job: PageJob, settings: TaskSettings, site_dir: str, asset: str, interactive: bool,
                     command_line: str | None) -> tuple[dict[str, Any], str]:
    """On a worker: write one flight's page (linked to the index); its index row and the SHA-256
    of the log's bytes.

    Raises
    ------
    FlightlabError
        The log cannot be read (the engine records it as skipped with the reason).
    """
    from flightlab.report.single import build_flight_report

    with tempfile.TemporaryDirectory(prefix="flightlab-page-") as folder:
        path, sha256 = local_copy(job, Path(folder))
        flight = load_cached(path, settings.cache_dir, settings.mapping, settings.reader, sha256=sha256)
        flight.meta.source = str(path)  # a parse cached from a copy at another path names this one
        row = index_row(flight, settings)
        site = Site(f"../{ASSETS}/{asset}", ((f"../{INDEX}", "all flights"),))
        build_flight_report(flight, Path(site_dir) / job.page, settings=settings, interactive=interactive,
                            command_line=command_line, site=site)
    return row, sha256


def local_copy(job: PageJob, folder: Path) -> tuple[Path, str | None]:
    """The log of ``job`` as a local file (the flight page reads topics the parse leaves out) and
    the SHA-256 of its bytes: a local file as it is, a remote object downloaded into ``folder``
    under its own file name.

    Raises
    ------
    LogFormatError
        The object is missing or cannot be read.
    """
    if job.entry.local:
        return Path(job.entry.url), job.sha256
    data = read_entry(job.entry)
    path = folder / PurePosixPath(job.entry.name).name
    path.write_bytes(data)
    return path, sha256_hex(data)


def read_state(path: Path) -> dict[str, Any]:
    """The site's ``site.json`` (empty if absent, of another format, or damaged: with a warning)."""
    empty: dict[str, Any] = {"format": STATE_FORMAT, "flights": {}, "skipped": {}, "comparison": None}
    if not path.is_file():
        return empty
    try:
        state = json.loads(path.read_text(encoding="utf-8"))
        if state.get("format") == STATE_FORMAT and isinstance(state.get("flights"), dict):
            return {**empty, **state}
    except (OSError, ValueError, AttributeError):
        warnings.warn(FlightlabWarning(f"{path}: damaged, every page is rebuilt"), stacklevel=2)
    return empty


@dataclass
class SiteResult:
    """What a build did: the index written, the flight pages rebuilt and kept, the logs skipped
    (with reasons), the pages removed, and whether the comparison page was rebuilt."""

    index: Path
    built: list[str]
    kept: list[str]
    skipped: dict[str, str]
    removed: list[str]
    comparison: bool


def _fmt(value: float | None, digits: int = 1) -> tuple[str, str]:
    """A number's cell text and sort value (empty for none)."""
    return ("–", "") if value is None else (f"{value:.{digits}f}", repr(value))


def index_html(flights: dict[str, dict], skipped: dict[str, str], comparison: str | None, folder: str,
               made: dict) -> str:
    """The index page: the flights table (sortable, filterable), the skipped logs, provenance."""
    heads = [("flight", "text"), ("date (UTC)", "text"), ("vehicle", "text"), ("duration [s]", "num"),
             ("controller", "text"), ("firmware", "text"), ("mode time", "text"), ("warnings", "num"),
             *((label, "num") for _, label in IAE_COLUMNS)]
    rows = []
    for name, f in sorted(flights.items()):
        r = f["row"]
        warns = r["warnings"]
        cells = [f"<td class='name'><a href='{escape(f['page'])}'>{escape(name)}</a></td>",
                 f"<td class='name'>{escape(r['date'] or '–')}</td>", f"<td class='name'>{escape(r['vehicle'])}</td>",
                 "<td data-v='{1}'>{0}</td>".format(*_fmt(r["duration_s"])),
                 f"<td class='name'>{escape(r['controller'] or 'own')}</td>",
                 f"<td class='name'>{escape(r['firmware'] or '–')}</td>",
                 "<td class='name'>" + escape(", ".join(f"{m} {s:.0f} s" for m, s in r["modes"]) or "–") + "</td>",
                 f"<td data-v='{len(warns)}' title='{escape('; '.join(warns))}'>{len(warns)}</td>",
                 *("<td data-v='{1}'>{0}</td>".format(*_fmt(r[c])) for c, _ in IAE_COLUMNS)]
        rows.append("<tr>" + "".join(cells) + "</tr>")
    head = "".join(f"<th data-type='{kind}'{' class=name' if kind == 'text' else ''}>{escape(label)}</th>"
                   for label, kind in heads)
    links = (("<p><a id='comparison' href='" + COMPARISON + "'>comparison report</a> of the folder's flights</p>")
             if comparison is None else f"<p class='note'>No comparison report: {escape(comparison)}.</p>")
    table = (f"<p><input id='filter' type='search' placeholder='filter: words in any column' "
             f"aria-label='filter the flights'> <span id='shown' class='note'></span></p>"
             f"<div class='scroll'><table id='flights'><thead><tr>{head}</tr></thead><tbody>{''.join(rows)}"
             "</tbody></table></div><p class='note'>Click a column's heading to sort by it (again: the other way). "
             "IAE in the paper's convention over the report's window, where the flight has a reference; "
             "a warning count's tooltip lists them.</p>")
    bad = "".join(f"<li><code>{escape(n)}</code>: {escape(r)}</li>" for n, r in sorted(skipped.items()))
    sections = [INDEX_CSS, links, "<h2>Flights</h2>", table,
                f"<h2>Skipped files</h2><ul id='skipped'>{bad or '<li>none</li>'}</ul>",
                provenance_html(made, [f"folder: <code>{escape(folder)}</code>"])]
    intro = f"<p class='note'>{len(flights)} flights, {len(skipped)} logs skipped.</p>"
    return page(f"flightlab flights: {folder}", intro, sections, RenderedCharts({}, [INDEX_SCRIPT]))


def _remove(path: Path) -> None:
    """Remove a file the site no longer needs (a page of a removed log, an outdated script file)."""
    try:
        path.unlink()
    except FileNotFoundError:
        pass
    except OSError as exc:
        raise ConfigError(str(path), f"cannot remove this file the site no longer needs ({exc.strerror})")


def build_site(listing: Listing, site_dir: str | Path, *, settings: TaskSettings | None = None,
               interactive: bool = True, mode: str = "auto", progress: Callable[[str, int, int], None] | None = None,
               command_line: str | None = None, **overrides: Any) -> SiteResult:
    """Write (or bring up to date) the site of a folder's flights.

    Parameters
    ----------
    listing : Listing
        The folder's logs, local or remote (:func:`flightlab.sources.resolve_source`).
    site_dir : str or Path
        The site's folder (created).
    settings : TaskSettings, optional
        As for :func:`flightlab.report.build.build_report`; its engine builds the flight pages
        (one task per log) and analyses the folder for the comparison page.
    interactive : bool
        Bokeh figures; False: static SVG and no script but the index's.
    mode : {"auto", "comparison", "fleet"}
        The comparison page's kind (:data:`flightlab.report.build.REPORT_MODES`).
    progress : callable, optional
        ``progress(stage, done, total)``.
    command_line : str, optional
        Shown under provenance.
    **overrides
        Fields of ``settings`` to replace.

    Returns
    -------
    SiteResult

    Raises
    ------
    ConfigError
        A page of a removed log that cannot be removed.
    OutputError
        A page the file system refused.
    """
    settings = settings_with(settings, **overrides)
    remote = settings.cache_dir is not None and any(not e.local for e in listing.entries)
    index = SourceIndex(settings.cache_dir) if remote else None
    try:
        return _build(listing, Path(site_dir), settings, index, interactive, mode, progress or (lambda *_: None),
                      command_line)
    finally:
        if index is not None:
            index.close()


def _build(listing: Listing, site_dir: Path, settings: TaskSettings, index: SourceIndex | None, interactive: bool,
           mode: str, step: Callable[[str, int, int], None], command_line: str | None) -> SiteResult:
    (site_dir / FLIGHTS).mkdir(parents=True, exist_ok=True)
    state = read_state(site_dir / STATE)
    asset = write_asset(site_dir / ASSETS) if interactive else ""   # a static site runs no script file
    for old in (site_dir / ASSETS).glob("flightlab-*.js"):
        if old.name != asset:
            _remove(old)
    keyed = lambda sha256: page_key(sha256, settings.key(), interactive, asset)  # noqa: E731
    plan = _plan(listing, site_dir, state, keyed, index, settings.verify)
    with settings.open_engine() as engine:
        try:
            built = _flight_pages(plan, engine, settings, site_dir, asset, interactive, command_line, step, keyed,
                                  index)
        finally:
            state = {**state, "flights": plan.flights, "skipped": plan.skipped_state}
            _write_json(site_dir / STATE, state)
        removed = []
        wanted = {f["page"] for f in plan.flights.values()}
        for stale in sorted((site_dir / FLIGHTS).glob("*.html")):
            if f"{FLIGHTS}/{stale.name}" not in wanted:
                _remove(stale)
                removed.append(stale.name)
        key = hashlib.sha256(repr(sorted((n, f["key"]) for n, f in plan.flights.items())).encode()).hexdigest()
        comparison = state.get("comparison") or {}
        rebuilt = comparison.get("key") != key or (comparison.get("reason") is None
                                                   and not (site_dir / COMPARISON).is_file())
        if rebuilt:
            step("comparison", 0, 1)
            comparison = {"key": key, "reason": _comparison(listing, site_dir, settings, engine, mode, interactive,
                                                            asset, command_line)}
            _write_json(site_dir / STATE, {**state, "comparison": comparison})
            step("comparison", 1, 1)
    html = index_html(plan.flights, plan.skipped, comparison.get("reason"), listing.root, provenance(command_line))
    written = write_atomic(site_dir / INDEX, lambda p: p.write_text(html, encoding="utf-8"))
    return SiteResult(written, built, plan.kept, plan.skipped, removed, rebuilt)


@dataclass
class _Plan:
    """What a build starts from: the pages kept (with their index rows), the logs skipped before
    whose bytes did not change, and the pages to build."""

    flights: dict[str, dict]
    skipped: dict[str, str]
    skipped_state: dict[str, dict]
    kept: list[str]
    jobs: list[PageJob]


def _plan(listing: Listing, site_dir: Path, state: dict, keyed: Callable[[str], str], index: SourceIndex | None,
          verify: bool) -> _Plan:
    plan = _Plan({}, {}, {}, [], [])
    for entry in listing.entries:
        digest = known_hash(entry, index, verify, local=True)
        key = keyed(digest) if digest is not None else None
        old, bad = state["flights"].get(entry.name), state["skipped"].get(entry.name)
        if key is not None and old and old["key"] == key and (site_dir / old["page"]).is_file():
            plan.flights[entry.name] = old
            plan.kept.append(entry.name)
        elif key is not None and bad and bad["key"] == key:
            plan.skipped[entry.name] = bad["reason"]
            plan.skipped_state[entry.name] = bad
        else:
            plan.jobs.append(PageJob(entry, page_path(entry.name), digest))
    return plan


def _flight_pages(plan: _Plan, engine, settings: TaskSettings, site_dir: Path, asset: str, interactive: bool,
                  command_line: str | None, step: Callable[[str, int, int], None], keyed: Callable[[str], str],
                  index: SourceIndex | None) -> list[str]:
    """Build the planned pages on ``engine``, recording each in ``plan`` (and each remote object's
    hash in ``index``); the names built. A log that could not be read keeps the key of its known
    hash, if any, so that it is tried again only when its bytes change."""
    built = []
    step("flight pages", 0, len(plan.jobs))
    outcomes = engine.map(flight_page_task, plan.jobs, settings, str(site_dir), asset, interactive, command_line)
    for done, outcome in enumerate(outcomes, start=1):
        job = plan.jobs[outcome.index]
        if outcome.ok:
            row, sha256 = outcome.value
            plan.flights[job.entry.name] = {"key": keyed(sha256), "page": job.page, "row": row}
            if index is not None and not job.entry.local:
                index.record(job.entry, sha256)
            built.append(job.entry.name)
        else:
            plan.skipped[job.entry.name] = outcome.value
            plan.skipped_state[job.entry.name] = {"key": keyed(job.sha256) if job.sha256 else None,
                                                  "reason": outcome.value}
        step("flight pages", done, len(plan.jobs))
    return built


def _comparison(listing: Listing, site_dir: Path, settings: TaskSettings, engine, mode: str, interactive: bool,
                asset: str, command_line: str | None) -> str | None:
    """Write the comparison page; None, or why there is none (and no page)."""
    from flightlab.report.build import build_report

    try:
        build_report(listing, site_dir / COMPARISON, settings=settings, engine=engine, mode=mode,
                     command_line=command_line, interactive=interactive,
                     site=Site(f"{ASSETS}/{asset}", ((INDEX, "all flights"),)))
    except MissingDataError as exc:
        _remove(site_dir / COMPARISON)
        return exc.problem
    return None


def _write_json(path: Path, value: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(value, indent=1, sort_keys=True, allow_nan=False)
    write_atomic(path, lambda p: p.write_text(text, encoding="utf-8"))
