"""`flightlab power`: flights needed to detect an effect, from the observed variances of a study
or of a folder of logs, checked against a Monte Carlo of resampled campaigns."""

from pathlib import Path
from typing import Annotated, Optional

import typer

from flightlab.cli.app import app, echo_whole, number, user_errors

DEFAULT_EFFECTS = (5.0, 8.2, 15.0)
"""Effects [%] when none is given: 5 %, the paper's -8.2 % in x (as a magnitude) and 15 %."""


@app.command()
@user_errors
def power(
    source: Annotated[str, typer.Argument(metavar="SOURCE", help="A study folder (flightlab study -o DIR) "
                                                                "or logs of two groups (as for analyse).")],
    effect: Annotated[Optional[list[float]], typer.Option(
        callback=number(0.0, 900.0, low_open=True),
        help="Effect to detect [%]: 100 |a / b - 1| of the geometric mean; repeat for several "
             "(default: 5, 8.2 and 15).")] = None,
    check: Annotated[bool, typer.Option(
        "--check", help="Check the paired figures against a Monte Carlo of resampled campaigns.")] = False,
    campaigns: Annotated[int, typer.Option(min=1000, help="Campaigns of the Monte Carlo check.")] = 2000,
) -> None:
    """Flights needed for 80 % and 90 % power, and the smallest effect the flights at hand detect."""
    from flightlab.analysis.power import power_check, power_table

    effects = list(effect or DEFAULT_EFFECTS)
    samples, paired, at_hand, what = _samples(source)
    lines = [f"{what}; two-sided tests at 5 %; flights needed for 80 % / 90 % power "
             f"({'pairs' if paired else 'runs per group'}); smallest effect detectable at 80 % with "
             f"{at_hand} {'pairs' if paired else 'runs per group'}; equivalence: pairs for the paired TOST "
             "to show ±5 % when there is no difference"]
    header = f"{'metric':<24}{'effect':>8}{'sd pair':>9}{'paired t':>12}{'signed-rank':>13}{'unpaired':>12}" \
             f"{'smallest t / rank / unp. %':>30}{'equivalence':>13}"
    lines.append(header)
    for name, a, b in samples:
        for size in effects:
            row = power_table(name, a, b, size, paired, at_hand)
            cells = [_needed(getattr(row, t)) for t in ("paired_t", "signed_rank", "unpaired")]
            smallest = " / ".join(_pct(getattr(row, t)) for t in ("paired_t", "signed_rank", "unpaired"))
            lines.append(f"{name:<24}{size:>7.1f}%{row.sd_paired:>9.3f}{cells[0]:>12}{cells[1]:>13}{cells[2]:>12}"
                         f"{smallest:>30}{_needed(row.equivalence):>13}")
    if check and paired:
        lines.append(f"Monte Carlo check: {campaigns} campaigns of n pairs resampled from the observed log-ratios; "
                     "n = the pairs needed for 80 % power; tolerance max(3 points, 2.5 MC standard errors)")
        import numpy as np

        for name, a, b in samples:
            for c in power_check(np.log(a / b), effects, campaigns):
                resampled = f"> {2 * c.n}" if c.resampled_n is None else str(c.resampled_n)
                lines.append(f"{name:<24}{c.effect:>7.1f}% {c.test:<22} n = {c.n:<5} "
                             f"analytic {100 * c.analytic:5.1f} % "
                             f"Monte Carlo {100 * c.monte_carlo:5.1f} % (tolerance {100 * c.tolerance:.1f}): "
                             f"{'agree' if c.agrees else 'DISAGREE'}; resampled campaigns need {resampled} pairs")
    echo_whole("\n".join(lines) + "\n")


def _needed(figures) -> str:
    if figures is None:
        return "-"
    return " / ".join("-" if figures[p] is None else str(figures[p]) for p in (0.8, 0.9))


def _pct(figures) -> str:
    return "-" if figures is None or figures["smallest"] is None else f"{figures['smallest']:.1f}"


def _samples(source: str):
    """``(samples, paired, at_hand, description)`` of a study folder or a log SOURCE."""
    folder = Path(source)
    from flightlab.study.run import STUDY_FILE

    if (folder / STUDY_FILE).is_file():
        from flightlab.study.effects import power_samples
        from flightlab.study.run import read_study_rows
        from flightlab.study.spec import parse_study

        spec = parse_study((folder / STUDY_FILE).read_text(encoding="utf-8"), str(folder / STUDY_FILE))
        rows = read_study_rows(folder, spec)
        (a, _), (b, _) = spec.controllers
        return (power_samples(rows, spec), True, spec.runs,
                f"study {spec.name}: {a} vs {b}, within-cell variances pooled over {len(rows) // 2} pairs")
    return _log_samples(source)


def _log_samples(source: str):
    from flightlab.analysis.analyse import analyse
    from flightlab.analysis.findings import run_samples
    from flightlab.errors import ConfigError
    from flightlab.registry import ordered

    runs = analyse(source).runs
    groups = ordered(runs["group"].unique()) if not runs.empty else []
    if len(groups) != 2:
        raise ConfigError(source, f"power compares two groups of runs, found {len(groups)}")
    samples, paired, reason = run_samples(runs, groups)
    at_hand = min(int((runs.group == g).sum()) for g in groups)
    return samples, paired, at_hand, f"{source}: {groups[0]} vs {groups[1]}, {reason}"
