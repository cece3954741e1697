"""`flightlab simulate`: fly the mission in the bundled simulator."""

from enum import Enum
from pathlib import Path
from typing import Annotated, Optional

import typer

from flightlab.cli.app import app, check_output, number, progress_bar, user_errors
from flightlab.errors import ConfigError
from flightlab.estimator import ONBOARD_NAMES
from flightlab.registry import PX4_CASCADE, SIMULATED, names_text
from flightlab.samples import SAMPLE_CAMPAIGN


class LogFormat(str, Enum):
    ulog = "ulog"
    mcap = "mcap"


@app.command()
@user_errors
def simulate(
    controller: Annotated[Optional[list[str]], typer.Option(
        "--controller", "-c", help=f"{names_text(names=SIMULATED)}; repeat for several "
                             f"(default: {names_text(' and ', SAMPLE_CAMPAIGN.controllers)}).")] = None,
    runs: Annotated[int, typer.Option(min=1, max=1000, help="Runs per controller.")] = SAMPLE_CAMPAIGN.runs,
    seed: Annotated[int, typer.Option(min=0, help="Seed of run 0; run i uses seed + i.")] = SAMPLE_CAMPAIGN.seed,
    mission: Annotated[str, typer.Option(help="paper (as printed) or paper-smooth.")] = SAMPLE_CAMPAIGN.mission,
    campaign: Annotated[str, typer.Option(
        help="Run-to-run conditions: a campaign name, a campaign TOML file, or none "
             "(then --wind, --mean-wind and --noise apply).")] = SAMPLE_CAMPAIGN.campaign,
    estimator: Annotated[Optional[str], typer.Option(
        help="What the controllers see: ekf (onboard estimator: Mahony attitude filter and Kalman filter), "
             "ekf2 (joint error-state filter in the manner of EKF2), ideal (true state) or raw (true state "
             "plus error series). Default: "
             f"{SAMPLE_CAMPAIGN.estimator} with a campaign, raw without.")] = None,
    wind: Annotated[Optional[str], typer.Option(
        help="With --campaign none: none, light (default), moderate or severe (Dryden).")] = None,
    mean_wind: Annotated[Optional[float], typer.Option(
        callback=number(), help="With --campaign none: mean wind speed [m/s], from the North-East (default 0).")] = None,
    noise: Annotated[Optional[str], typer.Option(
        help="With --campaign none: sensor errors, none or paper (default).")] = None,
    gains: Annotated[Optional[str], typer.Option(
        help="Gain set name or TOML file; for px4 also a ULog (.ulg, .ulg.gz): its PX4 parameters.")] = None,
    model: Annotated[str, typer.Option(help="full (6-DOF) or paper (simplified eq. 15).")] = SAMPLE_CAMPAIGN.model,
    fmt: Annotated[LogFormat, typer.Option("--format", help="ulog (.ulg) or mcap (ROS 2, px4_msgs).")] = "ulog",
    compress: Annotated[bool, typer.Option(help="Gzip the ULogs (.ulg.gz).")] = False,
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder.")] = Path("sample_logs"),
    setpoints: Annotated[Optional[Path], typer.Option(
        help="Fly a PX4 log's own setpoints over its flight instead of --mission: its position setpoints "
             "(POSCTL, AUTO, OFFBOARD), or in a manual mode (STAB, ALTCTL, MANUAL) its attitude setpoints "
             "with its altitude held, which only px4 flies.")] = None,
    integral: Annotated[Optional[str], typer.Option(
        help="on: fly every controller's gain set with its integral action on (NAME+integral; "
             "bs-smc and pd); off: the sets as they are, which must have it off. Default: the sets' own.")] = None,
    sensors: Annotated[bool, typer.Option(
        help="Also log the raw sensors (sensor_combined, vehicle_air_data, vehicle_gps_position, "
             "vehicle_land_detected) from the preflight on, the estimator's innovations and its EKF2 "
             "parameters, for flightlab calibrate; needs the onboard estimator.")] = False,
) -> None:
    """Simulate the paper's mission and write PX4-style logs (defaults: the sample_logs/ conditions)."""
    from flightlab.control.controllers import Controller
    from flightlab.control.gains import integral_as_asked
    from flightlab.io.px4_gains import gains_from_log, is_log
    from flightlab.io.simruns import conditions_label, plan_runs
    from flightlab.mission import get_mission
    from flightlab.sim.runner import check_conditions

    controllers = controller or list(SAMPLE_CAMPAIGN.controllers)
    get_mission(mission)
    if setpoints is not None:
        from flightlab.calibrate.validate import log_mission

        mission = log_mission(setpoints)
        others = [c for c in controllers if c != PX4_CASCADE]
        if mission.attitude and others:
            raise ConfigError(setpoints, f"flown in a manual mode on attitude setpoints, which only {PX4_CASCADE} "
                                         f"flies (not {', '.join(others)}): pass -c {PX4_CASCADE}")
    if is_log(gains):
        gains = gains_from_log(gains)
    explicit = {k: v for k, v in dict(wind=wind, mean_wind=mean_wind, noise=noise).items() if v is not None}
    if estimator is None and campaign != "none":
        estimator = SAMPLE_CAMPAIGN.estimator
    conditions = dict(mission=mission, gains=gains, model=model, estimator=estimator,
                      campaign=None if campaign == "none" else campaign, **explicit)
    resolved, _ = check_conditions(**{k: v for k, v in conditions.items() if k not in ("mission", "gains")})
    if sensors:
        if resolved not in ONBOARD_NAMES:
            raise ConfigError(None, f"--sensors needs an onboard estimator ({', '.join(ONBOARD_NAMES)}), not {resolved}")
        conditions["keep_sensors"] = True
    per_controller = {}
    for name in controllers:
        flown = Controller.for_name(name, gains).gains
        if (asked := integral_as_asked(flown, integral)) is not flown:
            per_controller[name] = asked  # named NAME+integral in its logs
    check_output(out, folder=True)
    suffix = ".mcap" if LogFormat(fmt) is LogFormat.mcap else (".ulg.gz" if compress else ".ulg")
    write_runs(plan_runs(controllers, runs, seed, conditions_label(conditions), out, suffix, per_controller),
               conditions, out)


def write_runs(specs: list, conditions: dict, out: Path) -> None:
    """Simulate and write ``specs`` (:func:`flightlab.io.simruns.simulate_runs`) with a progress bar,
    then say how many logs were written to ``out`` and which runs crashed."""
    from flightlab.io.simruns import simulate_runs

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
