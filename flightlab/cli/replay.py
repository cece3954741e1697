"""`flightlab replay`: re-run a controller on a log's states."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Optional

import typer

from flightlab.cli.app import app, user_errors


@app.command()
@user_errors
def replay(
    log: Annotated[Path, typer.Argument(help="ULog or MCAP file with states and a position reference.")],
    controller: Annotated[str, typer.Option("--controller", "-c", help="bs-smc or pd.")] = "bs-smc",
    gains: Annotated[Optional[str], typer.Option(help="Gain set name or TOML file.")] = None,
    output: Annotated[Optional[Path], typer.Option("-o", "--output", help="Table (.csv or .parquet).")] = None,
    plot: Annotated[Optional[Path], typer.Option(help="PNG or SVG: reconstructed vs logged PWM.")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print a JSON summary.")] = False,
) -> None:
    """Re-run a controller on the logged states: thrust, torques, motors, PWM, control percent."""
    from flightlab.analysis.replay import replay as run_replay
    from flightlab.atomic import write_atomic, write_table
    from flightlab.io import load

    result = run_replay(load(log), controller, gains)
    if output:
        write_table(result.table, output)
    if plot:
        from flightlab.report.charts import Book
        from flightlab.report.comparison import replay_chart, replay_source
        from flightlab.report.static import draw

        book = Book()
        fig = draw(replay_chart("replay", replay_source(book, "replay", result.table), log.name), book)
        write_atomic(plot, lambda p: fig.savefig(p, format=plot.suffix.lstrip(".") or "png"))
    if as_json:
        typer.echo(json.dumps(result.summary(), indent=2, default=float))
        return
    typer.echo(result.note)
    if result.comparison is not None:
        typer.echo(result.comparison.to_string(float_format=lambda v: f"{v:.4g}"))
    else:
        typer.echo("no motor PWM in the log to compare with")
    for target in (output, plot):
        if target:
            typer.echo(f"wrote {target}")
