"""`flightlab export`: the aligned table as CSV or Parquet."""
from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import Annotated, Optional

import typer

from flightlab.cli.app import ReaderOption, UlogReader, app, user_errors


class TableFormat(str, Enum):
    csv = "csv"
    parquet = "parquet"


@app.command()
@user_errors
def export(
    log: Annotated[Path, typer.Argument(help="ULog or MCAP file.")],
    to: Annotated[TableFormat, typer.Option("--to", help="Output format.")] = TableFormat.csv,
    output: Annotated[Optional[Path], typer.Option("-o", "--output", help="Output file.")] = None,
    rate: Annotated[float, typer.Option(help="Grid rate [Hz].")] = 100.0,
    mapping: Annotated[Optional[Path], typer.Option(help="MCAP channel mapping (TOML).")] = None,
    reader: ReaderOption = UlogReader.fast,
) -> None:
    """Write the aligned table (uniform time grid, paper frame, SI units)."""
    from flightlab.atomic import write_table
    from flightlab.io import load

    table = load(log, mapping, reader.value).table(rate)
    target = output or log.with_name(log.name.split(".")[0] + f".{to.value}")
    write_table(table, target, to.value)
    typer.echo(f"wrote {target} ({len(table)} rows, {len(table.columns)} columns)")
