"""Compare groups of runs pair by pair: which tests apply (paired or not), the tests per pair,
axis and state with Holm's correction over all of them (the family: group pairs x axes x
states), repeatability, and findings worded from those numbers only.

A finding names a lower group only when the Holm-adjusted mean test rejects equality; it says
"no difference" only when the equivalence test (TOST within
:data:`~flightlab.analysis.stats.EQUIVALENCE_MARGIN`) passes; otherwise it is "inconclusive".
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from itertools import combinations

import numpy as np
import pandas as pd

from flightlab.analysis.run import PAIR_KEYS
from flightlab.analysis.stats import (ALPHA, EQUIVALENCE_MARGIN, GroupComparison, compare_paired,
                                      compare_unpaired, holm, sigma_ratio)
from flightlab.paper import PAPER_CLAIM, PUBLISHED, STATES, TABLE_AXES
from flightlab.registry import NAMES, controller, names_text, ordered


@dataclass
class Comparison:
    """Everything :func:`compare_groups` finds.

    Attributes
    ----------
    tests : DataFrame
        One row per group pair, axis and state (index ``axis``): the tests, Holm p-values, effect
        sizes; ``holm_family`` says what the correction ran over.
    repeatability : DataFrame
        One row per group pair, axis and state: sigma of each group, their ratio and its bootstrap CI.
    findings : list of dict
        One per row of both tables, each with a ``text`` sentence.
    holm_family : str
        The family Holm's correction ran over (empty without tests).
    """

    tests: pd.DataFrame = field(default_factory=pd.DataFrame)
    repeatability: pd.DataFrame = field(default_factory=pd.DataFrame)
    findings: list[dict] = field(default_factory=list)
    holm_family: str = ""


def pairing(a: pd.DataFrame, b: pd.DataFrame) -> tuple[bool, str]:
    """Whether runs of two groups are paired, and why (or why not)."""
    if "pair_id" not in a or "pair_id" not in b:
        return False, "unpaired: the logs carry no pair id"
    both = pd.concat([a, b])
    if both["pair_id"].isna().any():
        return False, f"unpaired: not every log carries a pair id ({' or '.join(PAIR_KEYS)})"
    keys = set(both["pair_key"])
    if len(keys) > 1:
        return False, f"unpaired: the logs identify their pair by different keys ({', '.join(sorted(keys))})"
    if a["pair_id"].duplicated().any() or b["pair_id"].duplicated().any():
        return False, "unpaired: a pair id occurs twice within one group"
    if set(a["pair_id"]) != set(b["pair_id"]):
        return False, "unpaired: the pair ids of the two groups do not match one to one"
    key = keys.pop()
    if "conditions" in both and both["conditions"].notna().all():
        ca, cb = (f.set_index("pair_id")["conditions"].map(_canonical) for f in (a, b))
        if not ca.sort_index().equals(cb.sort_index()):
            return False, "unpaired: the recorded conditions differ within a pair"
        return True, f"paired: run i of both groups has the same {key} and the same recorded conditions"
    return True, f"paired: run i of both groups has the same {key} (same drawn conditions and noise)"


def _canonical(conditions: str) -> str:
    try:
        return json.dumps(json.loads(conditions), sort_keys=True)
    except (TypeError, ValueError):
        return str(conditions)


def compare_groups(runs: pd.DataFrame) -> Comparison:
    """Tests, repeatability and findings between every pair of two or more groups, in display
    order (fewer than two groups: an empty Comparison)."""
    if runs.empty or runs["group"].nunique() < 2:
        return Comparison()
    pairs = list(combinations(ordered(runs["group"].unique()), 2))
    tests, repeat = [], []
    for ga, gb in pairs:
        a, b = runs[runs.group == ga], runs[runs.group == gb]
        paired, reason = pairing(a, b)
        if paired:
            a, b = a.sort_values("pair_id"), b.sort_values("pair_id")
        for state, prefix in STATES.items():
            for axis in TABLE_AXES:
                column = f"{prefix}iae_paper_{axis}"
                if column not in runs or len(a) < 2 or len(b) < 2:
                    continue
                xa, xb = a[column].to_numpy(float), b[column].to_numpy(float)
                if not (np.isfinite(xa).all() and np.isfinite(xb).all()):
                    continue
                result = (compare_paired if paired else compare_unpaired)(xa, xb)
                tests.append(_test_row(axis, state, ga, gb, reason, result, xa, xb))
                spread = f"{prefix}mean_abs_{axis}"
                repeat.append(_repeat_row(axis, state, ga, gb, paired, a[spread].to_numpy(float),
                                          b[spread].to_numpy(float)))
    if not tests:
        return Comparison()
    table = pd.DataFrame(tests)
    table["p_holm"] = holm(table["p"])
    table["rank_p_holm"] = holm(table["rank_p"])
    family = holm_family(table)
    table["holm_family"] = family
    iae_findings = [_iae_finding(row) for _, row in table.iterrows()]
    for column in ("verdict", "lower", "paper_claim", "finding"):
        table[column] = [f[column if column != "finding" else "text"] for f in iae_findings]
    spread = pd.DataFrame(repeat)
    sigma_findings = [_sigma_finding(row) for _, row in spread.iterrows()]
    for column in ("verdict", "lower", "paper_claim", "finding"):
        spread[column] = [f[column if column != "finding" else "text"] for f in sigma_findings]
    return Comparison(table.set_index("axis"), spread.set_index("axis"),
                      iae_findings + sigma_findings + _rate_findings([g for pair in pairs for g in pair]), family)


def _rate_findings(groups: list[str]) -> list[dict]:
    """A finding saying how the compared controllers' loop rates differ, when they do."""
    known = ordered({g for g in groups if g in NAMES})
    by_rates: dict[str, list[str]] = {}
    for name in known:
        by_rates.setdefault(controller(name).loop_rates, []).append(name)
    if len(by_rates) < 2:
        return []
    parts = "; ".join(f"{names_text(' and ', tuple(names))}: {rates}" for rates, names in by_rates.items())
    fastest = [n for n in known if controller(n).loop_rates != controller(known[0]).loop_rates]
    text = (f"Loop rates differ: {parts}. A difference in favour of {names_text(' or ', tuple(fastest))} may come "
            f"in part from its faster inner loop, not only from its control law.")
    return [{"kind": "loop rates", "groups": known, "verdict": "rates differ", "lower": None, "higher": None,
             "paper_claim": None, "text": text}]


def holm_family(tests: pd.DataFrame) -> str:
    """What Holm's correction runs over: the number of tests as group pairs x axes x states."""
    pairs, axes, states = (tests[c].nunique() for c in ("groups", "axis", "state"))
    return (f"Holm's correction over {len(tests)} tests per test kind: {pairs} group pair{'s' if pairs > 1 else ''} "
            f"x {axes} ax{'es' if axes > 1 else 'is'} x {states} state{'s' if states > 1 else ''}")


def _test_row(axis, state, ga, gb, reason, r: GroupComparison, xa, xb) -> dict:
    return {"axis": axis, "state": state, "metric": f"IAE {axis}", "groups": f"{ga} vs {gb}",
            "group_a": ga, "group_b": gb, "n_a": len(xa), "n_b": len(xb), "paired": r.paired,
            "pairing": reason, "test": r.test, "p": r.p, "rank_test": r.rank_test, "rank_p": r.rank_p,
            "welch_p": r.welch_p, "mannwhitney_p": r.mannwhitney_p, "mean_a": float(np.mean(xa)),
            "mean_b": float(np.mean(xb)), "hl": r.difference.estimate, "hl_low": r.difference.low,
            "hl_high": r.difference.high, "pct": r.percent.estimate, "pct_low": r.percent.low,
            "pct_high": r.percent.high, "tost_p": r.tost_p}


def _repeat_row(axis, state, ga, gb, paired, sa, sb) -> dict:
    ci = sigma_ratio(sa, sb, paired)
    narrow = sigma_ratio(sa, sb, paired, confidence=1.0 - 2.0 * ALPHA)
    return {"axis": axis, "state": state, "group_a": ga, "group_b": gb, "paired": paired,
            "sigma_a": float(np.std(sa, ddof=1)), "sigma_b": float(np.std(sb, ddof=1)),
            "ratio": ci.estimate, "ratio_low": ci.low, "ratio_high": ci.high,
            "ratio90_low": narrow.low, "ratio90_high": narrow.high}


def _claim(lower: str | None, ga: str, gb: str, verdict: str) -> tuple[str | None, str]:
    """(paper_claim, sentence) for a verdict, when the groups are the paper's two controllers."""
    if {ga, gb} != set(PAPER_CLAIM):
        return None, ""
    if verdict == "lower":
        supports = lower == PAPER_CLAIM[0]
        return ("supports" if supports else "contradicts",
                f" This {'supports' if supports else 'contradicts'} the paper's claim that {PAPER_CLAIM[0]} is lower.")
    return "not supported", f" The paper's claim that {PAPER_CLAIM[0]} is lower is not supported here."


def _fmt(v: float, digits: int = 1) -> str:
    return "unbounded" if not np.isfinite(v) else f"{v:.{digits}f}"


def _iae_finding(row: pd.Series) -> dict:
    ga, gb = row["group_a"], row["group_b"]
    where = f"IAE {row['axis']}, {row['state']} state"
    tests = (f"{row['test']} p = {row['p']:.3g} (Holm {row['p_holm']:.3g}), {row['rank_test']} "
             f"p = {row['rank_p']:.3g} (Holm {row['rank_p_holm']:.3g})")
    lower = higher = None
    if row["p_holm"] < ALPHA and row["mean_a"] != row["mean_b"]:
        verdict = "lower"
        a_lower = row["mean_a"] < row["mean_b"]
        lower, higher = (ga, gb) if a_lower else (gb, ga)
        pct = np.array([row["pct"], row["pct_low"], row["pct_high"]])
        if a_lower:   # a/b - 1 < 0: reduction = -(a/b - 1)
            by, lo, hi = -pct[0], -pct[2], -pct[1]
            hl, hl_lo, hl_hi = row["hl"], row["hl_low"], row["hl_high"]
        else:         # b/a - 1 = 1/(1 + pct) - 1: reduction = pct / (1 + pct)
            by, lo, hi = (100.0 * v / (100.0 + v) for v in pct)
            hl, hl_lo, hl_hi = -row["hl"], -row["hl_high"], -row["hl_low"]
        confirm = "" if row["rank_p_holm"] < ALPHA else " (the rank test alone would not show it)"
        text = (f"{where}: {lower} is lower than {higher} by {_fmt(by)} % (95 % CI {_fmt(lo)} to {_fmt(hi)} %); "
                f"Hodges-Lehmann difference {lower} - {higher} = {_fmt(hl)} (95 % CI {_fmt(hl_lo)} to "
                f"{_fmt(hl_hi)}); {tests}{confirm}.")
    elif row["tost_p"] < ALPHA:
        verdict = "no difference"
        text = (f"{where}: no difference between {ga} and {gb}: equivalent within ±{100 * EQUIVALENCE_MARGIN:.0f} % "
                f"(TOST p = {row['tost_p']:.3g}); {ga} vs {gb} {row['pct']:+.1f} % (95 % CI {_fmt(row['pct_low'])} "
                f"to {_fmt(row['pct_high'])} %); {tests}.")
    else:
        verdict = "inconclusive"
        text = (f"{where}: inconclusive: {ga} vs {gb} {row['pct']:+.1f} % (95 % CI {_fmt(row['pct_low'])} to "
                f"{_fmt(row['pct_high'])} %), neither a difference (Holm p = {row['p_holm']:.3g}) nor "
                f"equivalence within ±{100 * EQUIVALENCE_MARGIN:.0f} % (TOST p = {row['tost_p']:.3g}) is shown; "
                f"{tests}.")
    claim, sentence = _claim(lower, ga, gb, verdict)
    published = None
    if claim is not None:
        published = 100.0 * (PUBLISHED[ga][f"iae_{row['axis']}"] / PUBLISHED[gb][f"iae_{row['axis']}"] - 1.0)
        inside = row["pct_low"] <= published <= row["pct_high"]
        sentence += (f" The published difference ({ga} / {gb} - 1 = {published:+.1f} %) lies "
                     f"{'inside' if inside else 'outside'} the 95 % CI.")
    return {"kind": "iae", "axis": row["axis"], "state": row["state"], "groups": [ga, gb],
            "verdict": verdict, "lower": lower, "higher": higher, "paired": bool(row["paired"]),
            "test": row["test"], "p": float(row["p"]), "p_holm": float(row["p_holm"]),
            "rank_test": row["rank_test"], "rank_p": float(row["rank_p"]),
            "rank_p_holm": float(row["rank_p_holm"]), "tost_p": float(row["tost_p"]),
            "percent": float(row["pct"]), "percent_ci": [float(row["pct_low"]), float(row["pct_high"])],
            "hodges_lehmann": float(row["hl"]), "hodges_lehmann_ci": [float(row["hl_low"]), float(row["hl_high"])],
            "published_percent": published, "pairing": row["pairing"], "paper_claim": claim,
            "text": text + sentence}


def _sigma_finding(row: pd.Series) -> dict:
    ga, gb = row["group_a"], row["group_b"]
    where = f"Repeatability {row['axis']}, {row['state']} state"
    over = "pairs" if row["paired"] else "runs"
    ratio = (f"sigma {ga} / sigma {gb} = {_fmt(row['ratio'], 2)} (95 % bootstrap CI over {over} "
             f"{_fmt(row['ratio_low'], 2)} to {_fmt(row['ratio_high'], 2)}; sigma {row['sigma_a']:.3f} vs "
             f"{row['sigma_b']:.3f} m)")
    if {ga, gb} == set(PAPER_CLAIM):
        pub = PUBLISHED[ga][f"sigma_{row['axis']}"] / PUBLISHED[gb][f"sigma_{row['axis']}"]
        ratio += f"; published {pub:.2f}"
    lower = higher = None
    if row["ratio_high"] < 1.0 or row["ratio_low"] > 1.0:
        verdict = "lower"
        lower, higher = (ga, gb) if row["ratio_high"] < 1.0 else (gb, ga)
        text = f"{where}: {lower} varies less from run to run than {higher}: {ratio}."
    elif 1.0 / (1.0 + EQUIVALENCE_MARGIN) < row["ratio90_low"] and row["ratio90_high"] < 1.0 + EQUIVALENCE_MARGIN:
        verdict = "no difference"
        text = (f"{where}: no difference: the 90 % CI lies within ±{100 * EQUIVALENCE_MARGIN:.0f} %; {ratio}.")
    else:
        verdict = "inconclusive"
        text = f"{where}: inconclusive: {ratio}."
    claim, sentence = _claim(lower, ga, gb, verdict)
    sentence = sentence.replace("is lower", "has the lower sigma")
    return {"kind": "repeatability", "axis": row["axis"], "state": row["state"], "groups": [ga, gb],
            "verdict": verdict, "lower": lower, "higher": higher, "paired": bool(row["paired"]),
            "ratio": float(row["ratio"]), "ratio_ci": [float(row["ratio_low"]), float(row["ratio_high"])],
            "paper_claim": claim, "text": text + sentence}
