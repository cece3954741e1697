"""`flightlab tune`: tune a controller's gains on the simulator and write a gain TOML."""

from pathlib import Path
from typing import Annotated, Optional

import typer

from flightlab.cli.app import EXIT_THRESHOLD, app, check_output, progress_bar, user_errors
from flightlab.estimator import ONBOARD_NAMES
from flightlab.registry import SIMULATED, names_text


@app.command()
@user_errors
def tune(
    controller: Annotated[str, typer.Argument(help=f"{names_text(names=SIMULATED)}.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Gain TOML to write.")],
    gains: Annotated[Optional[str], typer.Option(help="Starting gain set (default: the controller's).")] = None,
    campaign: Annotated[str, typer.Option(help="Campaign name or TOML file; 'none' for explicit conditions.")] = "paper-outdoor",
    estimator: Annotated[Optional[str], typer.Option(
        help=f"{', '.join(ONBOARD_NAMES)}, ideal or raw (default: simulate's).")] = None,
    mission: Annotated[str, typer.Option(help="paper or paper-smooth.")] = "paper-smooth",
    protocol: Annotated[str, typer.Option(
        help="v3: estimated-state IAE, motor-command power in 10-50 Hz, the five disturbance scenarios, a delay "
             "margin >= 60 ms by bisection, each restart's best judged on 20 seeds; v2: true-state IAE, total "
             "variation, the campaign alone, the 40 ms IAE-ratio check (the shipped fair presets). The options "
             "below replace its values.")] = "v3",
    runs: Annotated[Optional[int], typer.Option(
        min=1, help="Runs per evaluation (seeds first-seed, first-seed + 1, ...). Default 5.")] = None,
    first_seed: Annotated[Optional[int], typer.Option(
        help="Seed of run 0 (keep clear of the reported seeds 0-9). Default 1000.")] = None,
    weight: Annotated[Optional[float], typer.Option(
        min=0.0, help="Weight on chattering [IAE per unit of the protocol's measure]. Default: v3 1000 per %^2, "
                      "v2 3 per %/s.")] = None,
    max_saturation: Annotated[Optional[float], typer.Option(
        min=0.0, max=1.0, help="Bound of the motor saturation share. Default 0.05.")] = None,
    min_damping: Annotated[Optional[float], typer.Option(
        min=0.0, max=1.0, help="Smallest damping ratio of a linearised hover pole. Default 0.3.")] = None,
    delay: Annotated[Optional[float], typer.Option(
        min=0.0, help="Added loop delay of the search's stability check [s] (0: no delay check, and no margin "
                      "constraint). Default: v3 0.06, v2 0.04.")] = None,
    max_box: Annotated[Optional[float], typer.Option(
        min=10.0, help="Widest search box, as a factor of the start: a gain that ends within 2 % of a bound widens "
                      "that side by x10 up to it (10: the box never widens). Default 100.")] = None,
    evals_per_parameter: Annotated[int, typer.Option(min=1, help="Evaluations per free parameter and restart.")] = 60,
    restarts: Annotated[int, typer.Option(min=1, help="Independent CMA-ES restarts whose best objectives must agree within 2 %.")] = 3,
    max_restarts: Annotated[int, typer.Option(min=1, help="Most restarts: more run until the best --restarts agree.")] = 6,
    seed: Annotated[int, typer.Option(min=1, help="CMA-ES seed of the first restart.")] = 1,
    jobs: Annotated[Optional[int], typer.Option(min=1, help="Worker processes (default: CPUs).")] = None,
    integral: Annotated[Optional[str], typer.Option(
        help="on: switch the set's integral action on and tune its integral gains alone, every other gain "
             "held (one left at 0 starts at 0.5 1/s); off: the set must have it off. Default: the set's own.")] = None,
) -> None:
    """Tune gains by CMA-ES on a campaign's runs: tracking IAE plus weighted chattering, under constraints."""
    from dataclasses import replace

    from flightlab.control.controllers import Controller
    from flightlab.control.gains import integral_as_asked
    from flightlab.control.linear import describe_poles, hover_poles
    from flightlab.errors import ConfigError
    from flightlab.tune.objective import CHATTERING, PROTOCOLS
    from flightlab.tune.output import margin_text, write_tuned
    from flightlab.tune.search import tune as run_tune
    from flightlab.tune.space import free_parameters, integral_start

    start = Controller.for_name(controller, gains).gains
    start = integral_as_asked(integral_start(start) if integral == "on" else start, integral)
    check_output(out, inputs=[gains] if gains else [], suffixes=(".toml",))
    if protocol not in PROTOCOLS:
        raise ConfigError(None, f"unknown protocol {protocol!r} (use {', '.join(PROTOCOLS)})")
    given = {"runs": runs, "first_seed": first_seed, "weight": weight, "max_saturation": max_saturation,
             "min_damping": min_damping, "delay": delay, "max_box": max_box}
    if delay == 0.0:   # no delay check at all: nor the margin constraint after the search
        given["min_margin"] = 0.0
    objective = replace(PROTOCOLS[protocol], campaign=None if campaign == "none" else campaign, estimator=estimator,
                        mission=mission, **{k: v for k, v in given.items() if v is not None})
    total = evals_per_parameter * len(free_parameters(start)) * restarts
    with progress_bar() as progress:
        task = progress.add_task(f"tuning {controller}", total=total)
        result = run_tune(start, objective, evals_per_parameter, restarts, seed, jobs, max_restarts=max_restarts,
                          progress=lambda done, planned, best: progress.update(
                              task, completed=done, total=planned, description=f"tuning {controller} (best {best:.1f})"),
                          stage=lambda text: progress.update(task, description=text))
    path = write_tuned(out, result, objective, start, seed)
    ev = result.evaluation
    typer.echo(f"wrote {path}: objective {ev.value:.2f} (IAE x {ev.iae[0]:.1f}, y {ev.iae[1]:.1f}, "
               f"z {ev.iae[2]:.1f}; chattering {ev.chattering:.4g} {CHATTERING[objective.chattering]}; "
               f"saturation {ev.saturation:.4f})")
    for restart, hit in result.widened:
        typer.echo(f"restart {restart + 1}: {free_parameters(start)[hit.index].name} at a bound, box widened", err=True)
    if result.margins:
        typer.echo("delay margins: " + ", ".join(margin_text(m) for m in result.margins), err=True)
    verdict = "agree" if result.restarts_agree else "do not agree"
    typer.echo("restarts: " + ", ".join(f"{v:.2f}" for v in result.restart_values)
               + f"; the {result.agreeing} best spread {100 * result.spread:.2f} % ({verdict} within 2 %)", err=True)
    poles = hover_poles(result.gains)
    typer.echo(f"hover poles: x {describe_poles(poles['x'])}; z {describe_poles(poles['z'])}", err=True)
    if not ev.feasible:  # written for inspection (its header says feasible False), but not a success
        typer.echo(f"no feasible gain set found: {ev.reason}", err=True)
        raise typer.Exit(EXIT_THRESHOLD)
