"""`flightlab export`: the aligned table as CSV or Parquet."""

from enum import Enum
from pathlib import Path
from typing import Annotated, Optional

import typer

from flightlab.cli.app import MappingOption, ReaderOption, UlogReader, app, check_output, number, user_errors

MAX_RATE_HZ = 1000.0
"""Highest grid rate [Hz]: above the fastest stream PX4 logs (the 1 kHz IMU)."""


class TableFormat(str, Enum):
    csv = "csv"
    parquet = "parquet"


@app.command()
@user_errors
def export(
    log: Annotated[Path, typer.Argument(help="ULog or MCAP file.")],
    to: Annotated[TableFormat, typer.Option("--to", help="Output format.")] = TableFormat.csv,
    output: Annotated[Optional[Path], typer.Option(
        "-o", "--output", help="Output file (default: the log's name in the current folder).")] = None,
    rate: Annotated[float, typer.Option(callback=number(0.0, MAX_RATE_HZ, low_open=True),
                                        help=f"Grid rate [Hz], above 0 and at most {MAX_RATE_HZ:g}.")] = 100.0,
    mapping: MappingOption = None,
    reader: ReaderOption = UlogReader.fast,
) -> None:
    """Write the aligned table (uniform time grid, paper frame, SI units)."""
    from flightlab.atomic import write_table
    from flightlab.io import load

    target = output or Path(log.name.split(".")[0] + f".{to.value}")
    check_output(target, inputs=[log] + ([mapping] if mapping else []))
    table = load(log, mapping, reader.value).table(rate)
    write_table(table, target, to.value)
    typer.echo(f"wrote {target} ({len(table)} rows, {len(table.columns)} columns)")
