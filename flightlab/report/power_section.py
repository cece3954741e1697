"""The power section of the comparison and fleet reports: from the runs' own variances, the
flights needed to detect the paper's difference, and the smallest difference the runs detect."""
from __future__ import annotations

from html import escape

import pandas as pd

from flightlab.analysis.findings import run_samples
from flightlab.analysis.power import POWERS, power_table
from flightlab.registry import ordered

EFFECT = 8.2
"""The difference to detect [%]: the paper's in x, as a magnitude."""


def power_html(runs: pd.DataFrame) -> str:
    """The section (empty unless exactly two groups of at least 3 runs each have IAE columns)."""
    groups = ordered(runs["group"].unique()) if not runs.empty and "group" in runs else []
    if len(groups) != 2:
        return ""
    samples, paired, reason = run_samples(runs, groups)
    if not samples:
        return ""
    at_hand = min(int((runs.group == g).sum()) for g in groups)

    def needed(figures) -> str:
        return "–" if figures is None else " / ".join("–" if figures[p] is None else str(figures[p]) for p in POWERS)

    def smallest(figures) -> str:
        return "–" if figures is None or figures["smallest"] is None else f"{figures['smallest']:.1f}"

    rows = []
    for name, a, b in samples:
        row = power_table(name, a, b, EFFECT, paired, at_hand)
        rows.append(f"<tr><td class='name'>{escape(name)}</td><td>{needed(row.paired_t)}</td>"
                    f"<td>{needed(row.signed_rank)}</td><td>{needed(row.unpaired)}</td>"
                    f"<td>{smallest(row.paired_t)}</td><td>{smallest(row.unpaired)}</td>"
                    f"<td>{needed(row.equivalence)}</td></tr>")
    return (f"<h2>Power</h2><p class='note'>Flights needed to detect a {EFFECT} % difference of the geometric "
            f"mean IAE ({escape(' / '.join(groups))} - 1) with 80 % / 90 % power, two-sided tests at 5 %, from "
            f"these runs' variances ({escape(reason)}); the smallest difference the {at_hand} runs per group "
            "detect with 80 % power; and the pairs the paired TOST needs to show equivalence within ±5 % when "
            "there is no difference (docs/statistics.md, Power).</p><table id='power'><tr><th class='name'>"
            "metric</th><th>paired t</th><th>signed-rank</th><th>unpaired (per group)</th><th>smallest, paired "
            "[%]</th><th>smallest, unpaired [%]</th><th>equivalence</th></tr>" + "".join(rows) + "</table>")
