"""Power: the analytic flights-needed figures against published values and against a Monte
Carlo of resampled campaigns of 200 simulated pairs (tests/data/power_pairs.csv, written by
``python bench/bench_study.py --pairs``)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from flightlab.analysis.power import (flights_needed, log_effect, paired_t_power, power_check, power_table,
                                      signed_rank_curve, signed_rank_power, smallest_effect, welch_power)

PAIRS = Path(__file__).parent / "data" / "power_pairs.csv"


def test_t_powers_match_published_values():
    # R: power.t.test(n = 20, delta = 0.5, sd = 1, type = "paired") -> 0.5644829; R counts the upper
    # tail only (strict = FALSE), the lower tail adds 2e-5
    assert 0.5644829 < paired_t_power(0.5, 1.0, 20) < 0.5644829 + 5e-5
    # R: power.t.test(n = 20, delta = 1, sd = 1) (two-sample, equal variances: Welch's df is 38) -> 0.8689528
    assert welch_power(1.0, 1.0, 1.0, 20) == pytest.approx(0.8689528, abs=1e-6)


def test_flights_needed_is_the_smallest_count_reaching_the_power():
    for sd in (0.05, 0.14, 0.37):
        power = lambda n: paired_t_power(log_effect(8.2), sd, n)  # noqa: E731
        n = flights_needed(power, 0.8)
        assert power(n) >= 0.8 > power(n - 1)
    assert flights_needed(lambda n: 0.0, 0.8) is None
    effect = smallest_effect(lambda x: paired_t_power(x, 0.14, 20), 0.8)
    assert paired_t_power(log_effect(effect), 0.14, 20) == pytest.approx(0.8, abs=1e-4)


def test_signed_rank_needs_pi_over_3_more_pairs_for_normal_differences():
    """For symmetric normal differences the signed-rank test has size alpha, and it needs about
    pi / 3 times the t-test's pairs (its asymptotic efficiency 3 / pi)."""
    d = np.random.default_rng(0).normal(0.0, 0.1, 3000)
    d = np.concatenate([d, -d])
    assert signed_rank_power(d, 0.0, 40) == pytest.approx(0.05, abs=1e-3)
    delta = log_effect(0.5)
    n_t = flights_needed(lambda n: paired_t_power(delta, float(np.std(d, ddof=1)), n), 0.8)
    n_rank = flights_needed(signed_rank_curve(d, delta), 0.8)
    assert n_rank / n_t == pytest.approx(np.pi / 3, abs=0.015)


@pytest.fixture(scope="module")
def pairs() -> pd.DataFrame:
    frame = pd.read_csv(PAIRS)
    assert len(frame) == 200
    return frame[~frame.crashed_a & ~frame.crashed_b]


@pytest.mark.parametrize("column", ["iae_true_x", "iae_true_z"])
def test_analytic_power_agrees_with_monte_carlo_of_simulated_campaigns(pairs, column):
    """At the pairs needed for 80 % power, at three effect sizes, each paired test's Monte Carlo
    rejection rate (2000 campaigns resampled from the simulated pairs) is within max(3 points,
    2.5 Monte Carlo standard errors) of the analytic power."""
    d = np.log(pairs[f"{column}_a"] / pairs[f"{column}_b"]).to_numpy()
    checks = power_check(d, [5.0, 8.2, 15.0], campaigns=2000)
    assert len(checks) == 6 and {c.test for c in checks} == {"paired t-test", "Wilcoxon signed-rank"}
    for c in checks:
        assert c.n >= 9 and c.analytic >= 0.8
        assert c.agrees, (c.test, c.effect, c.n, c.analytic, c.monte_carlo, c.tolerance)
        assert abs(c.resampled_n - c.n) <= 0.1 * c.n, (c.test, c.effect, c.n, c.resampled_n)
    # more effect, fewer pairs
    t = [c.n for c in checks if c.test == "paired t-test"]
    assert t == sorted(t, reverse=True)


def test_where_rates_disagree_the_analytic_count_errs_on_the_side_of_more_flights(pairs):
    """True-state y: log-ratios with an excess kurtosis of 4, effects needing 4-15 pairs. The
    rejection rates at the analytic n disagree by up to 6 points (the normal approximations are
    rough for heavy tails at few pairs), yet the analytic count is never below the pairs the
    resampled campaigns need, and at most 2 above (15 against 13 at 5 %)."""
    d = np.log(pairs["iae_true_y_a"] / pairs["iae_true_y_b"]).to_numpy()
    checks = power_check(d, [5.0, 8.2, 15.0], campaigns=2000)
    assert len(checks) == 6 and not all(c.agrees for c in checks)  # the disagreement is real
    for c in checks:
        assert c.monte_carlo >= c.analytic - c.tolerance  # never too few flights
        assert 0 <= c.n - c.resampled_n <= 2, (c.test, c.effect, c.n, c.resampled_n)


def test_paired_campaign_needs_fewer_flights_than_an_unpaired_one(pairs):
    row = power_table("IAE x", pairs.iae_true_x_a.to_numpy(), pairs.iae_true_x_b.to_numpy(), 8.2)
    assert row.pairs == 200 and row.sd_paired < min(row.sd_a, row.sd_b)
    assert row.paired_t[0.8] < row.unpaired[0.8] and row.paired_t[0.8] < row.paired_t[0.9]
    assert row.paired_t["smallest"] < 8.2   # 200 pairs detect less than the paper's difference
    unpaired = power_table("IAE x", pairs.iae_true_x_a.to_numpy(), pairs.iae_true_x_b.to_numpy(), 8.2, paired=False)
    assert unpaired.paired_t is None and unpaired.unpaired == row.unpaired


def test_equivalence_needs_about_61_pairs_in_true_state_x(pairs):
    """TOST within ±5 % at no true difference: (z_0.05 + z_0.10)^2 (s / log 1.05)^2 pairs, about 61
    for the sample campaign's true-state x spread (s = 0.128) and more the larger s."""
    from flightlab.analysis.power import equivalence_power

    n = flights_needed(lambda k: equivalence_power(0.128, k), 0.8)
    assert 58 <= n <= 64
    assert equivalence_power(0.128, n) >= 0.8 > equivalence_power(0.128, n - 1)
    assert flights_needed(lambda k: equivalence_power(0.2, k), 0.8) > n
    # a true difference at the margin is never shown equivalent more often than alpha
    assert equivalence_power(0.128, 500, delta=np.log(1.05)) <= 0.05 + 1e-9


def test_power_section_of_a_comparison_report(pairs):
    """Two paired groups of runs: one row per metric with the paired, rank and unpaired figures;
    one group, or unpaired runs without IAE, give no section."""
    from flightlab.report.power_section import power_html

    head = pairs.head(30)
    runs = pd.concat([pd.DataFrame({"group": g, "pair_key": "flightlab_pair_id", "pair_id": head.seed.astype(str),
                                    "iae_paper_x": head[f"iae_est_x_{s}"], "true_iae_paper_x": head[f"iae_true_x_{s}"]})
                      for g, s in (("bs-smc", "a"), ("pd", "b"))])
    html = power_html(runs)
    assert html.count("<tr><td class='name'>IAE") == 2 and "paired: run i of both groups" in html
    row = power_table("x", head.iae_true_x_a.to_numpy(), head.iae_true_x_b.to_numpy(), 8.2)
    assert f"<td>{row.paired_t[0.8]} / {row.paired_t[0.9]}</td>" in html
    assert power_html(runs[runs.group == "pd"]) == ""
