"""`flightlab info`: summarise logs."""

from pathlib import Path
from typing import Annotated

import typer

from flightlab.cli.app import EXIT_USER_ERROR, JsonAlias, MappingOption, ReaderOption, TextOrJson, UlogReader, app, chosen_format, echo_json, user_errors
from flightlab.errors import FlightlabError


@app.command()
@user_errors
def info(
    logs: Annotated[list[Path], typer.Argument(help="ULog (.ulg, .ulg.gz) or MCAP files.")],
    fmt: Annotated[TextOrJson, typer.Option("--format", help="Output format.")] = TextOrJson.text,
    as_json: JsonAlias = False,
    mapping: MappingOption = None,
    reader: ReaderOption = UlogReader.fast,
) -> None:
    """Summarise logs: vehicle, firmware, duration, streams, modes, setpoints, warnings.

    JSON output is a list with one entry per log, in the order given; a log that could not be
    read appears as {"source": ..., "error": ...}.
    """
    from flightlab.io import load
    from flightlab.summary import summary_dict, summary_text

    output = chosen_format(fmt, as_json)
    results, failed = [], False
    for path in logs:
        try:
            flight = load(path, mapping, reader.value)
        except FlightlabError as exc:
            failed = True
            typer.echo(f"flightlab: error: {exc}", err=True)
            results.append({"source": str(path), "error": str(exc)})
            continue
        if output == "json":
            results.append(summary_dict(flight))
        else:
            typer.echo(summary_text(flight))
    if output == "json":
        echo_json(results)
    if failed:
        raise typer.Exit(EXIT_USER_ERROR)
