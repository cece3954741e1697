"""`flightlab report`: the comparison report of a folder, or the report of one flight."""

import contextlib
import hashlib
import os
import shutil
import sys
from enum import Enum
from pathlib import Path
from typing import Annotated, Optional

import typer

from flightlab.cli.app import MappingOption, ReaderOption, UlogReader, app, check_output, progress_bar, user_errors
from flightlab.cli.batch_options import (CacheOption, DatasetOption, EngineName, EngineOption, JobsOption,
                                         ManifestOption, SchedulerOption, VerifyOption, WindowOption, WorkersOption,
                                         batch_settings, reject_options)
from flightlab.registry import FALLBACK, SIMULATED
from flightlab.samples import SAMPLE_CAMPAIGN

SAMPLE_FOLDER = Path("sample_logs")
REPORT_SUFFIXES = (".html", ".htm")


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


@app.command()
@user_errors
def report(
    ctx: typer.Context,
    source: Annotated[Optional[str], typer.Argument(
        help="Folder of logs (searched recursively), glob, manifest (.toml/.csv) or URL (s3://, gs://, "
             "memory://, file://) for the comparison or fleet report, or one log file (.ulg, .ulg.gz, .mcap) "
             "for its flight report. Default: ./sample_logs, else the bundled reference campaign (generated "
             "once into the cache).")] = None,
    output: Annotated[Optional[Path], typer.Option(
        "-o", "--output", help="HTML file (default: reports/NAME-report.html in the current folder).")] = None,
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
    from flightlab.sources import is_url
    from flightlab.sources.manifest import MANIFEST_SUFFIXES

    one_log = source is not None and not is_url(source) and Path(source).is_file() \
        and Path(source).suffix not in MANIFEST_SUFFIXES
    reject_options(ctx, one_log)
    settings = batch_settings(ctx)
    if source is None:
        source = str(SAMPLE_FOLDER if SAMPLE_FOLDER.is_dir() else reference_campaign(default_cache_dir()))
    command_line = "flightlab " + " ".join(sys.argv[1:])
    target = check_output(output or default_report_path(source), inputs=[source] if one_log else [],
                          suffixes=REPORT_SUFFIXES)
    from flightlab.report.study_page import build_study_report, is_study

    if is_study(source):
        typer.echo(f"wrote {build_study_report(Path(source), target, interactive=not static, command_line=command_line)}")
        return
    if one_log:
        from flightlab.report.single import build_flight_report

        path = build_flight_report(Path(source), target, controller, settings=settings, interactive=not static,
                                   command_line=command_line)
        typer.echo(f"wrote {path}")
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
