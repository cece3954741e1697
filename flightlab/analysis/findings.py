"""Compare groups of runs pair by pair: which tests apply (paired or not), the tests per pair,
axis and state with Holm's correction over all of them (the family: group pairs x axes x
states), repeatability (Pitman-Morgan on paired runs, Holm over the three axes), the motor
commands' chattering, the regime of each sliding-mode group, and findings worded from those
numbers only.

Runs of several scenarios (the ``scenario`` column: a campaign's disturbance scenario) are
compared within each scenario only, with Holm's correction within each. Runs spread over
airframes (the ``airframe`` column) also get airframe findings: airframe as a blocking factor
(:func:`~flightlab.analysis.stats.compare_airframes`).

A finding names a lower group only when the Holm-adjusted test rejects equality (the mean test;
for sigma of paired runs Pitman-Morgan, of unpaired runs the bootstrap CI); it says "no
difference" only when the equivalence test (TOST within
:data:`~flightlab.analysis.stats.EQUIVALENCE_MARGIN`) passes; otherwise it is "inconclusive", and
it states the flights needed to detect the paper's effect at :data:`POWER`.

Every finding, whatever its kind, carries the same keys for a reader that draws or tabulates
them without knowing the kind (the reports' forest plot and statistics table): ``metric``,
``state``, ``groups``, ``test``, ``p`` and ``p_holm`` (None where the test gives no p-value),
``effect`` (:func:`_effect`) and ``outcome`` (one of :data:`OUTCOMES`).
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from itertools import combinations

import numpy as np
import pandas as pd

from flightlab.analysis.control_metrics import CHATTER_BAND_HZ
from flightlab.analysis.power import flights_needed_sd, t_test_flights
from flightlab.analysis.run import PAIR_KEYS
from flightlab.analysis.stats import (ALPHA, EQUIVALENCE_MARGIN, AirframeComparison, GroupComparison, MixedModelCheck,
                                      benjamini_hochberg, compare_airframes, compare_paired, compare_unpaired, holm,
                                      mixed_model_check, pitman_morgan, sigma_ratio)
from flightlab.paper import PAPER_CLAIM, PUBLISHED, STATES, TABLE_AXES
from flightlab.registry import NAMES, controller, names_text, ordered


OUTCOMES = ("supports", "contradicts", "equivalent", "inconclusive", "difference", "regime")
"""A finding's outcome: it supports or contradicts the paper's claim (a difference, between the
paper's two controllers), shows equivalence, shows neither, shows a difference between
groups the paper's claim does not speak of, or states the regime a sliding-mode law acted in."""

TABLE2_KINDS = ("iae", "repeatability", "airframe")
"""The kinds of finding on Table 2's indicators: the reports' forest plot and statistics tables
draw these; the controller findings (``chattering``, ``regime``) have their own section."""


def table2_findings(findings: list[dict]) -> list[dict]:
    """The findings of :data:`TABLE2_KINDS`, in order."""
    return [f for f in findings if f.get("kind") in TABLE2_KINDS]


POWER = 0.8
"""Power at which an inconclusive finding states the flights needed to detect the paper's effect."""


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


def scenario_frames(runs: pd.DataFrame) -> list[tuple[str | None, pd.DataFrame]]:
    """The runs of each scenario (one unnamed part when the runs name no scenario)."""
    if runs.empty or "scenario" not in runs or runs["scenario"].isna().all():
        return [(None, runs)]
    return [(str(name), frame) for name, frame in runs.groupby(runs["scenario"].fillna("none"), sort=True)]


def compare_groups(runs: pd.DataFrame) -> Comparison:
    """Tests, repeatability and findings between every pair of two or more groups, in display
    order (fewer than two groups: only the regime findings), within each scenario."""
    parts = scenario_frames(runs)
    if len(parts) == 1:
        return _compare_within(runs)
    done = [(name, _compare_within(frame)) for name, frame in parts]
    done = [(name, c) for name, c in done if not c.tests.empty]
    if not done:
        return Comparison()
    for name, c in done:
        for table in (c.tests, c.repeatability):
            table["scenario"] = name
        for finding in c.findings:
            finding["scenario"] = name
            finding["text"] = f"[{name}] {finding['text']}"
    family = (f"Holm's correction within each scenario ({len(done)} scenarios): {done[0][1].holm_family}; "
              "Benjamini-Hochberg across the scenarios of each test on its Holm p (p_bh)")
    tests = pd.concat([c.tests for _, c in done])
    tests["holm_family"] = family
    cell = ["groups", "state", tests.index]
    tests["p_bh"] = tests.groupby(cell)["p_holm"].transform(benjamini_hochberg)
    bh = {(row["scenario"], row["groups"], row["state"], axis): row["p_bh"] for axis, row in tests.iterrows()}
    for name, c in done:
        for finding in c.findings:
            if finding["kind"] == "iae":
                key = (name, " vs ".join(finding["groups"]), finding["state"], finding["axis"])
                finding["p_bh"] = float(bh[key])
    return Comparison(tests, pd.concat([c.repeatability for _, c in done]),
                      [f for _, c in done for f in c.findings], family)


def _compare_within(runs: pd.DataFrame) -> Comparison:
    """:func:`compare_groups` on the runs of one scenario."""
    if runs.empty:
        return Comparison()
    regimes = _regime_findings(runs)
    if runs["group"].nunique() < 2:
        return Comparison(findings=regimes)
    pairs = list(combinations(ordered(runs["group"].unique()), 2))
    tests, repeat, chatter = [], [], []
    for ga, gb in pairs:
        a, b = runs[runs.group == ga], runs[runs.group == gb]
        paired, reason = pairing(a, b)
        if paired:
            a, b = a.sort_values("pair_id"), b.sort_values("pair_id")
        chatter += _chatter_rows(ga, gb, a, b, paired, reason)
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
        return Comparison(findings=regimes)
    table = pd.DataFrame(tests)
    table["p_holm"] = holm(table["p"])
    table["rank_p_holm"] = holm(table["rank_p"])
    family = holm_family(table)
    table["holm_family"] = family
    iae_findings = [_iae_finding(row) for _, row in table.iterrows()]
    for column in ("verdict", "lower", "paper_claim", "finding"):
        table[column] = [f[column if column != "finding" else "text"] for f in iae_findings]
    spread = pd.DataFrame(repeat)
    spread["pm_p_holm"] = np.nan
    for _, rows in spread.groupby(["group_a", "group_b", "state"]).groups.items():
        spread.loc[rows, "pm_p_holm"] = holm(spread.loc[rows, "pm_p"])
    sigma_findings = [_sigma_finding(row) for _, row in spread.iterrows()]
    for column in ("verdict", "lower", "paper_claim", "finding"):
        spread[column] = [f[column if column != "finding" else "text"] for f in sigma_findings]
    return Comparison(table.set_index("axis"), spread.set_index("axis"),
                      iae_findings + sigma_findings + airframe_findings(runs, pairs) + _chatter_findings(chatter) + regimes
                      + _rate_findings([g for pair in pairs for g in pair]), family)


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
            "pct_high": r.percent.high, "tost_p": r.tost_p, **_iae_power(axis, xa, xb, r.paired)}


def paper_effect(metric: str) -> float:
    """The paper's effect on a Table 2 metric (``iae_x``, ``sigma_z`` ...): the log of the ratio of its
    two controllers' published values (first / second of :data:`~flightlab.paper.PAPER_CLAIM`)."""
    a, b = PAPER_CLAIM
    return float(np.log(PUBLISHED[a][metric] / PUBLISHED[b][metric]))


def _iae_power(axis: str, xa: np.ndarray, xb: np.ndarray, paired: bool) -> dict:
    """Flights needed to detect the paper's IAE effect on ``axis`` at :data:`POWER`, with the
    spread of these runs' log IAE: ``n_paired`` (pairs; NaN for unpaired runs) and ``n_unpaired``
    (runs per group)."""
    if not (np.all(xa > 0) and np.all(xb > 0)):
        return {"n_paired": np.nan, "n_unpaired": np.nan}
    la, lb = np.log(xa), np.log(xb)
    effect = paper_effect(f"iae_{axis}")
    pooled = float(np.sqrt((np.var(la, ddof=1) + np.var(lb, ddof=1)) / 2.0))
    return {"n_paired": t_test_flights(effect, float(np.std(la - lb, ddof=1)), True, POWER) if paired else np.nan,
            "n_unpaired": t_test_flights(effect, pooled, False, POWER)}


def _repeat_row(axis, state, ga, gb, paired, sa, sb) -> dict:
    ci = sigma_ratio(sa, sb, paired)
    narrow = sigma_ratio(sa, sb, paired, confidence=1.0 - 2.0 * ALPHA)
    k = float(np.exp(paper_effect(f"sigma_{axis}")))
    if paired and len(sa) >= 3:
        pm = pitman_morgan(sa, sb)
        correlation = float(np.corrcoef(sa, sb)[0, 1]) if np.std(sa) > 0 and np.std(sb) > 0 else 0.0
        pm_r, pm_p, n_paired = pm.correlation, pm.p, flights_needed_sd(k, True, correlation, POWER)
    else:
        pm_r = pm_p = n_paired = np.nan
    return {"axis": axis, "state": state, "group_a": ga, "group_b": gb, "paired": paired,
            "sigma_a": float(np.std(sa, ddof=1)), "sigma_b": float(np.std(sb, ddof=1)),
            "ratio": ci.estimate, "ratio_low": ci.low, "ratio_high": ci.high,
            "ratio90_low": narrow.low, "ratio90_high": narrow.high, "pm_r": pm_r, "pm_p": pm_p,
            "n_paired": n_paired, "n_unpaired": flights_needed_sd(k, False, power=POWER)}


def _power_text(row, of: str) -> str:
    """The sentence of an inconclusive finding on the flights needed to detect the paper's effect."""
    if not np.isfinite(row["n_unpaired"]):
        return ""
    paired = "" if not np.isfinite(row["n_paired"]) else f"{row['n_paired']:.0f} pairs (paired), "
    return (f" Detecting the paper's effect on {of} ({PAPER_CLAIM[0]} / {PAPER_CLAIM[1]} - 1 = "
            f"{100.0 * np.expm1(paper_effect(row['metric_key'])):+.1f} %) at {100 * POWER:.0f} % power and "
            f"alpha {ALPHA:g} would need about {paired}{row['n_unpaired']:.0f} runs per group (unpaired), "
            f"with the spread of these runs.")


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


def _percent_of_ratio(ratio: float) -> float:
    return 100.0 * (ratio - 1.0)


def _effect(ga: str, gb: str, of: str, estimate: float, ci, published: float | None) -> dict:
    """A finding's effect on one scale for every kind: ``100 (a / b - 1)`` [%] of ``of``.

    Returns
    -------
    dict
        ``quantity`` (its formula in the groups' names), ``of``, ``unit`` (``%``), ``estimate``,
        ``ci`` ([low, high] at ``confidence``), ``confidence``, ``published`` (the paper's value
        of the same quantity, or None) and ``equivalence`` ([low, high], the equivalence margin
        on this scale: the ratio within [1 / (1 + m), 1 + m]).
    """
    return {"quantity": f"{ga} / {gb} - 1", "of": of, "unit": "%", "estimate": float(estimate),
            "ci": [float(ci[0]), float(ci[1])], "confidence": 1.0 - ALPHA,
            "published": None if published is None else float(published),
            "equivalence": [_percent_of_ratio(1.0 / (1.0 + EQUIVALENCE_MARGIN)), 100.0 * EQUIVALENCE_MARGIN]}


def _outcome(verdict: str, claim: str | None) -> str:
    """One of :data:`OUTCOMES` from a verdict and the paper-claim reading of it."""
    if verdict == "no difference":
        return "equivalent"
    if verdict == "inconclusive":
        return "inconclusive"
    return claim if claim in ("supports", "contradicts") else "difference"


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
                f"{tests}." + _power_text({**row, "metric_key": f"iae_{row['axis']}"}, "the mean IAE"))
    claim, sentence = _claim(lower, ga, gb, verdict)
    published = None
    if claim is not None:
        published = 100.0 * (PUBLISHED[ga][f"iae_{row['axis']}"] / PUBLISHED[gb][f"iae_{row['axis']}"] - 1.0)
        inside = row["pct_low"] <= published <= row["pct_high"]
        sentence += (f" The published difference ({ga} / {gb} - 1 = {published:+.1f} %) lies "
                     f"{'inside' if inside else 'outside'} the 95 % CI.")
    return {"kind": "iae", "metric": f"IAE {row['axis']}", "axis": row["axis"], "state": row["state"],
            "groups": [ga, gb], "verdict": verdict, "outcome": _outcome(verdict, claim), "lower": lower, "higher": higher, "paired": bool(row["paired"]),
            "test": row["test"], "p": float(row["p"]), "p_holm": float(row["p_holm"]),
            "rank_test": row["rank_test"], "rank_p": float(row["rank_p"]),
            "rank_p_holm": float(row["rank_p_holm"]), "tost_p": float(row["tost_p"]),
            "percent": float(row["pct"]), "percent_ci": [float(row["pct_low"]), float(row["pct_high"])],
            "hodges_lehmann": float(row["hl"]), "hodges_lehmann_ci": [float(row["hl_low"]), float(row["hl_high"])],
            "published_percent": published, "pairing": row["pairing"], "paper_claim": claim,
            "n_paired": None if not np.isfinite(row["n_paired"]) else float(row["n_paired"]),
            "n_unpaired": None if not np.isfinite(row["n_unpaired"]) else float(row["n_unpaired"]),
            "effect": _effect(ga, gb, "the geometric mean IAE", row["pct"], (row["pct_low"], row["pct_high"]),
                              published),
            "text": text + sentence}


def _sigma_finding(row: pd.Series) -> dict:
    ga, gb = row["group_a"], row["group_b"]
    where = f"Repeatability {row['axis']}, {row['state']} state"
    over = "pairs" if row["paired"] else "runs"
    pub = None
    ratio = (f"sigma {ga} / sigma {gb} = {_fmt(row['ratio'], 2)} (95 % bootstrap CI over {over} "
             f"{_fmt(row['ratio_low'], 2)} to {_fmt(row['ratio_high'], 2)}; sigma {row['sigma_a']:.3f} vs "
             f"{row['sigma_b']:.3f} m)")
    if {ga, gb} == set(PAPER_CLAIM):
        pub = PUBLISHED[ga][f"sigma_{row['axis']}"] / PUBLISHED[gb][f"sigma_{row['axis']}"]
        ratio += f"; published {pub:.2f}"
    paired = bool(np.isfinite(row["pm_p"]))
    if paired:
        ratio += (f"; Pitman-Morgan p = {row['pm_p']:.3g} (Holm over the three axes {row['pm_p_holm']:.3g}, "
                  f"r of sums and differences {row['pm_r']:+.2f})")
        differs = row["pm_p_holm"] < ALPHA and row["ratio"] != 1.0
    else:
        differs = row["ratio_high"] < 1.0 or row["ratio_low"] > 1.0
    lower = higher = None
    if differs:
        verdict = "lower"
        lower, higher = (ga, gb) if row["ratio"] < 1.0 else (gb, ga)
        text = f"{where}: {lower} varies less from run to run than {higher}: {ratio}."
    elif 1.0 / (1.0 + EQUIVALENCE_MARGIN) < row["ratio90_low"] and row["ratio90_high"] < 1.0 + EQUIVALENCE_MARGIN:
        verdict = "no difference"
        text = (f"{where}: no difference: the 90 % CI lies within ±{100 * EQUIVALENCE_MARGIN:.0f} %; {ratio}.")
    else:
        verdict = "inconclusive"
        text = (f"{where}: inconclusive: {ratio}."
                + _power_text({**row, "metric_key": f"sigma_{row['axis']}"}, "sigma"))
    claim, sentence = _claim(lower, ga, gb, verdict)
    sentence = sentence.replace("is lower", "has the lower sigma")
    return {"kind": "repeatability", "metric": f"sigma {row['axis']}", "axis": row["axis"],
            "state": row["state"], "groups": [ga, gb], "verdict": verdict, "outcome": _outcome(verdict, claim),
            "lower": lower, "higher": higher, "paired": bool(row["paired"]),
            "test": "Pitman-Morgan (paired variances)" if paired else f"bootstrap of sigma ratio over {over}",
            "p": float(row["pm_p"]) if paired else None, "p_holm": float(row["pm_p_holm"]) if paired else None,
            "n_paired": None if not np.isfinite(row["n_paired"]) else float(row["n_paired"]),
            "n_unpaired": float(row["n_unpaired"]),
            "ratio": float(row["ratio"]), "ratio_ci": [float(row["ratio_low"]), float(row["ratio_high"])],
            "paper_claim": claim,
            "effect": _effect(ga, gb, "sigma", _percent_of_ratio(row["ratio"]),
                              (_percent_of_ratio(row["ratio_low"]), _percent_of_ratio(row["ratio_high"])),
                              None if pub is None else _percent_of_ratio(pub)),
            "text": text + sentence}


CHATTER = "chatter_motors"
"""The run-table column the chattering comparison tests (:mod:`flightlab.analysis.control_metrics`)."""


def _chatter_rows(ga: str, gb: str, a: pd.DataFrame, b: pd.DataFrame, paired: bool, reason: str) -> list[dict]:
    """The chattering test of one group pair (none without the column or with a missing value)."""
    if CHATTER not in a or CHATTER not in b or len(a) < 2 or len(b) < 2:
        return []
    xa, xb = a[CHATTER].to_numpy(float), b[CHATTER].to_numpy(float)
    if not (np.isfinite(xa).all() and np.isfinite(xb).all()):
        return []
    r = (compare_paired if paired else compare_unpaired)(xa, xb)
    return [{"group_a": ga, "group_b": gb, "pairing": reason, "result": r,
             "mean_a": float(np.mean(xa)), "mean_b": float(np.mean(xb))}]


def _chatter_findings(rows: list[dict]) -> list[dict]:
    """Findings on the motor commands' chattering power, Holm over the group pairs."""
    if not rows:
        return []
    adjusted = holm([row["result"].p for row in rows])
    band = f"{CHATTER_BAND_HZ[0]:g}-{CHATTER_BAND_HZ[1]:g} Hz"
    out = []
    for row, p_holm in zip(rows, adjusted):
        ga, gb, r = row["group_a"], row["group_b"], row["result"]
        pct = r.percent
        where = f"Chattering (motor-command power in {band}, mean of the four motors)"
        numbers = (f"{row['mean_a']:.4g} vs {row['mean_b']:.4g} %^2; {ga} / {gb} - 1 = {pct.estimate:+.1f} % "
                   f"(95 % CI {_fmt(pct.low)} to {_fmt(pct.high)} %); {r.test} p = {r.p:.3g} (Holm over "
                   f"{len(rows)} group pair{'s' if len(rows) > 1 else ''} {p_holm:.3g})")
        lower = higher = None
        if p_holm < ALPHA and row["mean_a"] != row["mean_b"]:
            verdict = "lower"
            lower, higher = (ga, gb) if row["mean_a"] < row["mean_b"] else (gb, ga)
            text = f"{where}: {lower} chatters less than {higher}: {numbers}."
        elif r.tost_p < ALPHA:
            verdict = "no difference"
            text = f"{where}: no difference (TOST p = {r.tost_p:.3g}): {numbers}."
        else:
            verdict = "inconclusive"
            text = f"{where}: inconclusive: {numbers}."
        out.append({"kind": "chattering", "metric": "chattering", "state": "logged commands",
                    "groups": [ga, gb], "verdict": verdict, "outcome": _outcome(verdict, None),
                    "lower": lower, "higher": higher, "paired": r.paired, "pairing": row["pairing"],
                    "test": r.test, "p": float(r.p), "p_holm": float(p_holm), "paper_claim": None,
                    "effect": _effect(ga, gb, "the geometric mean chattering power", pct.estimate,
                                      (pct.low, pct.high), None),
                    "text": text})
    return out


def _regime_findings(runs: pd.DataFrame) -> list[dict]:
    """Per group with a sliding variable: in which regime its sliding-mode law acted."""
    if "smc_outside_share" not in runs:
        return []
    from scipy import stats

    out = []
    for group in ordered(runs["group"].unique()):
        frame = runs[(runs.group == group) & runs["smc_outside_share"].notna()]
        if frame.empty:
            continue
        share = 100.0 * frame["smc_outside_share"].to_numpy(float)
        rate = frame["smc_sign_changes_per_s"].to_numpy(float)
        phi = float(frame["smc_boundary_layer"].iloc[0])
        n = len(share)
        half = float(stats.t.ppf(1.0 - ALPHA / 2.0, n - 1) * np.std(share, ddof=1) / np.sqrt(n)) if n > 1 else np.inf
        mean = float(np.mean(share))
        spread = f"{n} runs, {share.min():.1f} to {share.max():.1f} %"
        signs = (f"S changes sign {np.mean(rate):.2f} times per second (runs {rate.min():.2f} to {rate.max():.2f})")
        if phi == 0.0:
            regime = "switching"
            text = (f"Sliding-mode regime of {group}: no boundary layer (sign(S)): the law switches at every "
                    f"sample; {signs}.")
        elif share.max() == 0.0:
            regime = "linear"
            text = (f"Sliding-mode regime of {group}: linear inside the boundary layer (Phi = {phi:.4g}) 100 % of "
                    f"the time ({spread} outside): sign(S) never acted, so the altitude law is a linear "
                    f"feedback, not a sliding mode; {signs}.")
        else:
            regime = "switching" if mean > 50.0 else "mostly linear"
            text = (f"Sliding-mode regime of {group}: |S| outside the boundary layer (Phi = {phi:.4g}), where the "
                    f"law switches, in {mean:.1f} % of the samples ({spread}); {signs}.")
        out.append({"kind": "regime", "metric": "share outside the boundary layer", "state": "estimated",
                    "groups": [group], "verdict": regime, "outcome": "regime", "lower": None, "higher": None,
                    "paired": False, "test": "replay of the logged states", "p": None, "p_holm": None,
                    "paper_claim": None,
                    "effect": {"quantity": f"share of {group}'s samples with |S| > Phi", "of": "samples outside "
                               "the boundary layer", "unit": "%", "estimate": mean,
                               "ci": [max(0.0, mean - half), min(100.0, mean + half)], "confidence": 1.0 - ALPHA,
                               "published": None, "equivalence": [0.0, 0.0]},
                    "outside_share": mean / 100.0, "sign_changes_per_s": float(np.mean(rate)),
                    "boundary_layer": phi, "text": text})
    return out


# -- airframes as a blocking factor -------------------------------------------------------------

def airframe_findings(runs: pd.DataFrame, pairs: list[tuple[str, str]]) -> list[dict]:
    """Per group pair, axis and state, airframe as a blocking factor: when the two groups' runs
    are paired and spread over two or more airframes (Holm's correction over these findings)."""
    if "airframe" not in runs or runs["airframe"].isna().any() or runs["airframe"].nunique() < 2:
        return []
    rows = []
    for ga, gb in pairs:
        a, b = runs[runs.group == ga], runs[runs.group == gb]
        if not pairing(a, b)[0]:
            continue
        a, b = a.sort_values("pair_id"), b.sort_values("pair_id")
        airframe = a["airframe"].to_numpy()
        if not np.array_equal(airframe, b["airframe"].to_numpy()):
            continue
        for state, prefix in STATES.items():
            for axis in TABLE_AXES:
                column = f"{prefix}iae_paper_{axis}"
                if column not in runs:
                    continue
                xa, xb = a[column].to_numpy(float), b[column].to_numpy(float)
                if np.isfinite(xa).all() and np.isfinite(xb).all():
                    rows.append((axis, state, ga, gb, xb, mixed_model_check(xa, xb, airframe),
                                 compare_airframes(xa, xb, airframe)))
    adjusted = holm([row[-1].p for row in rows])
    return [_airframe_finding(*row, p_holm) for row, p_holm in zip(rows, adjusted)]


def _airframe_finding(axis: str, state: str, ga: str, gb: str, xb: np.ndarray, mixed: MixedModelCheck | str,
                      r: AirframeComparison, p_holm: float) -> dict:
    scale = 100.0 / float(np.mean(xb))
    pct, pct_low, pct_high = (scale * v for v in (r.difference.estimate, r.difference.low, r.difference.high))
    lower = higher = None
    verdict = "inconclusive"
    if p_holm < ALPHA and r.difference.estimate != 0.0:
        verdict = "lower"
        lower, higher = (ga, gb) if r.difference.estimate < 0 else (gb, ga)
    reading = (f"{lower} is lower on an airframe of this design" if lower else
               "inconclusive across airframes")
    pooled = ("" if not np.isfinite(r.pooled_p) else
              f"; these airframes only (pooled within-airframe test, df {r.pooled_dof}): p = {r.pooled_p:.3g}")
    spread = ("" if not np.isfinite(r.spread.estimate) else
              f"; airframe x controller SD of {ga} - {gb}: {r.spread.estimate:.1f} (95 % CI {r.spread.low:.1f} "
              f"to {r.spread.high:.1f})")
    text = (f"IAE {axis}, {state} state, airframe as a blocking factor ({r.airframes} airframes, {r.pairs} pairs): "
            f"{reading}: {ga} - {gb} = {r.difference.estimate:+.1f} (95 % CI {_fmt(r.difference.low)} to "
            f"{_fmt(r.difference.high)}; {pct:+.1f} % of {gb}'s mean, {_fmt(pct_low)} to {_fmt(pct_high)} %); "
            f"paired t-test on the {r.airframes} airframe-mean differences (df {r.airframes - 1}) p = {r.p:.3g} "
            f"(Holm {p_holm:.3g}){pooled}; per airframe {ga} / {gb} - 1 from {np.min(r.percent):+.1f} to "
            f"{np.max(r.percent):+.1f} %{spread}; check, a mixed model (REML, a random intercept per airframe): "
            + (f"{ga} - {gb} = {mixed.estimate:+.1f} (SE {mixed.se:.1f}, Wald p = {mixed.p:.3g}), SD of the effect "
               f"across airframes {mixed.airframe_sd:.1f}{'' if mixed.converged else ' (not converged)'}."
               if isinstance(mixed, MixedModelCheck) else f"not fitted: {mixed}."))
    claim, sentence = _claim(lower, ga, gb, verdict)
    return {"kind": "airframe", "metric": f"IAE {axis} over airframes", "axis": axis, "state": state, "groups": [ga, gb],
            "verdict": verdict, "outcome": _outcome(verdict, claim), "lower": lower, "higher": higher,
            "paired": True, "test": "paired t-test on airframe means", "p": float(r.p), "p_holm": float(p_holm),
            "pooled_p": float(r.pooled_p), "airframes": r.airframes, "pairs": r.pairs,
            "per_airframe_percent": [float(v) for v in r.percent],
            "spread": float(r.spread.estimate), "spread_ci": [float(r.spread.low), float(r.spread.high)],
            "mixed_model": ({"estimate": mixed.estimate, "se": mixed.se, "p": mixed.p, "airframe_sd": mixed.airframe_sd,
                             "converged": mixed.converged} if isinstance(mixed, MixedModelCheck)
                            else {"not_fitted": mixed}),
            "paper_claim": claim,
            "effect": _effect(ga, gb, "the mean IAE over airframes", pct, (pct_low, pct_high), None),
            "text": text + sentence}


def run_samples(runs, groups: list[str]) -> tuple[list[tuple[str, np.ndarray, np.ndarray]], bool, str]:
    """The IAE per axis and state of two groups of an analysis's run table, for :func:`flightlab.analysis.power.power_table`:
    ``(samples, paired, reason)``, each sample ``(name, a, b)`` (sorted by pair when paired)."""
    a, b = (runs[runs.group == g] for g in groups)
    paired, reason = pairing(a, b)
    if paired:
        a, b = a.sort_values("pair_id"), b.sort_values("pair_id")
    samples = []
    for state, prefix in STATES.items():
        for axis in TABLE_AXES:
            column = f"{prefix}iae_paper_{axis}"
            if column in runs and len(a) > 2 and len(b) > 2:
                xa, xb = a[column].to_numpy(float), b[column].to_numpy(float)
                if np.all(np.isfinite(xa)) and np.all(np.isfinite(xb)) and np.all(xa > 0) and np.all(xb > 0):
                    samples.append((f"IAE {axis} ({state})", xa, xb))
    return samples, paired, reason
