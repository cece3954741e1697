"""The disturbance scenarios and the airframe campaign: Table 2 and findings per scenario, and
airframe as a blocking factor, for bs-smc and pd.

Run:  python bench/bench_scenarios.py [--runs 10] [--airframe-runs 20] [--only NAME ...]
Prints, per campaign (the baseline paper-outdoor first, then each scenario): the crashed runs,
Table 2 with its tests and findings (estimated and true state), and each group's IAE against
the baseline's in the same run; then the paper-outdoor-airframes campaign (run seed s on airframe
s mod 5): the primary test per axis (paired t on the airframe-mean differences, df = K - 1), the
pooled test of these airframes only and the airframe x controller SD of the effect. Minutes.
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from flightlab.analysis.analyse import analyse, table2_text
from flightlab.io.simruns import plan_runs, simulate_runs
from flightlab.paper import TABLE_AXES

CONTROLLERS = ["bs-smc", "pd"]
BASELINE = "paper-outdoor"
SCENARIOS = ["payload-step", "motor-loss", "strong-gust", "crosswind", "delay-60ms"]
AIRFRAMES = "paper-outdoor-airframes"
CONDITIONS = {"mission": "paper-smooth", "model": "full"}


def fly(campaign: str, runs: int, out: Path) -> list[str]:
    """Simulate ``runs`` paired runs per controller of ``campaign`` into ``out``; the crashes."""
    crashes = []

    def done(spec, crashed_at):
        if crashed_at is not None:
            crashes.append(f"{spec.path.name} at {crashed_at:.2f} s")

    specs = plan_runs(CONTROLLERS, runs, 0, campaign, out, ".ulg")
    list(simulate_runs(specs, done, jobs=2, campaign=campaign, **CONDITIONS))
    return sorted(crashes)


def campaign_table(campaign: str, runs: int, root: Path, baseline=None):
    """Fly and analyse one campaign; print its Table 2 and findings (and ratios to ``baseline``)."""
    folder = root / campaign
    folder.mkdir()
    start = time.perf_counter()
    crashes = fly(campaign, runs, folder)
    result = analyse(folder, jobs=2)
    print(f"\n=== {campaign}: {runs} runs per controller, flown and analysed in {time.perf_counter() - start:.0f} s")
    print(f"crashed: {len(crashes)} of {runs * len(CONTROLLERS)}" + (f" ({'; '.join(crashes)})" if crashes else ""))
    for name, reason in result.skipped:
        print(f"skipped {name}: {reason}")
    if len(crashes) == runs * len(CONTROLLERS):
        print("every run crashed: no Table 2 (a crashed log's IAE covers only the span before the crash)")
        return None
    if crashes:
        print("(a crashed log's IAE covers only the span before the crash)")
    print(table2_text(result))
    if baseline is not None:
        print(f"IAE against {BASELINE} (ratio of the mean IAE, estimated / true state):")
        for group in result.table2.index:
            cells = []
            for axis in TABLE_AXES:
                ratios = [result.table2.loc[group, f"{p}iae_{axis}"] / baseline.table2.loc[group, f"{p}iae_{axis}"]
                          for p in ("", "true_")]
                cells.append(f"{axis} {ratios[0]:5.2f} / {ratios[1]:5.2f}")
            print(f"  {group:<8} " + "   ".join(cells))
    return result


def airframe_study(runs: int, root: Path) -> None:
    """Fly the airframe campaign; print the blocked comparison per axis and state."""
    result = campaign_table(AIRFRAMES, runs, root)
    print("\nAirframe as a blocking factor (primary: paired t on airframe means):")
    for finding in result.findings:
        if finding["kind"] == "airframe":
            print(f"- {finding['text']}")
            print("  per airframe bs-smc / pd - 1 [%]: "
                  + ", ".join(f"{v:+.1f}" for v in finding["per_airframe_percent"]))


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--runs", type=int, default=10, help="runs per controller and scenario")
    parser.add_argument("--airframe-runs", type=int, default=20, help="runs per controller on the 5 airframes")
    parser.add_argument("--only", nargs="*", default=None, help="scenarios to fly (default: all, then airframes)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        baseline = campaign_table(BASELINE, args.runs, root)
        for scenario in args.only if args.only is not None else SCENARIOS:
            if scenario != AIRFRAMES:
                campaign_table(scenario, args.runs, root, baseline)
        if args.only is None or AIRFRAMES in args.only:
            airframe_study(args.airframe_runs, root)


if __name__ == "__main__":
    main()
