"""`flightlab report`: the comparison report of a folder (or a site of its flights), the report of one
flight, or chosen flights overlaid."""

import contextlib
import hashlib
import os
import shutil
import sys
from enum import Enum
from pathlib import Path
from typing import Annotated, List, Optional

import typer

from flightlab.cli.app import MappingOption, ReaderOption, UlogReader, app, check_output, progress_bar, user_errors
from flightlab.cli.batch_options import (CacheOption, DatasetOption, EngineName, EngineOption, JobsOption,
                                         ManifestOption, SchedulerOption, VerifyOption, WindowOption, WorkersOption,
                                         FOLDER_ONLY, ONE_LOG_ONLY, batch_settings, given, option_name,
                                         reject_options)
from flightlab.errors import ConfigError
from flightlab.registry import FALLBACK, SIMULATED
from flightlab.samples import SAMPLE_CAMPAIGN

SAMPLE_FOLDER = Path("sample_logs")
REPORT_SUFFIXES = (".html", ".htm")


class Align(str, Enum):
    """``--align``: the event at t = 0 of overlaid flights."""

    takeoff = "takeoff"
    setpoint = "setpoint"


class ReportMode(str, Enum):
    """``--mode``: which report a SOURCE of many logs gets."""

    auto = "auto"
    comparison = "comparison"
    fleet = "fleet"


def campaign_key() -> str:
    """Names the reference campaign: the flightlab version, the controllers and the sample campaign."""
    import flightlab

    return hashlib.sha256(repr((flightlab.__version__, SIMULATED, SAMPLE_CAMPAIGN)).encode()).hexdigest()[:16]


def reference_campaign(cache_root: Path) -> Path:
    """The bundled reference campaign: the sample campaign (:data:`flightlab.samples.SAMPLE_CAMPAIGN`,
    what ``flightlab simulate --compress`` writes: the README's regeneration command for sample_logs/),
    generated once.

    The logs are written (progress bar and summary on stderr) into a temporary folder under
    ``cache_root``, then renamed into place.
    """
    from flightlab.cli.simulate import write_runs
    from flightlab.io.simruns import sample_runs

    target = cache_root / f"reference-campaign-{campaign_key()}"
    if target.is_dir():
        return target
    cache_root.mkdir(parents=True, exist_ok=True)
    partial = cache_root / f".{target.name}-{os.getpid()}"
    shutil.rmtree(partial, ignore_errors=True)
    typer.echo(f"no ./{SAMPLE_FOLDER}: generating the reference campaign into {target} (once)", err=True)
    specs, conditions = sample_runs(partial)
    with contextlib.redirect_stdout(sys.stderr):
        write_runs(specs, conditions, partial)
    try:
        partial.rename(target)
    except OSError:  # another process finished first: its copy is the same
        shutil.rmtree(partial, ignore_errors=True)
    return target


def is_log_file(source: str) -> bool:
    """Whether a SOURCE argument names one log file (not a folder, glob, manifest or URL)."""
    from flightlab.sources import is_url
    from flightlab.sources.manifest import MANIFEST_SUFFIXES

    return not is_url(source) and Path(source).is_file() and Path(source).suffix not in MANIFEST_SUFFIXES


def check_overlay(ctx: typer.Context, sources: list[str]) -> None:
    """Raise ConfigError unless every SOURCE of an overlay is a log file and no option is given
    that applies to one log or a folder only."""
    if bad := next((s for s in sources if not is_log_file(s)), None):
        what = "a folder" if Path(bad).is_dir() else "not a log file" if Path(bad).exists() else "no such file"
        raise ConfigError(bad, f"{what}: with more than one SOURCE, each must be a log file (flights overlaid)")
    for name in FOLDER_ONLY + ONE_LOG_ONLY:
        if name in ctx.params and given(ctx, name):
            raise ConfigError(None, f"{option_name(ctx, name)} does not apply to flights overlaid (more than one log)")


@app.command()
@user_errors
def report(
    ctx: typer.Context,
    sources: Annotated[Optional[List[str]], typer.Argument(
        metavar="[SOURCE]...",
        help="Folder of logs (searched recursively), glob, manifest (.toml/.csv) or URL (s3://, gs://, "
             "memory://, file://) for the comparison or fleet report; one log file (.ulg, .ulg.gz, .mcap) "
             "for its flight report; two or more log files for the flights overlaid. Default: ./sample_logs, "
             "else the bundled reference campaign (generated once into the cache).")] = None,
    output: Annotated[Optional[Path], typer.Option(
        "-o", "--output", help="HTML file (default: reports/NAME-report.html in the current folder); with "
                               "--pages, the site's folder (default: reports/NAME-site).")] = None,
    pages: Annotated[bool, typer.Option(
        "--pages", help="A folder: write a static site (index, a page per flight, the comparison report); a "
                        "rerun rebuilds only the pages whose log changed.")] = False,
    align: Annotated[Align, typer.Option(
        help="Flights overlaid: t = 0 at each flight's take-off (first climb) or first position setpoint.")]
    = Align.takeoff,
    manifest: ManifestOption = None,
    window: WindowOption = "reference",
    controller: Annotated[Optional[str], typer.Option(
        "-c", "--controller", help=f"Flight report: controller to replay (default: the log's, else {FALLBACK}).")] = None,
    static: Annotated[bool, typer.Option("--static", help="Static SVG figures and no script (print, papers).")] = False,
    cache: CacheOption = True,
    jobs: JobsOption = None,
    mapping: MappingOption = None,
    reader: ReaderOption = UlogReader.fast,
    mode: Annotated[ReportMode, typer.Option(
        help="auto: the fleet report (quantile bands, distributions, paged run table) above 100 logs, "
             "else the comparison report.")] = ReportMode.auto,
    engine: EngineOption = EngineName.local,
    scheduler: SchedulerOption = None,
    workers: WorkersOption = None,
    out_dataset: DatasetOption = None,
    verify: VerifyOption = False,
) -> None:
    """The comparison report (the paper's figures 2-13 and Table 2, and more), the fleet report, or one flight's
    report."""
    from flightlab.io.cache import default_cache_dir
    from flightlab.report.build import default_report_path

    sources = sources or []
    command_line = "flightlab " + " ".join(sys.argv[1:])
    if len(sources) > 1:
        check_overlay(ctx, sources)
        return overlay(sources, output, align.value, batch_settings(ctx), static, command_line)
    if given(ctx, "align"):
        raise ConfigError(None, "--align applies to flights overlaid (two or more logs)")
    source = sources[0] if sources else None
    one_log = source is not None and is_log_file(source)
    reject_options(ctx, one_log)
    settings = batch_settings(ctx)
    if source is None:
        source = str(SAMPLE_FOLDER if SAMPLE_FOLDER.is_dir() else reference_campaign(default_cache_dir()))
    if pages:
        return site(source, output, manifest, settings, static, mode.value, command_line)
    target = check_output(output or default_report_path(source), inputs=[source] if one_log else [],
                          suffixes=REPORT_SUFFIXES)
    if one_log:
        from flightlab.report.single import build_flight_report

        path = build_flight_report(Path(source), target, controller, settings=settings, interactive=not static,
                                   command_line=command_line)
        typer.echo(f"wrote {path}")
        return
    from flightlab.report.study_page import build_study_report, is_study  # scipy: not for one flight's page

    if is_study(source):
        typer.echo(f"wrote {build_study_report(Path(source), target, interactive=not static, command_line=command_line)}")
        return
    from flightlab.report.build import build_report
    from flightlab.sources import resolve_source

    listing = resolve_source(source, manifest)
    with progress_bar(counts=True) as progress:
        task = progress.add_task("report", total=None)

        def advance(stage, done, total):
            progress.update(task, description=stage, completed=done, total=total)

        path = build_report(listing, target, settings=settings, mode=mode.value, progress=advance,
                            command_line=command_line, interactive=not static)
    typer.echo(f"wrote {path}")


def overlay(logs: list[str], output: Path | None, align: str, settings, static: bool, command_line: str) -> None:
    """``report A.ulg B.ulg ...``: the flights overlaid, aligned at ``align``."""
    from flightlab.report.overlay import build_overlay_report

    target = check_output(output or Path("reports") / f"{Path(logs[0]).name}-overlay.html", inputs=logs,
                          suffixes=REPORT_SUFFIXES)
    path = build_overlay_report(logs, target, align=align, settings=settings, interactive=not static,
                                command_line=command_line)
    typer.echo(f"wrote {path}")


def site(source: str, output: Path | None, manifest: Path | None, settings, static: bool, mode: str,
         command_line: str) -> None:
    """``report DIR --pages``: the site of a folder's flights, brought up to date."""
    from flightlab.report.site import build_site
    from flightlab.sources import resolve_source, source_name

    target = check_output(output or Path("reports") / f"{source_name(source)}-site", folder=True)
    listing = resolve_source(source, manifest)
    with progress_bar(counts=True) as progress:
        task = progress.add_task("pages", total=None)

        def advance(stage, done, total):
            progress.update(task, description=stage, completed=done, total=total)

        result = build_site(listing, target, settings=settings, interactive=not static, mode=mode,
                            progress=advance, command_line=command_line)
    typer.echo(f"wrote {result.index}: {len(result.built)} flight pages built, {len(result.kept)} unchanged, "
               f"{len(result.skipped)} logs skipped, {len(result.removed)} pages removed")
