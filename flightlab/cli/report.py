"""`flightlab report`: the HTML comparison report."""
from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, Optional

import typer

from flightlab.analysis.window import Window
from flightlab.cli.app import MappingOption, ReaderOption, UlogReader, app, check_output, parsed_by, progress_bar, use_reader, user_errors

REPORT_SUFFIXES = (".html", ".htm")


@app.command()
@user_errors
def report(
    folder: Annotated[Path, typer.Argument(help="Folder of logs (searched recursively).")] = Path("sample_logs"),
    output: Annotated[Optional[Path], typer.Option(
        "-o", "--output", help="HTML file (default: reports/FOLDER-report.html in the current folder).")] = None,
    manifest: Annotated[Optional[Path], typer.Option(help="CSV (file,label) or TOML [labels] file.")] = None,
    window: Annotated[Window, typer.Option(parser=parsed_by(Window.parse), metavar="WINDOW",
                                           help="whole, reference or START:END [s].")] = "reference",
    cache: Annotated[bool, typer.Option(help="Use the parse cache.")] = True,
    jobs: Annotated[Optional[int], typer.Option(min=1, help="Worker processes (default: CPUs).")] = None,
    mapping: MappingOption = None,
    reader: ReaderOption = UlogReader.fast,
) -> None:
    """The comparison report: the paper's figures 2-13 and Table 2, and more, as one HTML file."""
    use_reader(reader)
    from flightlab.io.cache import default_cache_dir
    from flightlab.report.build import build_report, default_report_path

    target = check_output(output or default_report_path(folder), suffixes=REPORT_SUFFIXES)
    with progress_bar() as progress:
        task = progress.add_task("report", total=None)

        def advance(stage, done, total):
            progress.update(task, description=stage, completed=done, total=total)

        path = build_report(folder, target, manifest, window, default_cache_dir() if cache else None, jobs, advance,
                            command_line="flightlab " + " ".join(sys.argv[1:]), mapping=mapping)
    typer.echo(f"wrote {path}")
