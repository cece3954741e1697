"""`flightlab replay`: re-run a controller on a log's states."""

from pathlib import Path
from typing import Annotated, Optional

import typer

from flightlab.cli.app import (JsonAlias, MappingOption, ReaderOption, TextOrJson, UlogReader, app, check_output, chosen_format, echo_json,
                               user_errors)
from flightlab.registry import FALLBACK, controller as controller_spec, names_text

TABLE_SUFFIXES = (".csv", ".parquet")
PLOT_SUFFIXES = (".png", ".svg", ".pdf")


@app.command()
@user_errors
def replay(
    log: Annotated[Path, typer.Argument(help="ULog or MCAP file with states and a position reference.")],
    controller: Annotated[str, typer.Option("--controller", "-c", help=f"{names_text()}.")] = FALLBACK,
    gains: Annotated[Optional[str], typer.Option(help="Gain set name or TOML file.")] = None,
    output: Annotated[Optional[Path], typer.Option("-o", "--output", help="Table (.csv or .parquet).")] = None,
    plot: Annotated[Optional[Path], typer.Option(help="PNG, SVG or PDF: reconstructed vs logged PWM.")] = None,
    fmt: Annotated[TextOrJson, typer.Option("--format", help="Output format of the summary.")] = TextOrJson.text,
    as_json: JsonAlias = False,
    mapping: MappingOption = None,
    reader: ReaderOption = UlogReader.fast,
) -> None:
    """Re-run a controller on the logged states: thrust, torques, motors, PWM, control percent."""
    if controller_spec(controller).log_parameters is not None:
        replay_px4_cli(log, chosen_format(fmt, as_json), gains=gains, output=output, plot=plot)
        return
    from flightlab.analysis.replay import replay as run_replay
    from flightlab.atomic import write_atomic, write_table
    from flightlab.control.controllers import Controller
    from flightlab.io import load

    summary_format = chosen_format(fmt, as_json)
    Controller.for_name(controller, gains)
    inputs = [log] + ([Path(gains)] if gains and Path(gains).exists() else [])
    for target, suffixes in ((output, TABLE_SUFFIXES), (plot, PLOT_SUFFIXES)):
        if target:
            check_output(target, inputs=inputs, suffixes=suffixes)
    flight = load(log, mapping, reader.value)
    result = run_replay(flight, controller, gains)
    if output:
        write_table(result.table, output)
    if plot:
        from flightlab.report.charts import Book
        from flightlab.report.comparison import replay_chart, replay_source
        from flightlab.report.static import draw

        book = Book()
        fig = draw(replay_chart("replay", replay_source(book, "replay", result.table), log.name), book)
        write_atomic(plot, lambda p: fig.savefig(p, format=plot.suffix.lower().lstrip(".")))
    if summary_format == "json":
        echo_json(result.summary())
        return
    if flight.meta.mapping:
        typer.echo(f"mapping: {flight.meta.mapping}")
    typer.echo(result.note)
    if result.comparison is not None:
        typer.echo(result.comparison.to_string(float_format=lambda v: f"{v:.4g}"))
    else:
        typer.echo("no motor PWM in the log to compare with")
    for target in (output, plot):
        if target:
            typer.echo(f"wrote {target}")


def replay_px4_cli(log: Path, summary_format: str, **unused: object) -> None:
    """``replay -c px4``: print the stage table (or its JSON)."""
    from flightlab.analysis.px4_replay import replay_px4
    from flightlab.errors import ConfigError

    given = [f"--{name}" for name, value in unused.items() if value is not None]
    if given:
        raise ConfigError(None, f"{', '.join(given)} do not apply to -c px4 (it replays the log's own parameters)")
    result = replay_px4(log)
    if summary_format == "json":
        echo_json(result.summary())
    else:
        typer.echo(result.text())
