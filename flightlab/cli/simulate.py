"""`flightlab simulate`: fly the mission in the bundled simulator."""
from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import Annotated, Optional

import typer

from flightlab.cli.app import app, user_errors


class LogFormat(str, Enum):
    ulog = "ulog"
    mcap = "mcap"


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
    fmt: Annotated[LogFormat, typer.Option("--format", help="ulog (.ulg) or mcap (ROS 2, px4_msgs).")] = "ulog",
    compress: Annotated[bool, typer.Option(help="Gzip the ULogs (.ulg.gz).")] = False,
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder.")] = Path("sample_logs"),
) -> None:
    """Simulate the paper's mission and write PX4-style ULogs (defaults: the sample_logs/ conditions)."""
    from rich.progress import Progress

    from flightlab.mission import get_mission
    from flightlab.sim.batch import plan_runs, simulate_runs

    get_mission(mission)
    suffix = ".mcap" if LogFormat(fmt) is LogFormat.mcap else (".ulg.gz" if compress else ".ulg")
    specs = plan_runs(controller or ["bs-smc", "pd"], runs, seed, mission, out, suffix)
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
