"""`flightlab analyse`: per-run metrics, Table 2 and the tests."""

from enum import Enum
from typing import Annotated, Optional

import typer

from flightlab.analysis.thresholds import Threshold, parse_rule
from flightlab.cli.app import (EXIT_THRESHOLD, JsonAlias, MappingOption, ReaderOption, UlogReader, app, chosen_format,
                               echo_json, parsed_by, progress_bar, user_errors)
from flightlab.cli.batch_options import (CacheOption, DatasetOption, EngineName, EngineOption, JobsOption,
                                         ManifestOption, SchedulerOption, VerifyOption, WindowOption, WorkersOption,
                                         batch_settings)


class AnalysisFormat(str, Enum):
    text = "text"
    json = "json"
    csv = "csv"
    markdown = "markdown"


@app.command()
@user_errors
def analyse(
    ctx: typer.Context,
    source: Annotated[str, typer.Argument(
        help="Folder of logs (searched recursively), glob, manifest (.toml/.csv), or URL "
             "(s3://bucket/prefix/, gs://, memory://, file://).")] = "sample_logs",
    manifest: ManifestOption = None,
    window: WindowOption = "reference",
    fmt: Annotated[AnalysisFormat, typer.Option("--format", help="Output format.")] = AnalysisFormat.text,
    as_json: JsonAlias = False,
    fail_if: Annotated[Optional[list[Threshold]], typer.Option(
        "--fail-if", parser=parsed_by(parse_rule), metavar="RULE",
        help='Exit 1 if any group breaks a threshold, e.g. "iae_x > 1500" (repeatable).')] = None,
    cache: CacheOption = True,
    jobs: JobsOption = None,
    mapping: MappingOption = None,
    reader: ReaderOption = UlogReader.fast,
    engine: EngineOption = EngineName.local,
    scheduler: SchedulerOption = None,
    workers: WorkersOption = None,
    out_dataset: DatasetOption = None,
    verify: VerifyOption = False,
) -> None:
    """Metrics per run, Table 2 per controller (with the published values) and the statistical tests."""
    from flightlab.analysis.analyse import analyse as run_analyse
    from flightlab.analysis.analyse import require_runs, table2_text
    from flightlab.analysis.thresholds import check_thresholds
    from flightlab.sources import resolve_source

    output = chosen_format(fmt, as_json)
    settings = batch_settings(ctx)
    listing = resolve_source(source, manifest)
    with progress_bar(counts=True) as progress:
        task = progress.add_task("analysing", total=len(listing.entries))
        result = run_analyse(listing, settings=settings, progress=lambda _: progress.advance(task))
    if out_dataset is not None:
        typer.echo(f"run dataset {out_dataset}: {len(result.runs)} rows, {len(result.reused)} reused", err=True)
    runs = result.runs
    if output == "json":
        echo_json({"window": result.window.describe(), "runs": runs.to_dict(orient="records"),
                   "table2": result.table2.reset_index().to_dict(orient="records"),
                   "tests": result.tests.reset_index().to_dict(orient="records"),
                   "repeatability": result.repeatability.reset_index().to_dict(orient="records"),
                   "findings": result.findings,
                   "skipped": [{"file": f, "reason": r} for f, r in result.skipped]})
    elif output == "csv":
        if not runs.empty:
            typer.echo(runs.to_csv(index=False, float_format="%.6g"), nl=False)
    else:
        columns = ["file", "group"] + [f"iae_paper_{a}" for a in ("x", "y", "z")]
        if "crashed_at" in runs and runs["crashed_at"].notna().any():
            columns.append("crashed_at")
        if not runs.empty:
            shown = runs[columns].rename(columns=lambda c: c.replace("iae_paper_", "IAE ").replace("_", " "))
            typer.echo(shown.to_markdown(index=False, floatfmt=".1f") if output == "markdown"
                       else shown.to_string(index=False, float_format=lambda v: f"{v:.1f}"))
            typer.echo("")
            typer.echo(table2_text(result))
            for name, count in runs["mapping"].value_counts().sort_index().items():
                typer.echo(f"mapping: {name} ({count} runs)")
        for name, reason in result.skipped:
            typer.echo(f"skipped {name}: {reason}")
    require_runs(result, listing.root)
    failures = check_thresholds(result.table2, fail_if or [])
    for line in failures:
        typer.echo(f"threshold broken: {line}", err=True)
    if failures:
        raise typer.Exit(EXIT_THRESHOLD)
