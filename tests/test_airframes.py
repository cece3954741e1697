"""Airframe as a blocking factor: the primary test on airframe means, the pooled test of these
airframes only, the airframe x controller SD, and runs compared within their scenario."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from flightlab.analysis.findings import compare_groups
from flightlab.analysis.stats import compare_airframes, mixed_model_check

AIRFRAME_EFFECT = np.array([10.0, 12.0, -5.0, 8.0, 9.0])
"""A controller effect that differs from airframe to airframe: large on four, reversed on one."""


def _design(effects: np.ndarray, runs: int, noise: float, seed: int = 0):
    rng = np.random.default_rng(seed)
    airframe = np.repeat(np.arange(len(effects)), runs)
    b = 100.0 + rng.normal(0.0, 5.0, len(airframe))
    a = b + effects[airframe] + rng.normal(0.0, noise, len(airframe))
    return a, b, airframe


def test_the_primary_test_is_the_t_test_on_airframe_means():
    a, b, airframe = _design(AIRFRAME_EFFECT, 4, 1.0)
    r = compare_airframes(a, b, airframe)
    means = np.array([(a - b)[airframe == k].mean() for k in range(5)])
    reference = stats.ttest_1samp(means, 0.0)
    assert (r.airframes, r.pairs, r.pooled_dof) == (5, 20, 15)
    assert r.p == pytest.approx(reference.pvalue, rel=1e-12)
    assert r.difference.estimate == pytest.approx(means.mean())
    low, high = reference.confidence_interval(0.95)
    assert (r.difference.low, r.difference.high) == (pytest.approx(low), pytest.approx(high))
    # the pooled test: OLS of the differences on airframe dummies, the mean effect tested
    d = a - b
    dummies = (airframe[:, None] == np.arange(5)).astype(float)
    residual = d - dummies @ np.linalg.lstsq(dummies, d, rcond=None)[0]
    se = np.sqrt(residual @ residual / 15 / 20)
    assert r.pooled_p == pytest.approx(2 * stats.t.sf(abs(d.mean()) / se, 15), rel=1e-10)
    np.testing.assert_allclose(r.percent, 100 * (np.array([a[airframe == k].mean() / b[airframe == k].mean()
                                                           for k in range(5)]) - 1))


def test_blocking_by_airframe_changes_the_verdict():
    """Within-airframe noise is small, so pooling all runs (or the plain paired test over runs)
    finds a difference; over airframes the effect is not consistent: inconclusive."""
    a, b, airframe = _design(AIRFRAME_EFFECT, 4, 1.0)
    r = compare_airframes(a, b, airframe)
    assert r.pooled_p < 1e-6 and r.p > 0.05
    rows = []
    for group, values in (("bs-smc", a), ("pd", b)):
        for i, v in enumerate(values):
            rows.append({"group": group, "pair_key": "flightlab_pair_id", "pair_id": f"c:{i}", "conditions": None,
                         "airframe": str(airframe[i]), "scenario": None,
                         **{f"iae_paper_{axis}": v for axis in ("x", "y", "z")},
                         **{f"mean_abs_{axis}": v / 7300 for axis in ("x", "y", "z")}})
    findings = compare_groups(pd.DataFrame(rows)).findings
    per_run = [f for f in findings if f["kind"] == "iae" and f["axis"] == "x"][0]
    blocked = [f for f in findings if f["kind"] == "airframe" and f["axis"] == "x"][0]
    assert per_run["verdict"] == "lower" and per_run["lower"] == "pd"
    assert blocked["verdict"] == "inconclusive" and blocked["p"] == pytest.approx(r.p)
    assert "these airframes only" in blocked["text"] and "df 4" in blocked["text"]
    assert "check, a mixed model (REML, a random intercept per airframe)" in blocked["text"]
    assert blocked["mixed_model"]["estimate"] == pytest.approx(r.difference.estimate, rel=1e-6)
    assert {"metric", "state", "groups", "test", "p", "p_holm", "effect", "outcome"} <= set(blocked)


def test_the_mixed_model_check_agrees_with_the_moments_on_a_balanced_design():
    """Balanced (5 airframes x 4 pairs) and tau^2 > 0: REML's mean is the mean of the airframe
    means, its SE that of the airframe-mean test, its tau the method-of-moments SD."""
    a, b, airframe = _design(AIRFRAME_EFFECT, 4, 1.0)
    r, mixed = compare_airframes(a, b, airframe), mixed_model_check(a, b, airframe)
    means = np.array([(a - b)[airframe == k].mean() for k in range(5)])
    assert mixed.converged and mixed.estimate == pytest.approx(r.difference.estimate, rel=1e-6)
    assert mixed.se == pytest.approx(means.std(ddof=1) / np.sqrt(5), rel=1e-4)
    assert mixed.airframe_sd == pytest.approx(r.spread.estimate, rel=1e-3)
    assert mixed.p == pytest.approx(2 * stats.norm.sf(abs(mixed.estimate / mixed.se)), rel=1e-6)
    assert mixed.p < r.p   # the Wald z is looser than the t with 4 degrees of freedom
    unbalanced = airframe.copy()
    unbalanced[:3] = 1   # airframe 0 keeps one pair: the two fits now weigh the airframes differently
    check = mixed_model_check(a, b, unbalanced)
    assert check.converged and check.estimate != pytest.approx(compare_airframes(a, b, unbalanced).difference.estimate,
                                                               rel=1e-6)
    # one pair per airframe, or no spread in the differences: no fit, rather than a singular one
    assert mixed_model_check(a[:5], b[:5], np.arange(5)) == "one pair per airframe"
    assert mixed_model_check(b + 3.0, b, airframe) == "the differences do not vary"


def test_the_airframe_spread_interval_covers_the_true_sd():
    """The airframe x controller SD (tau = 3) with 4 runs on each of 5 airframes, noise SD 2:
    the 95 % interval covers tau in 95-99 % of 1000 campaigns (it is slightly conservative:
    97 % measured over 2000); with no airframe effect its lower end is 0."""
    rng = np.random.default_rng(1)
    covered = 0
    for _ in range(1000):
        effect = rng.normal(1.0, 3.0, 5)
        a, b, airframe = _design(effect, 4, 2.0, seed=int(rng.integers(1 << 31)))
        spread = compare_airframes(a, b, airframe).spread
        covered += spread.low <= 3.0 <= spread.high
    assert 0.95 <= covered / 1000 <= 0.99
    a, b, airframe = _design(np.zeros(5), 4, 2.0, seed=3)
    assert compare_airframes(a, b, airframe).spread.low == 0.0


def test_runs_are_compared_within_their_scenario():
    rng = np.random.default_rng(2)
    rows = []
    for scenario, shift in (("crosswind", 30.0), ("payload-step", -30.0)):
        base = 100.0 + rng.normal(0.0, 5.0, 8)
        for group, values in (("bs-smc", base + shift + rng.normal(0, 1, 8)), ("pd", base)):
            rows += [{"group": group, "pair_key": "flightlab_pair_id", "pair_id": f"{scenario}:{i}",
                      "conditions": None, "airframe": None, "scenario": scenario,
                      **{f"iae_paper_{axis}": v for axis in ("x", "y", "z")},
                      **{f"mean_abs_{axis}": v / 7300 for axis in ("x", "y", "z")}} for i, v in enumerate(values)]
    comparison = compare_groups(pd.DataFrame(rows))
    x = [f for f in comparison.findings if f["kind"] == "iae" and f["axis"] == "x"]
    assert {f["scenario"]: f["lower"] for f in x} == {"crosswind": "pd", "payload-step": "bs-smc"}
    assert all(f["text"].startswith(f"[{f['scenario']}] ") for f in x)
    assert "within each scenario" in comparison.holm_family and "Benjamini-Hochberg" in comparison.holm_family
    tests = comparison.tests
    holm_x = tests[(tests.index == "x") & (tests.state == "estimated")]["p_holm"].to_numpy()
    bh_x = [f["p_bh"] for f in x]
    np.testing.assert_allclose(sorted(bh_x), sorted(stats.false_discovery_control(holm_x)), rtol=1e-12)


def test_benjamini_hochberg_matches_scipy():
    from flightlab.analysis.stats import benjamini_hochberg

    p = np.array([0.01, 0.04, 0.03, np.nan, 0.2, 0.001])
    expected = np.full(6, np.nan)
    expected[np.isfinite(p)] = stats.false_discovery_control(p[np.isfinite(p)])
    np.testing.assert_allclose(benjamini_hochberg(p), expected, rtol=1e-12)
