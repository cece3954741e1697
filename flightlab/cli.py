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
    mapping: Annotated[Optional[Path], typer.Option(help="MCAP channel mapping (TOML).")] = None,
) -> None:
    """Summarise logs: vehicle, firmware, duration, streams, modes, setpoints, warnings."""
    from flightlab.io import load
    from flightlab.summary import summary_dict, summary_text

    results, failed = [], False
    for path in logs:
        try:
            flight = load(path, mapping)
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
    mapping: Annotated[Optional[Path], typer.Option(help="MCAP channel mapping (TOML).")] = None,
) -> None:
    """Write the aligned table (uniform time grid, paper frame, SI units)."""
    from flightlab.atomic import write_table
    from flightlab.io import load

    table = load(log, mapping).table(rate)
    target = output or log.with_name(log.name.split(".")[0] + f".{to.value}")
    write_table(table, target, to.value)
    typer.echo(f"wrote {target} ({len(table)} rows, {len(table.columns)} columns)")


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
    fmt: Annotated[LogFormat, typer.Option("--format", help="ulog (.ulg.gz) or mcap (ROS 2, px4_msgs).")] = "ulog",
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder.")] = Path("sample_logs"),
) -> None:
    """Simulate the paper's mission and write PX4-style ULogs (defaults: the sample_logs/ conditions)."""
    from rich.progress import Progress

    from flightlab.mission import get_mission
    from flightlab.sim.batch import plan_runs, simulate_runs

    get_mission(mission)
    suffix = ".mcap" if LogFormat(fmt) is LogFormat.mcap else ".ulg.gz"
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
        from flightlab.report.figures import replay_pwm_figure

        fig = replay_pwm_figure(result, title=log.name)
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


class OutputFormat(str, Enum):
    text = "text"
    json = "json"
    csv = "csv"
    markdown = "markdown"


@app.command()
@user_errors
def analyse(
    folder: Annotated[Path, typer.Argument(help="Folder of logs (searched recursively).")] = Path("sample_logs"),
    manifest: Annotated[Optional[Path], typer.Option(help="CSV (file,label) or TOML [labels] file.")] = None,
    window: Annotated[str, typer.Option(help="whole, reference or START:END [s].")] = "reference",
    fmt: Annotated[OutputFormat, typer.Option("--format", help="Output format.")] = OutputFormat.text,
    fail_if: Annotated[Optional[list[str]], typer.Option(
        "--fail-if", help='Exit 1 if any group breaks a threshold, e.g. "iae_x > 1500".')] = None,
    cache: Annotated[bool, typer.Option(help="Use the parse cache ($FLIGHTLAB_CACHE or ~/.cache/flightlab).")] = True,
    jobs: Annotated[Optional[int], typer.Option(min=1, help="Worker processes (default: CPUs).")] = None,
) -> None:
    """Metrics per run, Table 2 per controller (with the published values) and the statistical tests."""
    from rich.progress import Progress

    from flightlab.analysis.compare import analyse as run_analyse
    from flightlab.analysis.compare import table2_text
    from flightlab.analysis.metrics import Window
    from flightlab.analysis.thresholds import check_thresholds
    from flightlab.io import find_logs
    from flightlab.io.cache import default_cache_dir

    total = len(find_logs(folder)) if folder.is_dir() else 0
    with Progress(transient=True) as progress:
        task = progress.add_task("analysing", total=total)
        result = run_analyse(folder, manifest, Window.parse(window), lambda _: progress.advance(task),
                             cache_dir=default_cache_dir() if cache else None, jobs=jobs)
    runs = result.runs
    if fmt is OutputFormat.json:
        typer.echo(json.dumps({"window": result.window.describe(), "runs": runs.to_dict(orient="records"),
                               "table2": result.table2.reset_index().to_dict(orient="records"),
                               "tests": result.tests.reset_index().to_dict(orient="records"),
                               "skipped": [{"file": f, "reason": r} for f, r in result.skipped]},
                              indent=2, default=float))
    elif fmt is OutputFormat.csv:
        typer.echo(runs.to_csv(index=False, float_format="%.6g"), nl=False)
    else:
        columns = ["file", "group"] + [f"iae_paper_{a}" for a in ("x", "y", "z")]
        if not runs.empty:
            shown = runs[columns].rename(columns=lambda c: c.replace("iae_paper_", "IAE "))
            typer.echo(shown.to_markdown(index=False, floatfmt=".1f") if fmt is OutputFormat.markdown
                       else shown.to_string(index=False, float_format=lambda v: f"{v:.1f}"))
            typer.echo("")
            typer.echo(table2_text(result))
        else:
            typer.echo("no log could be analysed")
        for name, reason in result.skipped:
            typer.echo(f"skipped {name}: {reason}")
    failures = check_thresholds(result.table2, fail_if or [])
    for line in failures:
        typer.echo(f"threshold broken: {line}", err=True)
    if failures:
        raise typer.Exit(1)


@app.command()
@user_errors
def report(
    folder: Annotated[Path, typer.Argument(help="Folder of logs (searched recursively).")] = Path("sample_logs"),
    output: Annotated[Optional[Path], typer.Option("-o", "--output", help="HTML file.")] = None,
    manifest: Annotated[Optional[Path], typer.Option(help="CSV (file,label) or TOML [labels] file.")] = None,
    window: Annotated[str, typer.Option(help="whole, reference or START:END [s].")] = "reference",
    cache: Annotated[bool, typer.Option(help="Use the parse cache.")] = True,
    jobs: Annotated[Optional[int], typer.Option(min=1, help="Worker processes (default: CPUs).")] = None,
) -> None:
    """The comparison report: the paper's figures 2-13 and Table 2, and more, as one HTML file."""
    from rich.progress import Progress

    from flightlab.analysis.metrics import Window
    from flightlab.io.cache import default_cache_dir
    from flightlab.report.build import build_report

    with Progress(transient=True) as progress:
        task = progress.add_task("report", total=None)

        def advance(stage, done, total):
            progress.update(task, description=stage, completed=done, total=total)

        path = build_report(folder, output, manifest, Window.parse(window),
                            default_cache_dir() if cache else None, jobs, advance,
                            command_line="flightlab " + " ".join(sys.argv[1:]))
    typer.echo(f"wrote {path}")


def run() -> None:
    """Console-script entry point."""
    try:
        app()
    except KeyboardInterrupt:
        sys.exit(130)
