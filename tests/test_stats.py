"""Paired and unpaired two-group statistics against scipy, pinned on synthetic data; findings
mirror when the labels swap and never name a winner between identical groups."""
from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from flightlab.analysis.findings import compare_groups, pairing
from flightlab.analysis.power import flights_needed_sd, t_test_flights
from flightlab.analysis.stats import EQUIVALENCE_MARGIN, compare_paired, compare_unpaired, holm, pitman_morgan, sigma_ratio

# IAE of run i of two controllers flying the same conditions (a about 6 % below b)
A = np.array([942.1, 1065.8, 1141.2, 846.6, 894.7, 1287.6, 892.9, 891.5, 1271.7, 1151.1])
B = np.array([964.3, 1149.6, 1200.7, 914.3, 974.0, 1364.1, 935.2, 964.9, 1374.2, 1210.9])


def test_paired_comparison_pinned_and_equal_to_scipy():
    r = compare_paired(A, B)
    assert r.paired and r.test == "paired t-test" and r.rank_test == "Wilcoxon signed-rank"
    assert r.p == pytest.approx(stats.ttest_rel(A, B).pvalue, rel=1e-12)
    assert r.p == pytest.approx(6.0743e-06, rel=1e-4)
    assert r.rank_p == stats.wilcoxon(A, B).pvalue == 2 / 2**10     # every difference negative: exact
    # the unpaired tests on the same data see nothing: the pairing is what carries the information
    assert r.welch_p == pytest.approx(stats.ttest_ind(A, B, equal_var=False).pvalue, rel=1e-12)
    assert r.welch_p == pytest.approx(0.39787, abs=1e-5)
    assert r.mannwhitney_p == pytest.approx(stats.mannwhitneyu(A, B).pvalue, rel=1e-12)
    # Hodges-Lehmann: median of the Walsh averages; CI from the 9th smallest and largest (n = 10:
    # the two-sided 5 % critical value of the signed-rank statistic is 8)
    d = A - B
    walsh = np.sort([(d[i] + d[j]) / 2 for i in range(10) for j in range(i, 10)])
    assert r.difference.estimate == pytest.approx(np.median(walsh)) == pytest.approx(-68.15)
    assert (r.difference.low, r.difference.high) == pytest.approx((walsh[8], walsh[-9]))
    assert (r.difference.low, r.difference.high) == pytest.approx((-81.15, -50.75))
    # percent difference from the t interval of the mean log-ratio
    ci = stats.ttest_rel(np.log(A), np.log(B)).confidence_interval()
    assert (r.percent.low, r.percent.high) == pytest.approx((100 * np.expm1(ci.low), 100 * np.expm1(ci.high)))
    assert (r.percent.estimate, r.percent.low, r.percent.high) == pytest.approx((-6.039, -7.353, -4.707), abs=1e-3)
    # TOST: both one-sided tests against log(1.05), as scipy computes them
    bound = np.log1p(EQUIVALENCE_MARGIN)
    lr = np.log(A / B)
    p_lo = stats.ttest_1samp(lr, -bound, alternative="greater").pvalue
    p_hi = stats.ttest_1samp(lr, bound, alternative="less").pvalue
    assert r.tost_p == pytest.approx(max(p_lo, p_hi), rel=1e-10) == pytest.approx(0.97093, abs=1e-5)


def test_unpaired_comparison_pinned_and_equal_to_scipy():
    r = compare_unpaired(A, B)
    assert not r.paired and r.test == "Welch t-test" and r.rank_test == "Mann-Whitney U"
    assert r.p == pytest.approx(stats.ttest_ind(A, B, equal_var=False).pvalue, rel=1e-12)
    assert r.rank_p == pytest.approx(stats.mannwhitneyu(A, B, alternative="two-sided").pvalue, rel=1e-12)
    assert r.rank_p == pytest.approx(0.24132, abs=1e-5)
    assert r.difference.estimate == pytest.approx(np.median(np.subtract.outer(A, B)))
    ci = stats.ttest_ind(np.log(A), np.log(B), equal_var=False).confidence_interval()
    assert (r.percent.low, r.percent.high) == pytest.approx((100 * np.expm1(ci.low), 100 * np.expm1(ci.high)))
    assert (r.percent.low, r.percent.high) == pytest.approx((-19.008, 9.005), abs=1e-3)
    assert r.tost_p == pytest.approx(0.57468, abs=1e-5)


def test_holm():
    np.testing.assert_allclose(holm([0.01, 0.04, 0.03, 0.005]), [0.03, 0.06, 0.06, 0.02])
    np.testing.assert_allclose(holm([0.5, np.nan, 0.01]), [0.5, np.nan, 0.02])
    assert holm([0.9, 0.8])[0] == 1.0


@pytest.mark.parametrize("paired", [True, False])
def test_sigma_ratio_bootstrap_mirrors_and_is_pinned(paired):
    ab, ba = sigma_ratio(A, B, paired), sigma_ratio(B, A, paired)
    assert ab.estimate == pytest.approx(np.std(A, ddof=1) / np.std(B, ddof=1)) == pytest.approx(0.93867, abs=1e-5)
    assert (ba.estimate, ba.low, ba.high) == pytest.approx((1 / ab.estimate, 1 / ab.high, 1 / ab.low), rel=1e-12)
    expected = (0.8717, 1.0118) if paired else (0.5832, 1.5494)
    assert (ab.low, ab.high) == pytest.approx(expected, abs=1e-4)
    assert sigma_ratio(A, B, paired) == ab       # seeded from the data: repeatable


def _runs(a, b, labels=("bs-smc", "pd"), pair_key="flightlab_pair_id", true_offset=300.0):
    """A runs table like analyse() builds, for two groups of paired runs."""
    rows = []
    for label, values in zip(labels, (a, b)):
        for i, v in enumerate(values):
            row = {"file": f"{label}_{i}.ulg", "group": label, "pair_key": pair_key,
                   "pair_id": None if pair_key is None else f"run{i:02d}",
                   "conditions": json.dumps({"wind": i % 3, "battery": 16.8}) if pair_key else None}
            for axis, scale in (("x", 1.0), ("y", 0.9), ("z", 0.4)):
                row[f"iae_paper_{axis}"] = scale * v
                row[f"mean_abs_{axis}"] = scale * v / 7300.0
                row[f"true_iae_paper_{axis}"] = scale * v + true_offset + 17.0 * i
                row[f"true_mean_abs_{axis}"] = (scale * v + true_offset + 17.0 * i) / 7300.0
            rows.append(row)
    return pd.DataFrame(rows)


def _mirror(value):
    return None if value is None else {"bs-smc": "pd", "pd": "bs-smc"}[value]


@pytest.mark.parametrize("pair_key", ["flightlab_pair_id", None])
def test_swapping_labels_mirrors_every_finding(pair_key):
    runs = _runs(A, B, pair_key=pair_key)
    swapped = runs.assign(group=runs["group"].map(_mirror))
    one, two = compare_groups(runs), compare_groups(swapped)
    assert len(one.findings) == len(two.findings) == 12
    for f, g in zip(one.findings, two.findings):
        assert (f["kind"], f["axis"], f["state"], f["verdict"]) == (g["kind"], g["axis"], g["state"], g["verdict"])
        assert g["lower"] == _mirror(f["lower"]) and g["higher"] == _mirror(f["higher"])
        if f["kind"] == "iae":
            assert g["p"] == pytest.approx(f["p"], rel=1e-12) and g["rank_p"] == pytest.approx(f["rank_p"], rel=1e-12)
            assert g["tost_p"] == pytest.approx(f["tost_p"], rel=1e-9)
            assert 1 + g["percent"] / 100 == pytest.approx(1 / (1 + f["percent"] / 100), rel=1e-12)
            assert g["hodges_lehmann"] == pytest.approx(-f["hodges_lehmann"])
            assert g["hodges_lehmann_ci"] == pytest.approx([-f["hodges_lehmann_ci"][1], -f["hodges_lehmann_ci"][0]])
        else:
            assert g["ratio_ci"] == pytest.approx([1 / f["ratio_ci"][1], 1 / f["ratio_ci"][0]], rel=1e-12)
        if f["verdict"] == "lower":   # the same effect sentence with the names exchanged
            exchanged = f["text"].replace("bs-smc", "\0").replace("pd", "bs-smc").replace("\0", "pd")
            assert g["text"].split("; ")[:2] == exchanged.split("; ")[:2]
        claim = {"supports": "contradicts", "contradicts": "supports"}.get(f["paper_claim"], f["paper_claim"])
        assert g["paper_claim"] == claim
    # with pairing, a 6 % improvement is found on every axis; unpaired, the run-to-run spread hides it
    verdicts = {f["verdict"] for f in one.findings if f["kind"] == "iae"}
    assert verdicts == ({"lower"} if pair_key else {"inconclusive"})


def test_identical_groups_never_give_a_winner():
    same = compare_groups(_runs(A, A))
    assert {f["verdict"] for f in same.findings} == {"no difference"}
    assert all(f["lower"] is None for f in same.findings)
    jitter = np.random.default_rng(5).normal(0, 60, len(A))
    close = compare_groups(_runs(A, A + jitter, pair_key=None))   # same distribution, unpaired
    assert {f["verdict"] for f in close.findings} <= {"no difference", "inconclusive"}
    assert all(f["paper_claim"] in (None, "not supported") for f in close.findings)


def test_pairing_rules():
    runs = _runs(A, B)
    a, b = runs[runs.group == "bs-smc"], runs[runs.group == "pd"]
    assert pairing(a, b) == (True, "paired: run i of both groups has the same flightlab_pair_id and the same "
                                   "recorded conditions")
    other = b.assign(conditions=b["conditions"].str.replace('"battery": 16.8', '"battery": 15.9'))
    assert pairing(a, other) == (False, "unpaired: the recorded conditions differ within a pair")
    assert not pairing(a, b.iloc[:-1])[0]
    assert pairing(a, b.assign(pair_id=None))[1].startswith("unpaired: not every log carries a pair id")
    seeds = _runs(A, B, pair_key="flightlab_seed").assign(conditions=None)
    assert pairing(seeds[seeds.group == "bs-smc"], seeds[seeds.group == "pd"])[1] == \
        "paired: run i of both groups has the same flightlab_seed (same drawn conditions and noise)"
    # pairs are matched by id, not by row order
    shuffled = pd.concat([a, b.iloc[::-1]])
    assert compare_groups(shuffled).tests["p"].tolist() == pytest.approx(compare_groups(runs).tests["p"].tolist())


def test_holm_family_is_axes_times_states():
    tests = compare_groups(_runs(A, B)).tests
    assert list(zip(tests.index, tests["state"])) == [(a, s) for s in ("estimated", "true") for a in "xyz"]
    np.testing.assert_allclose(tests["p_holm"], holm(tests["p"]))
    assert (tests["p_holm"] >= tests["p"]).all() and (tests["test"] == "paired t-test").all()


def test_pitman_morgan_matches_its_variance_form_and_pearson():
    """t = r sqrt((n-2)/(1-r^2)) of corr(a+b, a-b) equals the variance-ratio form
    (F - 1) sqrt(n - 2) / (2 sqrt(F (1 - r_ab^2))), F = var a / var b (Pitman 1939)."""
    pm = pitman_morgan(A, B)
    n, f = len(A), np.var(A, ddof=1) / np.var(B, ddof=1)
    r_ab = np.corrcoef(A, B)[0, 1]
    t = (f - 1.0) * np.sqrt(n - 2) / (2.0 * np.sqrt(f * (1.0 - r_ab**2)))
    assert pm.t == pytest.approx(t, rel=1e-10)
    reference = stats.pearsonr(A + B, A - B)
    assert pm.correlation == pytest.approx(reference.statistic, rel=1e-12)
    assert pm.p == pytest.approx(reference.pvalue, rel=1e-10)
    assert pm.p == pytest.approx(0.155244, abs=1e-6)
    assert pm.ratio == pytest.approx(0.93867, abs=1e-5)
    swapped = pitman_morgan(B, A)
    assert swapped.p == pytest.approx(pm.p, rel=1e-12) and swapped.t == pytest.approx(-pm.t, rel=1e-12)
    assert pitman_morgan(A, A).p == 1.0


def test_pitman_morgan_holds_its_level_on_paired_equal_variances():
    rng = np.random.default_rng(11)
    common = rng.normal(size=(4000, 10))
    a, b = common + 0.5 * rng.normal(size=(4000, 10)), common + 0.5 * rng.normal(size=(4000, 10))
    rejected = np.mean([pitman_morgan(x, y).p < 0.05 for x, y in zip(a, b)])
    assert 0.04 < rejected < 0.06


def _t_power(n: int, d: float, paired: bool) -> float:
    """Exact power of the two-sided t-test (noncentral t) at level 0.05 for standardised effect d."""
    df, nc = (n - 1, d * np.sqrt(n)) if paired else (2 * n - 2, d * np.sqrt(n / 2.0))
    crit = stats.t.ppf(0.975, df)
    return stats.nct.sf(crit, df, nc) + stats.nct.cdf(-crit, df, nc)


@pytest.mark.parametrize("d", [0.5, 0.8, 1.0])
@pytest.mark.parametrize("paired", [True, False])
def test_flights_needed_reaches_80_percent_power(d, paired):
    n = int(t_test_flights(d * 0.2, 0.2, paired))
    assert _t_power(n, d, paired) >= 0.8 > _t_power(n - 1, d, paired)
    assert t_test_flights(0.5, 1.0, True) == 34 and t_test_flights(0.5, 1.0, False) == 64  # Cohen's tables
    assert t_test_flights(0.0, 1.0, True) == np.inf


def test_flights_needed_sd_reaches_80_percent_power():
    """Unpaired: against the exact F-test power; paired: by simulation of the Pitman-Morgan test."""
    ratio = 0.5
    n = int(flights_needed_sd(ratio, False))
    crit = stats.f.ppf([0.025, 0.975], n - 1, n - 1)
    exact = stats.f.cdf(crit[0] / ratio**2, n - 1, n - 1) + stats.f.sf(crit[1] / ratio**2, n - 1, n - 1)
    assert 0.75 < exact < 0.85
    n = int(flights_needed_sd(ratio, True, correlation=0.6))
    rng = np.random.default_rng(3)
    z = rng.normal(size=(3000, 2, n))
    a = ratio * z[:, 0]
    b = 0.6 * z[:, 0] + 0.8 * z[:, 1]
    power = np.mean([pitman_morgan(x, y).p < 0.05 for x, y in zip(a, b)])
    assert 0.72 < power < 0.88
    assert flights_needed_sd(ratio, True, correlation=0.6) < flights_needed_sd(ratio, False)
