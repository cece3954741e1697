"""Statistical power: the flights needed to detect an effect, the smallest effect the flights at
hand detect, and a Monte Carlo check of both against resampled campaigns.

An effect is a ratio of geometric means, ``100 (a / b - 1)`` [%], i.e. a shift ``delta =
log(1 + effect / 100)`` of the log metric, as :func:`flightlab.analysis.stats.compare_paired`
states it. From observed per-run metrics:

- **paired t-test**: the standard deviation ``s`` of the paired log-ratios; power at n pairs
  from the noncentral t with n - 1 degrees of freedom and noncentrality ``delta sqrt(n) / s``;
- **Wilcoxon signed-rank test**: the observed log-ratios, centred and shifted by ``delta``; the
  statistic's mean and variance under that alternative from the probabilities of a pair's and
  of two pairs' Walsh averages being positive (Lehmann's U-statistic moments, estimated from
  the data), against its normal null;
- **unpaired (Welch) t-test**: each group's standard deviation of the log metric; n runs per
  group, noncentrality ``delta / sqrt((s_a^2 + s_b^2) / n)``, Welch-Satterthwaite degrees of
  freedom.

Every test is two-sided at :data:`~flightlab.analysis.stats.ALPHA`. The Monte Carlo resamples
campaigns of n pairs with replacement from the observed, centred and shifted log-ratios and
counts how often each paired test rejects.
"""
from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy import optimize, stats

from flightlab.analysis.stats import ALPHA, EQUIVALENCE_MARGIN

MAX_FLIGHTS = 100_000
"""Largest count searched: an effect that needs more is reported as out of reach (None)."""

TOLERANCE_POINTS = 3.0
"""The least tolerance of the Monte Carlo check [percentage points]; it widens to 2.5 Monte
Carlo standard errors when those are larger."""


def log_effect(percent: float) -> float:
    """The shift of the log metric of an effect given in percent."""
    return float(np.log1p(percent / 100.0))


def paired_t_power(delta: float, sd: float, n: int, alpha: float = ALPHA) -> float:
    """Power of the two-sided paired t-test at n pairs (log-ratio shift ``delta``, its SD ``sd``)."""
    if n < 2:
        return 0.0
    return _t_power(abs(delta) * np.sqrt(n) / sd, n - 1, alpha)


def welch_power(delta: float, sd_a: float, sd_b: float, n: int, alpha: float = ALPHA) -> float:
    """Power of the two-sided Welch t-test at n runs per group (standard deviations of the log metric)."""
    if n < 2:
        return 0.0
    va, vb = sd_a**2 / n, sd_b**2 / n
    df = (va + vb) ** 2 / (va**2 / (n - 1) + vb**2 / (n - 1))
    return _t_power(abs(delta) / np.sqrt(va + vb), df, alpha)


def _t_power(nc: float, df: float, alpha: float) -> float:
    """P(|T| > t_crit) for T noncentral t with noncentrality ``nc`` >= 0 (1 where it is too far
    out for the distribution's numerics)."""
    crit = stats.t.ppf(1.0 - alpha / 2.0, df)
    value = float(stats.nct.sf(crit, df, nc) + stats.nct.cdf(-crit, df, nc))
    return value if np.isfinite(value) else 1.0


def equivalence_power(sd: float, n: int, delta: float = 0.0, alpha: float = ALPHA) -> float:
    """Power of the paired TOST (the mean log-ratio within ±log(1 + EQUIVALENCE_MARGIN)) at n
    pairs when the true shift is ``delta``: P(both one-sided t-tests reject), approximated as
    the sum of each one's power minus 1 (floored at 0)."""
    if n < 2:
        return 0.0
    df, se, bound = n - 1, sd / np.sqrt(n), float(np.log1p(EQUIVALENCE_MARGIN))
    crit = stats.t.ppf(1.0 - alpha, df)
    low = stats.nct.sf(crit, df, (delta + bound) / se)
    high = stats.nct.cdf(-crit, df, (delta - bound) / se)
    value = float(low + high - 1.0)
    return max(0.0, value) if np.isfinite(value) else 1.0


@dataclass(frozen=True)
class WalshMoments:
    """The probabilities that fix the signed-rank statistic's mean and variance under an alternative.

    ``p1 = P(D > 0)``, ``p2 = P(D1 + D2 > 0)``, ``p3 = P(D1 > 0, D1 + D2 > 0)``,
    ``p4 = P(D1 + D2 > 0, D1 + D3 > 0)`` for independent paired differences D.
    """

    p1: float
    p2: float
    p3: float
    p4: float

    @classmethod
    def of(cls, d: np.ndarray) -> WalshMoments:
        """Estimated from a sample (U-statistics over distinct observations)."""
        d = np.asarray(d, dtype=float)
        m = len(d)
        positive = (d[:, None] + d[None, :]) > 0
        np.fill_diagonal(positive, False)
        pairs = m * (m - 1)
        p2 = positive.sum() / pairs
        p3 = float(((d > 0)[:, None] & positive).sum() / pairs)
        row = positive.sum(axis=1)
        p4 = float(np.sum(row * (row - 1)) / (m * (m - 1) * (m - 2)))
        return cls(float(np.mean(d > 0)), float(p2), p3, p4)


def signed_rank_curve(d: np.ndarray, delta: float, alpha: float = ALPHA) -> Callable[[int], float]:
    """Power of the two-sided Wilcoxon signed-rank test as a function of the pairs n, for the
    observed paired log-ratios ``d`` centred and shifted by ``delta`` (see the module docstring);
    the moments are estimated once."""
    shifted = np.asarray(d, float) - np.mean(d) + abs(delta)
    w = WalshMoments.of(shifted)
    z = stats.norm.ppf(1.0 - alpha / 2.0)

    def power(n: int) -> float:
        if n < 2:
            return 0.0
        mean = n * w.p1 + n * (n - 1) / 2.0 * w.p2
        var = (n * w.p1 * (1 - w.p1) + n * (n - 1) / 2.0 * w.p2 * (1 - w.p2) + 2.0 * n * (n - 1) * (w.p3 - w.p1 * w.p2)
               + n * (n - 1) * (n - 2) * (w.p4 - w.p2**2))
        mean0, sd0 = n * (n + 1) / 4.0, np.sqrt(n * (n + 1) * (2 * n + 1) / 24.0)
        sd = np.sqrt(max(var, 1e-12))
        return float(stats.norm.sf((mean0 + z * sd0 - mean) / sd) + stats.norm.cdf((mean0 - z * sd0 - mean) / sd))

    return power


def signed_rank_power(d: np.ndarray, delta: float, n: int, alpha: float = ALPHA) -> float:
    """Power of the two-sided Wilcoxon signed-rank test at n pairs (:func:`signed_rank_curve`)."""
    return signed_rank_curve(d, delta, alpha)(n)


def flights_needed(power: Callable[[int], float], target: float, most: int = MAX_FLIGHTS) -> int | None:
    """The smallest n in 2..``most`` with ``power(n) >= target`` (None if ``power(most)`` falls
    short); ``power`` is taken as non-decreasing in n."""
    if power(most) < target:
        return None
    low, high = 2, 2
    while power(high) < target:
        low, high = high, min(high * 2, most)
    while low < high:      # power(high) >= target; the smallest such n in [low, high]
        mid = (low + high) // 2
        if power(mid) >= target:
            high = mid
        else:
            low = mid + 1
    return high


def t_test_flights(effect: float, sd: float, paired: bool, power: float = 0.8, alpha: float = ALPHA) -> float:
    """Flights needed for the two-sided t-test to detect a shift ``effect`` of the log metric with
    probability ``power``: pairs (paired t, ``sd`` of the within-pair differences) or runs per
    group (Welch, ``sd`` within each group); ``inf`` for a zero effect or one out of reach."""
    if effect == 0.0 or not np.isfinite(effect) or not np.isfinite(sd) or sd <= 0.0:
        return float("inf")
    curve = ((lambda n: paired_t_power(effect, sd, n, alpha)) if paired
             else (lambda n: welch_power(effect, sd, sd, n, alpha)))
    n = flights_needed(curve, power)
    return float("inf") if n is None else float(n)


def flights_needed_sd(ratio: float, paired: bool, correlation: float = 0.0, power: float = 0.8,
                      alpha: float = ALPHA) -> float:
    """Flights needed to detect a ratio of standard deviations ``ratio`` with probability ``power``
    at level ``alpha`` (two-sided).

    Paired (Pitman-Morgan, n pairs whose values correlate by ``correlation``): the test's
    correlation is ``rho = (k^2 - 1) / sqrt((k^2 + 1)^2 - 4 k^2 c^2)`` (k = ``ratio``, c =
    ``correlation``), detected by Fisher's z: ``n = ((z_{1-alpha/2} + z_power) / atanh(rho))^2 + 3``.
    Unpaired (runs per group): the log of a sample variance is nearly normal with variance
    2 / (n - 1), so ``n = ((z_{1-alpha/2} + z_power) / ln k)^2 + 1``. At least 3; ``inf`` for k = 1.
    """
    if ratio <= 0.0 or ratio == 1.0 or not np.isfinite(ratio):
        return float("inf")
    z = stats.norm.ppf(1.0 - alpha / 2.0) + stats.norm.ppf(power)
    k2 = ratio * ratio
    if paired:
        rho = min((k2 - 1.0) / np.sqrt((k2 + 1.0) ** 2 - 4.0 * k2 * correlation**2), 1.0 - 1e-12)
        n = (z / np.arctanh(abs(rho))) ** 2 + 3.0
    else:
        n = (z / np.log(ratio)) ** 2 + 1.0
    return float(max(3, int(np.ceil(n - 1e-9))))


def smallest_effect(power: Callable[[float], float], target: float) -> float | None:
    """The smallest effect [%] whose ``power(delta)`` reaches ``target`` (None if none up to +900 %)."""
    top = log_effect(900.0)
    if power(top) < target:
        return None
    delta = optimize.brentq(lambda x: power(x) - target, 1e-9, top, xtol=1e-6)
    return 100.0 * float(np.expm1(delta))


@dataclass(frozen=True)
class PowerRow:
    """Flights needed for one metric and effect.

    Attributes
    ----------
    metric : str
    effect : float
        The effect to detect [%].
    pairs : int
        Pairs (or runs per group) at hand.
    sd_paired : float
        SD of the paired log-ratios.
    sd_a, sd_b : float
        SD of each group's log metric.
    paired_t, signed_rank, unpaired : dict or None
        ``{power: flights needed}`` at 80 and 90 % (pairs; runs per controller for unpaired; None
        when out of reach), and ``smallest`` (the smallest effect [%] detectable at 80 % with the
        flights at hand); the paired ones are None for unpaired runs.
    equivalence : dict or None
        ``{power: pairs needed}`` for the paired TOST to show equivalence within the margin when
        the true effect is 0 (None for unpaired runs).
    """

    metric: str
    effect: float
    pairs: int
    sd_paired: float
    sd_a: float
    sd_b: float
    paired_t: dict | None
    signed_rank: dict | None
    unpaired: dict
    equivalence: dict | None = None


POWERS = (0.8, 0.9)


def power_table(metric: str, a: np.ndarray, b: np.ndarray, effect: float, paired: bool = True,
                at_hand: int | None = None) -> PowerRow:
    """Flights needed to detect ``effect`` [%] from runs of two groups (positive values; ``a[i]``
    pairs with ``b[i]`` when ``paired``, else only the unpaired figures are given); the smallest
    detectable effect is for ``at_hand`` pairs (default: as many as given)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    sd_a, sd_b = (float(np.std(np.log(v), ddof=1)) for v in (a, b))
    delta, n = log_effect(effect), at_hand or min(len(a), len(b))
    tests = {"unpaired": (lambda k: welch_power(delta, sd_a, sd_b, k), lambda x: welch_power(x, sd_a, sd_b, n))}
    sd = float("nan")
    if paired:
        d = np.log(a / b)
        sd = float(np.std(d, ddof=1))
        tests["paired_t"] = (lambda k: paired_t_power(delta, sd, k), lambda x: paired_t_power(x, sd, n))
        tests["signed_rank"] = (signed_rank_curve(d, delta), lambda x: signed_rank_power(d, x, n))
    out = {name: {**{p: flights_needed(power_at, p) for p in POWERS}, "smallest": smallest_effect(power_of, 0.8)}
           for name, (power_at, power_of) in tests.items()}
    equivalence = {p: flights_needed(lambda k: equivalence_power(sd, k), p) for p in POWERS} if paired else None
    return PowerRow(metric, effect, n, sd, sd_a, sd_b, out.get("paired_t"), out.get("signed_rank"), out["unpaired"],
                    equivalence)


@dataclass(frozen=True)
class PowerCheck:
    """The analytic power at n pairs against the Monte Carlo rejection rate, for one test and effect."""

    test: str
    effect: float
    n: int
    analytic: float
    monte_carlo: float
    standard_error: float
    campaigns: int
    resampled_n: int | None = None
    """The pairs the resampled campaigns need for the target power: the smallest n up to 2 x
    :attr:`n` whose Monte Carlo rejection rate reaches it (None: more than that). It assumes
    only that the observed pairs stand for the population, not a normal distribution."""

    @property
    def tolerance(self) -> float:
        """max(3 points, 2.5 Monte Carlo standard errors) [fraction]."""
        return max(TOLERANCE_POINTS / 100.0, 2.5 * self.standard_error)

    @property
    def agrees(self) -> bool:
        return abs(self.analytic - self.monte_carlo) <= self.tolerance


def rejection_rates(d: np.ndarray, delta: float, n: int, campaigns: int, seed: int = 0,
                    alpha: float = ALPHA) -> tuple[float, float]:
    """Rejection rates of the paired t and the signed-rank test over ``campaigns`` campaigns of n
    pairs resampled from the centred log-ratios ``d`` shifted by ``delta``."""
    shifted = np.asarray(d, float) - np.mean(d) + delta
    rng = np.random.default_rng(seed)
    x = shifted[rng.integers(0, len(shifted), (campaigns, n))]
    with np.errstate(divide="ignore", invalid="ignore"):  # n equal draws: no spread (rejects unless 0 / 0)
        t = x.mean(axis=1) / (x.std(axis=1, ddof=1) / np.sqrt(n))
    t_rate = float(np.mean(2.0 * stats.t.sf(np.abs(t), n - 1) < alpha))
    rank = stats.wilcoxon(x, axis=1, method="approx", correction=False, zero_method="wilcox").pvalue
    return t_rate, float(np.mean(rank < alpha))


def power_check(d: np.ndarray, effects: list[float], campaigns: int = 2000, target: float = 0.8,
                seed: int = 0) -> list[PowerCheck]:
    """For each effect [%] and each paired test: n = the flights needed for ``target`` power, the
    analytic power at n, and the Monte Carlo rejection rate at n over ``campaigns`` resampled
    campaigns."""
    d = np.asarray(d, float)
    sd = float(np.std(d, ddof=1))
    out = []
    for i, effect in enumerate(effects):
        delta = log_effect(effect)
        tests = {"paired t-test": lambda k: paired_t_power(delta, sd, k),
                 "Wilcoxon signed-rank": signed_rank_curve(d, delta)}
        for j, (test, power) in enumerate(tests.items()):
            n = flights_needed(power, target)
            if n is None:
                continue
            rate_at = functools.partial(_rejection_rate, d, delta, campaigns=campaigns, seed=seed + 2 * i + j, test=j)
            rate = rate_at(n)
            out.append(PowerCheck(test, effect, n, power(n), rate, float(np.sqrt(rate * (1 - rate) / campaigns)),
                                  campaigns, flights_needed(rate_at, target, 2 * n)))
    return out


def _rejection_rate(d: np.ndarray, delta: float, n: int, campaigns: int, seed: int, test: int) -> float:
    """:func:`rejection_rates` of one test (0: paired t, 1: signed-rank)."""
    return rejection_rates(d, delta, n, campaigns, seed)[test] if n >= 2 else 0.0
