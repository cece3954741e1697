"""`flightlab info`: summarise logs."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Optional

import typer

from flightlab.cli.app import ReaderOption, UlogReader, app
from flightlab.errors import FlightlabError


@app.command()
def info(
    logs: Annotated[list[Path], typer.Argument(help="ULog (.ulg, .ulg.gz) or MCAP files.")],
    as_json: Annotated[bool, typer.Option("--json", help="Machine-readable output.")] = False,
    mapping: Annotated[Optional[Path], typer.Option(help="MCAP channel mapping (TOML).")] = None,
    reader: ReaderOption = UlogReader.fast,
) -> None:
    """Summarise logs: vehicle, firmware, duration, streams, modes, setpoints, warnings."""
    from flightlab.io import load
    from flightlab.summary import summary_dict, summary_text

    results, failed = [], False
    for path in logs:
        try:
            flight = load(path, mapping, reader.value)
        except FlightlabError as exc:
            failed = True
            typer.echo(f"flightlab: error: {exc}", err=True)
            continue
        if as_json:
            results.append(summary_dict(flight))
        else:
            typer.echo(summary_text(flight))
    if as_json:
        typer.echo(json.dumps(results if len(logs) > 1 else (results[0] if results else None),
                              indent=2, default=str))
    if failed:
        raise typer.Exit(2)
