"""`flightlab calibrate`: the simulator's sensor and vehicle model identified from real PX4 logs."""

from pathlib import Path
from typing import Annotated

import typer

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
) -> None:
    """Identify sensor noise, GPS, baro, thrust, rotational model and wind from PX4 logs; write a campaign."""
    from flightlab.atomic import write_atomic
    from flightlab.calibrate.identify import calibrate_log
    from flightlab.calibrate.write import campaign_text
    from flightlab.campaign.spec import parse_campaign

    check_output(output, inputs=logs)
    results = [calibrate_log(log) for log in logs]
    for r in results:
        typer.echo(f"{r.log}{' (simulated: SITL, not a real flight)' if r.simulated else ''}")
        typer.echo("  segments: " + ("; ".join(s.label().split(" ", 1)[1] for s in r.segments) or "none"))
        for q in r.quantities:
            typer.echo(_row(q))
        for u in r.unsupported:
            typer.echo(f"  not supported: {u.name}: {u.reason}{'; ' + u.key + ' left at its default' if u.key else ''}")
    text = campaign_text(results, output.name.split(".")[0])
    import tomllib

    parse_campaign(tomllib.loads(text), str(output))
    write_atomic(output, lambda p: p.write_text(text, encoding="utf-8"))
    typer.echo(f"wrote {output}")
