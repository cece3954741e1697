"""`flightlab study`: fly every cell of a study with paired seeds, resumable, and say where the
controllers differ."""

from pathlib import Path
from typing import Annotated

import typer

from flightlab.cli.app import app, check_output, echo_whole, progress_bar, user_errors
from flightlab.cli.batch_options import EngineName, EngineOption, JobsOption, SchedulerOption


@app.command()
@user_errors
def study(
    study_file: Annotated[str, typer.Argument(metavar="STUDY", help="A study TOML file, or a shipped study "
                                                                     "(airframes, wind, wind-gps).")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Study folder: its dataset, study file and "
                                                          "provenance; flown pairs found there are kept.")],
    engine: EngineOption = EngineName.local,
    jobs: JobsOption = None,
    scheduler: SchedulerOption = None,
) -> None:
    """Fly a study's cells (both controllers per seed), resumable; print the per-cell findings and crossovers."""
    from flightlab.analysis.task import TaskSettings
    from flightlab.study.plan import plan_cells
    from flightlab.study.spec import load_study

    spec = load_study(study_file)
    plan_cells(spec)
    settings = TaskSettings(engine=getattr(engine, "value", engine), jobs=jobs, scheduler=scheduler)
    check_output(out, folder=True)
    flown = _fly(spec, out, settings)
    echo_whole(study_summary(spec, flown.rows, flown))


def _fly(spec, out: Path, settings):
    """Fly the study with a progress bar of cells and flights on stderr."""
    from flightlab.study.run import fly_study

    with progress_bar(counts=True) as progress:
        tasks, pending = {}, {}

        def planned(cells, waiting):
            pending.update(waiting)
            tasks["cells"] = progress.add_task("cells", total=len(cells),
                                               completed=sum(1 for c in cells if not waiting.get(c.index)))
            tasks["flights"] = progress.add_task("flights", total=2 * sum(waiting.values()))

        def pair_done(cell, flights):
            progress.advance(tasks["flights"], flights)
            pending[cell.index] -= 1
            if pending[cell.index] == 0:
                progress.advance(tasks["cells"])

        return fly_study(spec, out, settings, on_pair=pair_done, on_plan=planned)


def study_summary(spec, rows: list[dict], flown=None) -> str:
    """The study's findings as text: flights, per-cell verdicts of the main metrics, crossovers."""
    from flightlab.study.effects import crossover_text, study_effects

    effects = study_effects(rows, spec)
    lines = []
    if flown is not None:
        lines.append(f"study {spec.name}: {len(effects.crashes)} cells x {spec.runs} pairs; flew {flown.flown} pairs "
                     f"({2 * flown.flown} flights), reused {flown.reused} in {flown.seconds:.1f} s")
    lines.append(effects.holm_family)
    a, b = effects.a, effects.b
    for _, crash in effects.crashes.iterrows():
        values = ", ".join(f"{f.name}={crash['f_' + f.name]:g}" for f in spec.factors)
        lines.append(f"cell {int(crash['cell'])} ({values}): crash share {a} {100 * crash['crash_a']:.0f} %, "
                     f"{b} {100 * crash['crash_b']:.0f} % (McNemar p = {crash['mcnemar_p']:.3g})")
        for _, row in effects.cells[effects.cells.cell == crash["cell"]].iterrows():
            lines.append(f"  {row['finding']}")
    for curve in effects.curves:
        lines.append(crossover_text(curve, a, b))
    return "\n".join(lines) + "\n"
