"""`flightlab calibrate`: the simulator's sensor and vehicle model identified from real PX4 logs."""

from pathlib import Path
from typing import Annotated, Optional

import typer

from flightlab.calibrate import BASE, SECTIONS
from flightlab.cli.app import app, check_output, user_errors


def _row(q) -> str:
    bound = {"<=": " (upper bound)", ">=": " (lower bound)"}.get(q.bound, "")
    return (f"  {q.name}: {q.value:.4g} {q.unit} [{q.ci[0]:.3g}, {q.ci[1]:.3g}]{bound}"
            f"{' -> ' + q.key if q.key else ''}\n      {q.source}")


@app.command()
@user_errors
def calibrate(
    logs: Annotated[list[Path], typer.Argument(help="PX4 ULog files.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Campaign TOML to write (simulate --campaign).")],
    validate: Annotated[Optional[Path], typer.Option(
        help="A log to validate on: left out of the calibration, its setpoints flown by px4 with its own "
             "parameters on the calibrated vehicle, real and simulated statistics side by side.")] = None,
    report: Annotated[Optional[Path], typer.Option(
        help="With --validate: also write the validation as an HTML page (the table and the two flights' "
             "series and spectra).")] = None,
    static: Annotated[bool, typer.Option("--static", help="The page without scripts (inline SVG figures).")] = False,
    only: Annotated[Optional[list[str]], typer.Option(
        "--only", help=f"A section to calibrate ({', '.join(SECTIONS)}; repeat for several): the others keep "
                       f"the {BASE} values whole, e.g. --only imu --only baro --only gps for the calibrated "
                       "sensors on the paper's vehicle. Default: every section.")] = None,
) -> None:
    """Identify sensor noise, GPS, baro, thrust, rotational model and wind from PX4 logs; write a campaign."""
    from flightlab.atomic import write_atomic
    from flightlab.calibrate.identify import calibrate_log
    from flightlab.calibrate.write import campaign_text
    from flightlab.campaign.spec import parse_campaign
    from flightlab.errors import ConfigError, FlightlabError, MissingDataError

    if report is not None and validate is None:
        raise ConfigError(None, "--report writes the validation page: it needs --validate LOG")
    if static and report is None:
        raise ConfigError(None, "--static makes the validation page script-free: it needs --report PAGE.html")
    unknown = sorted(set(only or ()) - set(SECTIONS))
    if unknown:
        raise ConfigError(None, f"--only {unknown[0]}: not a calibrated section (one of {', '.join(SECTIONS)})")
    sections = tuple(s for s in SECTIONS if s in only) if only else SECTIONS
    check_output(output, inputs=logs + ([validate] if validate else []))
    if report is not None:
        check_output(report, inputs=logs, suffixes=(".html",))
    used = [log for log in logs if validate is None or log.resolve() != validate.resolve()]
    if validate is not None and not used:
        raise ConfigError(validate, "--validate needs at least one other log to calibrate from (leave one out)")
    results, skipped = [], []
    for log in used:
        try:
            results.append(calibrate_log(log))
        except FlightlabError as exc:
            skipped.append(str(exc))
    for line in skipped:
        typer.echo(f"skipped {line}")
    if not results:
        raise MissingDataError(None, f"no log could be calibrated from ({skipped[0]})")
    for r in results:
        typer.echo(f"{r.log}{' (simulated: SITL, not a real flight)' if r.simulated else ''}")
        typer.echo("  segments: " + ("; ".join(s.label().split(" ", 1)[1] for s in r.segments) or "none"))
        for q in r.quantities:
            typer.echo(_row(q))
        for u in r.unsupported:
            typer.echo(f"  not supported: {u.name}: {u.reason}{'; ' + u.key + ' left at its default' if u.key else ''}")
    text = campaign_text(results, output.name.split(".")[0], sections)
    import tomllib

    parse_campaign(tomllib.loads(text), str(output))
    write_atomic(output, lambda p: p.write_text(text, encoding="utf-8"))
    typer.echo(f"wrote {output}")
    if validate is not None:
        _validate(validate, output, results, report, not static)


def _validate(log: Path, campaign: Path, results: list, report: Path | None, interactive: bool) -> None:
    """Validate on ``log`` against ``campaign`` (calibrated from ``results``, a list of
    :class:`~flightlab.calibrate.identify.LogCalibration`), print the table, write the page."""
    from flightlab.calibrate.validate import validate

    result = validate(log, campaign)
    stats = result.statistics
    typer.echo(f"validation on {log} (calibrated from {', '.join(Path(r.log).name for r in results)}; simulated: "
               f"px4 with the log's parameters flying its {result.flown}, {result.sim_path})")
    if result.crashed_at is not None:
        typer.echo(f"  the simulated flight crashed at t = {result.crashed_at:.2f} s: its statistics cover that part")
    typer.echo(f"  {'statistic':44s} {'real':>11s} {'sim':>11s} {'sim/real':>9s}")
    for s in stats:
        real = f"{s.real:.4g}" if s.real is not None else "-"
        sim = f"{s.sim:.4g}" if s.sim is not None else "-"
        ratio = f"{s.ratio:.2f}" if s.ratio is not None else "-"
        typer.echo(f"  {s.name + ' [' + s.unit + ']':44s} {real:>11s} {sim:>11s} {ratio:>9s}")
    if report is not None:
        from flightlab.report.validation_page import write_validation_page

        fits = [fit for r in results for fit in r.fits]
        typer.echo(f"wrote {write_validation_page(result, report, interactive, fits)}")
