"""`flightlab simulate`: fly the mission in the bundled simulator."""

from enum import Enum
from pathlib import Path
from typing import Annotated, Optional

import typer

from flightlab.cli.app import app, check_output, number, progress_bar, user_errors
from flightlab.errors import ConfigError


class LogFormat(str, Enum):
    ulog = "ulog"
    mcap = "mcap"


@app.command()
@user_errors
def simulate(
    controller: Annotated[Optional[list[str]], typer.Option(
        "--controller", "-c", help="bs-smc or pd; repeat for both (default: both).")] = None,
    runs: Annotated[int, typer.Option(min=1, max=1000, help="Runs per controller.")] = 10,
    seed: Annotated[int, typer.Option(min=0, help="Seed of run 0; run i uses seed + i.")] = 0,
    mission: Annotated[str, typer.Option(help="paper (as printed) or paper-smooth.")] = "paper-smooth",
    campaign: Annotated[str, typer.Option(
        help="Run-to-run conditions: a campaign name, a campaign TOML file, or none "
             "(then --wind, --mean-wind and --noise apply).")] = "paper-outdoor",
    estimator: Annotated[Optional[str], typer.Option(
        help="What the controllers see: ekf (onboard estimator), ideal (true state) or raw "
             "(true state plus error series). Default: ekf with a campaign, raw without.")] = None,
    wind: Annotated[Optional[str], typer.Option(
        help="With --campaign none: none, light (default), moderate or severe (Dryden).")] = None,
    mean_wind: Annotated[Optional[float], typer.Option(
        callback=number(), help="With --campaign none: mean wind speed [m/s], from the North-East (default 0).")] = None,
    noise: Annotated[Optional[str], typer.Option(
        help="With --campaign none: sensor errors, none or paper (default).")] = None,
    gains: Annotated[Optional[str], typer.Option(help="Gain set name or TOML file.")] = None,
    model: Annotated[str, typer.Option(help="full (6-DOF) or paper (simplified eq. 15).")] = "full",
    fmt: Annotated[LogFormat, typer.Option("--format", help="ulog (.ulg) or mcap (ROS 2, px4_msgs).")] = "ulog",
    compress: Annotated[bool, typer.Option(help="Gzip the ULogs (.ulg.gz).")] = False,
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder.")] = Path("sample_logs"),
) -> None:
    """Simulate the paper's mission and write PX4-style logs (defaults: the sample_logs/ conditions)."""
    from flightlab.control.controllers import Controller
    from flightlab.mission import get_mission
    from flightlab.io.simruns import conditions_label, plan_runs, simulate_runs
    from flightlab.sim.runner import check_conditions

    controllers = controller or ["bs-smc", "pd"]
    get_mission(mission)
    conditions = dict(mission=mission, gains=gains, model=model, estimator=estimator)
    if campaign != "none":
        if wind is not None or mean_wind is not None or noise is not None:
            raise ConfigError(None, "--wind, --mean-wind and --noise go with --campaign none; "
                                    "a campaign draws the wind and the sensors")
        conditions["campaign"] = campaign
    else:
        conditions.update(wind=wind or "light", mean_wind=mean_wind or 0.0, noise=noise or "paper")
    check_conditions(**{k: v for k, v in conditions.items() if k not in ("mission", "gains")})
    for name in controllers:
        Controller.for_name(name, gains)
    check_output(out, folder=True)
    suffix = ".mcap" if LogFormat(fmt) is LogFormat.mcap else (".ulg.gz" if compress else ".ulg")
    specs = plan_runs(controllers, runs, seed, conditions_label(conditions), out, suffix)
    crashes = []
    with progress_bar() as progress:
        task = progress.add_task("simulating", total=len(specs))

        def done(spec, crashed_at):
            progress.advance(task)
            if crashed_at is not None:
                crashes.append(f"{spec.path.name}: crashed at t = {crashed_at:.2f} s")

        written = list(simulate_runs(specs, done, **conditions))
    typer.echo(f"wrote {len(written)} logs to {out}")
    for line in crashes:
        typer.echo(line)
