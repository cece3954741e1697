"""The flightlab command line: thin wrappers around the library."""
from __future__ import annotations

import functools
import json
import sys
from enum import Enum
from pathlib import Path
from typing import Annotated, Optional

import typer

from flightlab.errors import FlightlabError

app = typer.Typer(no_args_is_help=True, add_completion=False,
                  help="Flight-log analysis for comparing quadrotor controllers (BS+SMC vs PD).")

DEBUG = {"on": False}


def fail(message: str) -> None:
    """Print one error line and stop with exit code 2."""
    typer.echo(f"flightlab: error: {message}", err=True)
    raise typer.Exit(2)


def user_errors(command):
    """Turn FlightlabError into one line on stderr and exit code 2 (traceback with --debug)."""

    @functools.wraps(command)
    def wrapper(*args, **kwargs):
        try:
            return command(*args, **kwargs)
        except FlightlabError as exc:
            if DEBUG["on"]:
                raise
            fail(str(exc))

    return wrapper


@app.callback()
def main(debug: Annotated[bool, typer.Option(help="Show tracebacks for errors.")] = False) -> None:
    """flightlab: compare controllers across real and simulated flights."""
    DEBUG["on"] = debug


@app.command()
def info(
    logs: Annotated[list[Path], typer.Argument(help="ULog (.ulg, .ulg.gz) or MCAP files.")],
    as_json: Annotated[bool, typer.Option("--json", help="Machine-readable output.")] = False,
) -> None:
    """Summarise logs: vehicle, firmware, duration, streams, modes, setpoints, warnings."""
    from flightlab.io import load
    from flightlab.summary import summary_dict, summary_text

    results, failed = [], False
    for path in logs:
        try:
            flight = load(path)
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
) -> None:
    """Write the aligned table (uniform time grid, paper frame, SI units)."""
    from flightlab.atomic import write_atomic
    from flightlab.io import load

    table = load(log).table(rate)
    target = output or log.with_name(log.name.split(".")[0] + f".{to.value}")
    if to is TableFormat.csv:
        write_atomic(target, lambda p: table.to_csv(p, index=False, float_format="%.9g"))
    else:
        write_atomic(target, lambda p: table.to_parquet(p, index=False))
    typer.echo(f"wrote {target} ({len(table)} rows, {len(table.columns)} columns)")


@app.command()
@user_errors
def simulate(
    controller: Annotated[Optional[list[str]], typer.Option(
        "--controller", "-c", help="bs-smc or pd; repeat for both (default: both).")] = None,
    runs: Annotated[int, typer.Option(min=1, help="Runs per controller.")] = 10,
    seed: Annotated[int, typer.Option(help="Seed of run 0; run i uses seed + i.")] = 0,
    mission: Annotated[str, typer.Option(help="paper (as printed) or paper-smooth.")] = "paper-smooth",
    wind: Annotated[str, typer.Option(help="none, light, moderate or severe (Dryden).")] = "light",
    mean_wind: Annotated[float, typer.Option(help="Mean wind speed [m/s], from the North-East.")] = 0.0,
    noise: Annotated[str, typer.Option(help="Sensor errors: none or paper.")] = "paper",
    gains: Annotated[Optional[str], typer.Option(help="Gain set name or TOML file.")] = None,
    model: Annotated[str, typer.Option(help="full (6-DOF) or paper (simplified eq. 15).")] = "full",
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder.")] = Path("sample_logs"),
) -> None:
    """Simulate the paper's mission and write PX4-style ULogs (defaults: the sample_logs/ conditions)."""
    from rich.progress import Progress

    from flightlab.mission import get_mission
    from flightlab.sim.batch import plan_runs, simulate_runs

    get_mission(mission)
    specs = plan_runs(controller or ["bs-smc", "pd"], runs, seed, mission, out)
    conditions = dict(mission=mission, wind=wind, mean_wind=mean_wind, noise=noise, gains=gains, model=model)
    crashes = []
    with Progress(transient=True) as progress:
        task = progress.add_task("simulating", total=len(specs))

        def done(spec, crashed_at):
            progress.advance(task)
            if crashed_at is not None:
                crashes.append(f"{spec.path.name}: crashed at t = {crashed_at:.2f} s")

        written = list(simulate_runs(specs, done, **conditions))
    typer.echo(f"wrote {len(written)} logs to {out}")
    for line in crashes:
        typer.echo(line)


def run() -> None:
    """Console-script entry point."""
    try:
        app()
    except KeyboardInterrupt:
        sys.exit(130)
