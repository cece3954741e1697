"""Two-group statistics on per-run metrics: paired and unpaired tests, effect sizes with
confidence intervals, equivalence (TOST), Holm's correction, bootstrap CIs of a sigma ratio, the
Pitman-Morgan test of paired variances, and the flights a test needs for a given power.

Pure functions on arrays; :mod:`flightlab.analysis.findings` applies them to an analysis.
Effects are stated for group ``a`` against group ``b``; swapping the groups mirrors every
number exactly (differences change sign, ratios invert), including the bootstrap, whose
random stream is seeded from the data rather than from the order of the groups.
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np
from scipy import stats

ALPHA = 0.05
"""Significance level of every test, and 1 - confidence of every interval."""

EQUIVALENCE_MARGIN = 0.05
"""TOST margin, fixed before any data is seen: two groups are equivalent when the ratio of
their (geometric) mean metric lies within [1/1.05, 1.05] with 1 - ALPHA confidence."""

BOOTSTRAP_RESAMPLES = 10_000
"""Resamples of every bootstrap interval."""

BOOTSTRAP_ROWS = 500
"""Resamples drawn and evaluated at once: bounds a bootstrap's memory for many runs. The result
does not depend on it: the generators' streams are consumed in the same order, and each
resample's statistic is computed on its own row."""


def _row_mean(values: np.ndarray) -> np.ndarray:
    return values.mean(axis=1)


def _row_std(values: np.ndarray) -> np.ndarray:
    return np.std(values, axis=1, ddof=1)


def _bootstrap_ratio(statistic, a: np.ndarray, b: np.ndarray, rng_a: np.random.Generator,
                     rng_b: np.random.Generator | None) -> np.ndarray:
    """``statistic(a[i]) / statistic(b[j])`` for :data:`BOOTSTRAP_RESAMPLES` resamples: ``i`` drawn
    from ``rng_a``, ``j`` from ``rng_b``, or ``j = i`` (pairs) when ``rng_b`` is None."""
    out = []
    for start in range(0, BOOTSTRAP_RESAMPLES, BOOTSTRAP_ROWS):
        rows = min(BOOTSTRAP_ROWS, BOOTSTRAP_RESAMPLES - start)
        ia = rng_a.integers(0, len(a), (rows, len(a)))
        ib = ia if rng_b is None else rng_b.integers(0, len(b), (rows, len(b)))
        with np.errstate(divide="ignore", invalid="ignore"):
            out.append(statistic(a[ia]) / statistic(b[ib]))
    return np.concatenate(out)


@dataclass(frozen=True)
class Interval:
    """An estimate with its confidence interval."""

    estimate: float
    low: float
    high: float


@dataclass(frozen=True)
class GroupComparison:
    """Group ``a`` against group ``b`` on one metric.

    Attributes
    ----------
    paired : bool
    test, rank_test : str
        Names of the mean test (paired t or Welch) and the rank test (Wilcoxon signed-rank or
        Mann-Whitney U) that applied.
    p, rank_p : float
        Their two-sided p-values.
    welch_p, mannwhitney_p : float
        The unpaired tests, for reference (they ignore the pairing when there is one).
    difference : Interval
        Hodges-Lehmann estimate of a - b (median of the paired differences' Walsh averages, or
        of all pairwise differences), with its distribution-free 95 % CI.
    percent : Interval
        100 (ratio - 1) for the ratio a/b of geometric means, with its 95 % CI (t interval of
        the mean (paired) log-ratio; a bootstrap over pairs or runs if a value is not positive).
    tost_p : float
        p-value of the two one-sided tests of equivalence within :data:`EQUIVALENCE_MARGIN`.
    """

    paired: bool
    test: str
    p: float
    rank_test: str
    rank_p: float
    welch_p: float
    mannwhitney_p: float
    difference: Interval
    percent: Interval
    tost_p: float


def holm(pvalues) -> np.ndarray:
    """Holm step-down adjusted p-values; NaN entries stay NaN and do not count."""
    p = np.asarray(pvalues, dtype=float)
    out = np.full(p.shape, np.nan)
    ok = np.flatnonzero(np.isfinite(p))
    order = ok[np.argsort(p[ok], kind="stable")]
    m = len(order)
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * p[i]))
        out[i] = running
    return out


def benjamini_hochberg(pvalues) -> np.ndarray:
    """Benjamini-Hochberg step-up adjusted p-values (false discovery rate); NaN entries stay NaN
    and do not count."""
    p = np.asarray(pvalues, dtype=float)
    out = np.full(p.shape, np.nan)
    ok = np.flatnonzero(np.isfinite(p))
    order = ok[np.argsort(p[ok], kind="stable")]
    m = len(order)
    running = 1.0
    for rank in range(m - 1, -1, -1):
        i = order[rank]
        running = min(running, m * p[i] / (rank + 1))
        out[i] = running
    return out


def _signed_rank_cdf(n: int) -> np.ndarray:
    """P(T <= t) for t = 0 .. n(n+1)/2 of the Wilcoxon signed-rank statistic (no ties)."""
    counts = np.zeros(n * (n + 1) // 2 + 1)
    counts[0] = 1.0
    for k in range(1, n + 1):
        counts[k:] = counts[k:] + counts[:-k].copy()
    return np.cumsum(counts) / 2.0**n


def _walsh_interval(d: np.ndarray, confidence: float) -> Interval:
    """Hodges-Lehmann estimate of the centre of ``d`` with the CI from the signed-rank law."""
    i, j = np.triu_indices(len(d))
    walsh = np.sort((d[i] + d[j]) / 2.0)
    cdf = _signed_rank_cdf(len(d))
    k = int(np.searchsorted(cdf, (1.0 - confidence) / 2.0, side="right"))  # P(T <= k-1) <= alpha/2
    if k == 0:  # too few pairs for this confidence: the interval is unbounded
        return Interval(float(np.median(walsh)), -np.inf, np.inf)
    return Interval(float(np.median(walsh)), float(walsh[k - 1]), float(walsh[len(walsh) - k]))


def _shift_interval(a: np.ndarray, b: np.ndarray, confidence: float) -> Interval:
    """Two-sample Hodges-Lehmann shift a - b with the Mann-Whitney (normal approximation) CI."""
    diffs = np.sort(np.subtract.outer(a, b).ravel())
    m, n = len(a), len(b)
    z = stats.norm.ppf(0.5 + confidence / 2.0)
    k = int(np.floor(m * n / 2.0 - z * np.sqrt(m * n * (m + n + 1) / 12.0)))
    centre = float(np.median(diffs))
    if k < 1:
        return Interval(centre, -np.inf, np.inf)
    return Interval(centre, float(diffs[k - 1]), float(diffs[len(diffs) - k]))


def _rng_for(*arrays: np.ndarray) -> np.random.Generator:
    """A generator seeded from the data, independent of the order of ``arrays``."""
    digests = sorted(hashlib.sha256(np.ascontiguousarray(x, dtype=float).tobytes()).digest() for x in arrays)
    return np.random.default_rng(int.from_bytes(hashlib.sha256(b"".join(digests)).digest()[:8], "little"))


def _percentile_interval(estimate: float, samples: np.ndarray, confidence: float) -> Interval:
    """Percentile interval from the k-th smallest and k-th largest sample (symmetric order
    statistics, so that the interval of 1/x is exactly the inverted interval of x)."""
    s = np.sort(samples)
    k = int(np.floor(len(s) * (1.0 - confidence) / 2.0))
    return Interval(float(estimate), float(s[k]), float(s[len(s) - 1 - k]))


def _t_interval(mean: float, se: float, dof: float, confidence: float) -> tuple[float, float]:
    if se == 0.0:
        return mean, mean
    half = float(stats.t.ppf(0.5 + confidence / 2.0, dof)) * se
    return mean - half, mean + half


def _percent(log_ratio: float, lo: float, hi: float) -> Interval:
    return Interval(*(100.0 * float(np.expm1(v)) for v in (log_ratio, lo, hi)))


def _tost_p(mean: float, se: float, dof: float) -> float:
    """Two one-sided t tests of abs(mean) < log(1 + margin) on the log scale."""
    bound = np.log1p(EQUIVALENCE_MARGIN)
    if se == 0.0:
        return 0.0 if abs(mean) < bound else 1.0
    p_low = stats.t.sf((mean + bound) / se, dof)
    p_high = stats.t.cdf((mean - bound) / se, dof)
    return float(max(p_low, p_high))


def _t_test_p(mean: float, se: float, dof: float) -> float:
    if se == 0.0:
        return 1.0 if mean == 0.0 else 0.0
    return float(2.0 * stats.t.sf(abs(mean) / se, dof))


def _welch(a: np.ndarray, b: np.ndarray) -> tuple[float, float, float]:
    """Mean difference, its standard error and the Welch-Satterthwaite degrees of freedom."""
    va, vb = np.var(a, ddof=1) / len(a), np.var(b, ddof=1) / len(b)
    se = float(np.sqrt(va + vb))
    dof = float((va + vb) ** 2 / (va**2 / (len(a) - 1) + vb**2 / (len(b) - 1))) if se > 0 else 1.0
    return float(np.mean(a) - np.mean(b)), se, dof


def _unpaired_reference(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    mean, se, dof = _welch(a, b)
    mw = float(stats.mannwhitneyu(a, b, alternative="two-sided").pvalue)
    return _t_test_p(mean, se, dof), mw


def compare_paired(a, b, confidence: float = 1.0 - ALPHA) -> GroupComparison:
    """Paired t-test and Wilcoxon signed-rank test of a against b (a[i] pairs with b[i]).

    Parameters
    ----------
    a, b : array_like, shape (n,), n >= 2
        The metric of run i of each group.
    confidence : float
        Of the intervals.
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    d = a - b
    n = len(d)
    se = float(np.std(d, ddof=1) / np.sqrt(n))
    p = _t_test_p(float(np.mean(d)), se, n - 1)
    rank_p = 1.0 if not np.any(d) else float(stats.wilcoxon(a, b, alternative="two-sided").pvalue)
    if np.all(a > 0) and np.all(b > 0):
        r = np.log(a / b)
        r_mean, r_se = float(np.mean(r)), float(np.std(r, ddof=1) / np.sqrt(n))
        percent = _percent(r_mean, *_t_interval(r_mean, r_se, n - 1, confidence))
        tost = _tost_p(r_mean, r_se, n - 1)
    else:
        ratios = _bootstrap_ratio(_row_mean, a, b, _rng_for(np.sort(np.concatenate([a, b]))), None)
        percent = _percent_from_ratio(a.mean() / b.mean(), ratios, confidence)
        tost = np.nan
    welch_p, mw_p = _unpaired_reference(a, b)
    return GroupComparison(True, "paired t-test", p, "Wilcoxon signed-rank", rank_p, welch_p, mw_p,
                           _walsh_interval(d, confidence), percent, tost)


def _percent_from_ratio(ratio: float, samples: np.ndarray, confidence: float) -> Interval:
    iv = _percentile_interval(ratio, samples, confidence)
    return Interval(100.0 * (iv.estimate - 1.0), 100.0 * (iv.low - 1.0), 100.0 * (iv.high - 1.0))


def compare_unpaired(a, b, confidence: float = 1.0 - ALPHA) -> GroupComparison:
    """Welch t-test and Mann-Whitney U test of a against b (independent runs, n >= 2 each)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    welch_p, mw_p = _unpaired_reference(a, b)
    if np.all(a > 0) and np.all(b > 0):
        mean, se, dof = _welch(np.log(a), np.log(b))
        percent = _percent(mean, *_t_interval(mean, se, dof, confidence))
        tost = _tost_p(mean, se, dof)
    else:
        percent = _percent_from_ratio(a.mean() / b.mean(), _bootstrap_ratio(_row_mean, a, b, _rng_for(a), _rng_for(b)),
                                      confidence)
        tost = np.nan
    return GroupComparison(False, "Welch t-test", welch_p, "Mann-Whitney U", mw_p, welch_p, mw_p,
                           _shift_interval(a, b, confidence), percent, tost)


def sigma_ratio(a, b, paired: bool, confidence: float = 1.0 - ALPHA) -> Interval:
    """Ratio of the standard deviations across runs, std(a) / std(b), with a percentile
    bootstrap CI (resampling pairs when paired, else each group's runs)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    estimate = float(np.std(a, ddof=1) / np.std(b, ddof=1))
    if paired:
        samples = _bootstrap_ratio(_row_std, a, b, _rng_for(np.sort(np.concatenate([a, b]))), None)
    else:
        samples = _bootstrap_ratio(_row_std, a, b, _rng_for(a), _rng_for(b))
    samples = samples[np.isfinite(samples)]
    if len(samples) == 0:
        return Interval(estimate, np.nan, np.nan)
    return _percentile_interval(estimate, samples, confidence)


@dataclass(frozen=True)
class VarianceTest:
    """Pitman-Morgan test of equal variances of paired samples.

    Attributes
    ----------
    ratio : float
        std(a) / std(b).
    correlation : float
        Pearson correlation of the sums a + b and the differences a - b (0 when the variances
        are equal: cov(a + b, a - b) = var(a) - var(b)).
    t : float
        ``r sqrt((n - 2) / (1 - r^2))``, t-distributed with n - 2 degrees of freedom under equal variances.
    p : float
        Two-sided p-value.
    """

    ratio: float
    correlation: float
    t: float
    p: float


def pitman_morgan(a, b) -> VarianceTest:
    """Pitman-Morgan test of var(a) = var(b) for paired samples (a[i] pairs with b[i], n >= 3).

    The test of zero correlation between a + b and a - b (Pitman 1939, Morgan 1939); unlike an F
    test it allows for the correlation within pairs, and unlike a percentile bootstrap at small n
    it holds its level (it is exact for bivariate normal pairs).
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    n = len(a)
    ratio = float(np.std(a, ddof=1) / np.std(b, ddof=1))
    s, d = a + b, a - b
    if np.std(s) == 0.0 or np.std(d) == 0.0:
        return VarianceTest(ratio, 0.0, 0.0, 1.0)
    r = float(np.clip(np.corrcoef(s, d)[0, 1], -1.0, 1.0))
    if abs(r) == 1.0:
        return VarianceTest(ratio, r, float(np.copysign(np.inf, r)), 0.0)
    t = r * np.sqrt((n - 2) / (1.0 - r * r))
    return VarianceTest(ratio, r, float(t), float(2.0 * stats.t.sf(abs(t), n - 2)))


# -- airframes as a blocking factor -------------------------------------------------------------

@dataclass(frozen=True)
class AirframeComparison:
    """Group ``a`` against group ``b`` on one metric, runs paired within K airframes.

    Attributes
    ----------
    airframes : int
        K, the airframes with at least one pair.
    pairs : int
        N, the pairs over all airframes.
    difference : Interval
        The mean over airframes of the airframe-mean differences a - b, with its t interval
        (df = K - 1): the effect on a new airframe of the same design.
    p : float
        The primary test: paired t-test on the K airframe-mean differences (df = K - 1).
    pooled_p : float
        The pooled within-airframe test (df = N - K): the effect on these airframes only
        (NaN with one pair per airframe).
    pooled_dof : int
    per_airframe : ndarray (K,)
        The airframe-mean differences a - b, in airframe order.
    percent : ndarray (K,)
        Per airframe, 100 (mean a / mean b - 1) [%].
    spread : Interval
        The airframe x controller standard deviation: the SD of the airframe-specific effect
        a - b beyond the run-to-run noise (one-way random-effects ANOVA on the pair differences,
        method of moments), with the interval of Graybill's variance-ratio CI scaled by the
        within-airframe variance (approximate, slightly conservative: 97 % coverage measured for
        a 95 % interval at 5 airframes x 4 pairs); NaN with one pair per airframe.
    """

    airframes: int
    pairs: int
    difference: Interval
    p: float
    pooled_p: float
    pooled_dof: int
    per_airframe: np.ndarray
    percent: np.ndarray
    spread: Interval


def compare_airframes(a, b, airframe, confidence: float = 1.0 - ALPHA) -> AirframeComparison:
    """Compare a against b with airframe as a blocking factor (a[i] pairs with b[i], both flown
    by ``airframe[i]``; at least two airframes).

    Parameters
    ----------
    a, b : array_like, shape (n,)
        The metric of pair i in each group.
    airframe : array_like, shape (n,)
        The airframe of pair i (any labels).
    confidence : float
        Of the intervals.
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    labels, index = np.unique(np.asarray(airframe), return_inverse=True)
    k, n = len(labels), len(a)
    if k < 2:
        raise ValueError("a blocked comparison needs at least two airframes")
    d = a - b
    counts = np.bincount(index, minlength=k).astype(float)
    means = np.bincount(index, weights=d, minlength=k) / counts
    centre = float(np.mean(means))
    se = float(np.std(means, ddof=1) / np.sqrt(k))
    p = _t_test_p(centre, se, k - 1)
    difference = Interval(centre, *_t_interval(centre, se, k - 1, confidence))
    percent = 100.0 * (np.bincount(index, weights=a, minlength=k) / np.bincount(index, weights=b, minlength=k) - 1.0)
    dof_within = n - k
    if dof_within < 1:
        nan = Interval(np.nan, np.nan, np.nan)
        return AirframeComparison(k, n, difference, p, np.nan, 0, means, percent, nan)
    msw = float(np.sum((d - means[index]) ** 2) / dof_within)
    pooled_mean = float(np.mean(d))
    pooled_p = _t_test_p(pooled_mean, float(np.sqrt(msw / n)), dof_within)
    grand = float(np.mean(d))
    msb = float(np.sum(counts * (means - grand) ** 2) / (k - 1))
    n0 = (n - np.sum(counts**2) / n) / (k - 1)
    tau2 = (msb - msw) / n0
    if msw > 0:
        f = msb / msw
        f_hi, f_lo = (float(stats.f.ppf(q, k - 1, dof_within)) for q in (0.5 + confidence / 2, 0.5 - confidence / 2))
        low, high = (float(np.sqrt(max((f / fq - 1.0) / n0, 0.0) * msw)) for fq in (f_hi, f_lo))
    else:
        low = high = float(np.sqrt(max(tau2, 0.0)))
    spread = Interval(float(np.sqrt(max(tau2, 0.0))), low, high)
    return AirframeComparison(k, n, difference, p, pooled_p, dof_within, means, percent, spread)


@dataclass(frozen=True)
class MixedModelCheck:
    """The airframe comparison refitted as a linear mixed model, as a check of
    :func:`compare_airframes`: the pair differences d = a - b as ``d_ij = mu + u_i + e_ij``, a
    random intercept ``u_i ~ N(0, tau^2)`` per airframe i, fitted by REML (statsmodels ``MixedLM``).

    Attributes
    ----------
    estimate : float
        mu, the mean effect a - b.
    se : float
        Its standard error.
    p : float
        The Wald test of mu = 0 (normal reference: at K airframes this is looser than the
        primary t-test with K - 1 degrees of freedom).
    airframe_sd : float
        tau, the SD of the effect a - b from airframe to airframe (the airframe x controller SD).
    converged : bool
        Whether the REML optimiser converged (False: read the figures with care).
    """

    estimate: float
    se: float
    p: float
    airframe_sd: float
    converged: bool


def mixed_model_check(a, b, airframe) -> MixedModelCheck | str:
    """Fit :class:`MixedModelCheck` to pairs ``a[i]``, ``b[i]`` flown by ``airframe[i]``; where the
    model cannot be fitted, why: one pair per airframe (the random intercept and the residual are
    not told apart), a difference that does not vary, or a fit that fails."""
    import warnings

    from statsmodels.regression.mixed_linear_model import MixedLM

    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    groups = np.asarray(airframe)
    if len(d) <= len(np.unique(groups)):
        return "one pair per airframe"
    if not np.ptp(d) > 0:
        return "the differences do not vary"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # a boundary fit (tau = 0) warns; it is reported as it is
        try:
            fit = MixedLM(d, np.ones((len(d), 1)), groups=groups).fit(reml=True)
        except (np.linalg.LinAlgError, ValueError) as exc:
            return f"the fit failed ({exc})"
    se = float(fit.bse_fe[0])
    if not np.isfinite(se) or se <= 0.0:
        return f"the fit gave no standard error (SE {se:g})"
    return MixedModelCheck(float(fit.fe_params[0]), se, float(fit.pvalues[0]),
                           float(np.sqrt(max(float(np.asarray(fit.cov_re)[0, 0]), 0.0))), bool(fit.converged))
