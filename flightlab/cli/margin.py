"""`flightlab margin`: the delay margin of a gain set by bisection on the added loop delay."""

from typing import Annotated, Optional

import typer

from flightlab.cli.app import app, echo_json, user_errors
from flightlab.registry import SIMULATED, names_text


@app.command()
@user_errors
def margin(
    controller: Annotated[str, typer.Option("--controller", "-c", help=f"{names_text(names=SIMULATED)}.")],
    gains: Annotated[Optional[str], typer.Option(help="Gain set: preset or TOML (default: the controller's).")] = None,
    campaign: Annotated[str, typer.Option(help="Campaign name or TOML file.")] = "paper-outdoor",
    mission: Annotated[str, typer.Option(help="paper or paper-smooth.")] = "paper-smooth",
    seeds: Annotated[int, typer.Option(min=1, help="Seeds 0 .. N-1; the margin is the smallest over them.")] = 5,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
) -> None:
    """Delay margin by bisection on [0, 200] ms (crash, or body-rate power in 1-10 Hz above 4x its
    value without the delay, counts as unstable; docs/tuning.md)."""
    from flightlab.registry import simulated
    from flightlab.tune.delay_margin import delay_margin, margin_of

    spec = simulated(controller)
    margins = delay_margin(controller, gains or spec.default_gains, range(seeds), campaign=campaign, mission=mission)
    if as_json:
        echo_json({"controller": controller, "gains": gains or spec.default_gains, "margin_s": margin_of(margins),
                   "seeds": [vars(m) for m in margins]})
        return
    for m in margins:
        typer.echo(f"seed {m.seed}: {1000 * m.margin:.0f} ms ({m.flights} delayed flights; body-rate power "
                   f"without delay {m.reference_power:.4g} rad^2/s^2)" if m.flies_without_delay else
                   f"seed {m.seed}: 0 ms (crashed without added delay)")
    typer.echo(f"delay margin of {controller} ({gains or spec.default_gains}): {1000 * margin_of(margins):.0f} ms "
               f"(smallest over {seeds} seeds)")
