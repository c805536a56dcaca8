"""Descriptive statistics and paired significance tests over terrain seeds (pure functions).

Everything here takes plain arrays and returns frozen dataclasses; nothing reads files or plots.
Pairs with a NaN on either side are dropped and counted (`n_dropped`), never silently.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import stats as sps

ALTERNATIVES = ("two-sided", "less", "greater")


@dataclass(frozen=True)
class StatsConfig:
    alpha: float = 0.05       # conventional significance level; the issue asks for "significant over seeds"
    confidence: float = 0.95  # two-sided CI level reported beside every mean


@dataclass(frozen=True)
class Description:
    n: int
    mean: float
    std: float       # sample std (ddof = 1); nan for n < 2
    ci_low: float    # Student-t confidence interval of the mean; nan for n < 2
    ci_high: float
    n_dropped: int   # NaN values left out


@dataclass(frozen=True)
class PairedTest:
    """Paired comparison of a and b over the same units (seeds); differences d = a - b."""
    n: int               # pairs used
    n_dropped: int       # pairs with a NaN on either side
    alternative: str     # 'less' means H1: a < b
    mean_a: float
    mean_b: float
    mean_diff: float
    std_diff: float
    ci_low: float        # CI of the mean difference
    ci_high: float
    effect_dz: float     # Cohen's d_z = mean(d) / std(d)
    t_stat: float
    p_t: float           # paired t-test
    w_stat: float
    p_w: float           # Wilcoxon signed-rank
    n_w: int             # non-zero differences the Wilcoxon test ranks
    note: str            # why a p-value is nan / degenerate, or ''


def _as_1d(x, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got shape {a.shape}")
    return a


def _check_alternative(alternative: str) -> None:
    if alternative not in ALTERNATIVES:
        raise ValueError(f"alternative={alternative!r}; allowed: {ALTERNATIVES}")


def _check_confidence(confidence: float) -> None:
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence={confidence!r} must be in (0, 1)")


def t_interval(mean: float, std: float, n: int, confidence: float = StatsConfig.confidence) -> tuple[float, float]:
    """Student-t CI of a mean from n samples with sample std `std`; nan for n < 2."""
    _check_confidence(confidence)
    if n < 2 or not np.isfinite(std):
        return math.nan, math.nan
    half = float(sps.t.ppf(0.5 + confidence / 2.0, n - 1)) * std / math.sqrt(n)
    return mean - half, mean + half


def describe(values, confidence: float = StatsConfig.confidence) -> Description:
    """Mean, sample std and t confidence interval of the finite values; NaNs dropped and counted."""
    v = _as_1d(values, "values")
    finite = v[~np.isnan(v)]
    n = int(finite.size)
    if n == 0:
        return Description(0, math.nan, math.nan, math.nan, math.nan, int(v.size))
    mean = float(finite.mean())
    std = float(finite.std(ddof=1)) if n > 1 else math.nan
    lo, hi = t_interval(mean, std, n, confidence)
    return Description(n, mean, std, lo, hi, int(v.size - n))


def wilcoxon_min_p(n: int, alternative: str = "two-sided") -> float:
    """Smallest p the exact Wilcoxon signed-rank test can give with n non-zero pairs (all of one sign)."""
    _check_alternative(alternative)
    if n < 1:
        return 1.0
    p = 0.5 ** n
    return min(1.0, 2.0 * p) if alternative == "two-sided" else p


def _constant_diff_t(mean_diff: float, alternative: str) -> tuple[float, float]:
    """t and p when every difference is the same number (zero variance)."""
    if mean_diff == 0.0:
        return 0.0, 1.0  # identical samples: no evidence of any difference
    t = math.copysign(math.inf, mean_diff)
    if alternative == "two-sided":
        return t, 0.0
    agrees = (mean_diff < 0) == (alternative == "less")
    return t, 0.0 if agrees else 1.0


def paired_test(a, b, alternative: str = "two-sided", confidence: float = StatsConfig.confidence) -> PairedTest:
    """Paired t-test and Wilcoxon signed-rank test of d = a - b (scipy.stats).

    alternative: 'two-sided', 'less' (H1: a < b) or 'greater' (H1: a > b).
    Degenerate cases are decided here, not left to scipy warnings: identical samples give t = 0,
    p = 1; constant non-zero differences give t = +-inf; n < 2 gives nan with a note.
    """
    _check_alternative(alternative)
    _check_confidence(confidence)
    a, b = _as_1d(a, "a"), _as_1d(b, "b")
    if a.shape != b.shape:
        raise ValueError(f"paired samples need equal lengths, got {a.size} and {b.size}")
    keep = ~(np.isnan(a) | np.isnan(b))
    n_dropped = int(a.size - keep.sum())
    a, b = a[keep], b[keep]
    n = int(a.size)
    nan = math.nan
    if n == 0:
        return PairedTest(0, n_dropped, alternative, nan, nan, nan, nan, nan, nan, nan, nan, nan, nan, nan, 0,
                          "no complete pairs")
    d = a - b
    mean_a, mean_b, mean_diff = float(a.mean()), float(b.mean()), float(d.mean())
    if n < 2:
        return PairedTest(n, n_dropped, alternative, mean_a, mean_b, mean_diff, nan, nan, nan, nan, nan, nan,
                          nan, nan, int(np.count_nonzero(d)), "n < 2: no test possible")
    std_diff = float(d.std(ddof=1))
    lo, hi = t_interval(mean_diff, std_diff, n, confidence)
    notes = []
    # Equal up to rounding (e.g. x - 0.1 vs x) counts as constant: scipy would report a huge, meaningless t.
    if np.allclose(d, d[0], rtol=1e-9, atol=1e-12):
        mean_diff = float(np.median(d)) if abs(float(np.median(d))) > 1e-12 else 0.0
        std_diff = 0.0
        lo = hi = mean_diff
        if mean_diff == 0.0:
            d = np.zeros_like(d)
        t_stat, p_t = _constant_diff_t(mean_diff, alternative)
        effect = 0.0 if mean_diff == 0.0 else math.copysign(math.inf, mean_diff)
        notes.append("all differences are zero" if mean_diff == 0.0 else "all differences are equal")
    else:
        res = sps.ttest_rel(a, b, alternative=alternative)
        t_stat, p_t = float(res.statistic), float(res.pvalue)
        effect = mean_diff / std_diff
    nonzero = d[d != 0.0]
    n_w = int(nonzero.size)
    if n_w == 0:
        w_stat, p_w = 0.0, 1.0
    else:
        res_w = sps.wilcoxon(nonzero, alternative=alternative)
        w_stat, p_w = float(res_w.statistic), float(res_w.pvalue)
        if n_w < n:
            notes.append(f"Wilcoxon ranks the {n_w} non-zero differences of {n}")
    return PairedTest(n, n_dropped, alternative, mean_a, mean_b, mean_diff, std_diff, lo, hi, effect,
                      t_stat, p_t, w_stat, p_w, n_w, "; ".join(notes))


def significance_sentence(test: PairedTest, alpha: float = StatsConfig.alpha) -> str:
    """One honest sentence: significant or not at alpha, and whether n could ever have been enough."""
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"alpha={alpha!r} must be in (0, 1)")
    if test.n < 2:
        return f"Only n = {test.n} complete pair(s): no significance test is possible."
    if test.n_w == 0:
        return f"No difference: all {test.n} pairs are equal."
    p_min = wilcoxon_min_p(test.n_w, test.alternative)
    small = ""
    if p_min >= alpha:
        need = next(k for k in range(1, 64) if wilcoxon_min_p(k, test.alternative) < alpha)
        small = (f" n too small for Wilcoxon: with {test.n_w} non-zero pairs its smallest p is {p_min:.3g} "
                 f"(p < {alpha:g} needs >= {need} pairs).")
    sig_t = bool(np.isfinite(test.p_t) and test.p_t < alpha)
    sig_w = bool(np.isfinite(test.p_w) and test.p_w < alpha)
    if sig_t and sig_w:
        verdict = f"Significant (alpha = {alpha:g}) by both tests."
    elif sig_t or sig_w:
        verdict = f"Significant by the {'t-test' if sig_t else 'Wilcoxon test'} only: not conclusive."
    else:
        verdict = f"Not significant at alpha = {alpha:g}."
    return verdict + small


def resample_hold(t, y, grid) -> np.ndarray:
    """y(t) on grid by linear interpolation, holding the first/last value outside [t0, t_end]."""
    t, y, grid = _as_1d(t, "t"), _as_1d(y, "y"), _as_1d(grid, "grid")
    if t.size != y.size:
        raise ValueError(f"t and y need equal lengths, got {t.size} and {y.size}")
    if t.size == 0:
        raise ValueError("cannot resample an empty series")
    if np.any(np.diff(t) < 0):
        raise ValueError("t must be non-decreasing")
    return np.interp(grid, t, y)


def mean_band(series, grid) -> tuple[np.ndarray, np.ndarray, int]:
    """Pointwise mean and sample std (0 for one series) of several (t, y) series resampled on grid."""
    if len(series) == 0:
        raise ValueError("mean_band needs at least one (t, y) series")
    stack = np.stack([resample_hold(t, y, grid) for t, y in series])
    std = stack.std(axis=0, ddof=1) if len(series) > 1 else np.zeros(stack.shape[1])
    return stack.mean(axis=0), std, len(series)


@dataclass(frozen=True)
class RateComparison:
    """Event counts over exposures (e.g. falls over hours walked), b against a."""
    count_a: int
    exposure_a: float
    count_b: int
    exposure_b: float
    ratio: float     # rate ratio (count_b / exposure_b) / (count_a / exposure_a); inf when a has no events
    ci_low: float    # exact CI of the ratio (Clopper-Pearson on the conditional binomial)
    ci_high: float
    p: float         # exact conditional binomial test of equal rates, two-sided (scipy's method: outcomes no
    #                  likelier than the observed one; the CI is the central one, so at unequal exposures the two
    #                  can disagree at the margin)


def _check_rate_args(count, exposure) -> None:
    if isinstance(count, bool) or not math.isfinite(count) or int(count) != count or count < 0:
        raise ValueError(f"count={count!r} must be a whole number >= 0")
    if not (np.isfinite(exposure) and exposure > 0):
        raise ValueError(f"exposure={exposure!r} must be finite and > 0")


def poisson_rate_interval(count: int, exposure: float,
                          confidence: float = StatsConfig.confidence) -> tuple[float, float]:
    """Exact (Garwood) confidence interval of a Poisson rate, count events over `exposure` units."""
    _check_rate_args(count, exposure)
    _check_confidence(confidence)
    alpha = 1.0 - confidence
    low = float(sps.chi2.ppf(alpha / 2, 2 * count)) / 2 if count > 0 else 0.0
    high = float(sps.chi2.ppf(1 - alpha / 2, 2 * count + 2)) / 2
    return low / exposure, high / exposure


def compare_rates(count_a: int, exposure_a: float, count_b: int, exposure_b: float,
                  confidence: float = StatsConfig.confidence) -> RateComparison:
    """Two Poisson rates compared exactly: given N = a + b events, b ~ Binomial(N, e_b / (e_a + e_b)) under
    equal rates. With no events at all the ratio is undefined (nan) and p = 1."""
    _check_rate_args(count_a, exposure_a)
    _check_rate_args(count_b, exposure_b)
    _check_confidence(confidence)
    a, b, n = int(count_a), int(count_b), int(count_a + count_b)
    scale = exposure_a / exposure_b  # odds pi / (1 - pi) times this is the rate ratio
    if n == 0:
        return RateComparison(a, exposure_a, b, exposure_b, math.nan, math.nan, math.nan, 1.0)
    p = float(sps.binomtest(b, n, exposure_b / (exposure_a + exposure_b)).pvalue)
    ci = sps.binomtest(b, n).proportion_ci(confidence_level=confidence, method="exact")

    def odds_to_ratio(pi: float) -> float:
        return math.inf if pi >= 1.0 else pi / (1.0 - pi) * scale

    ratio = math.inf if a == 0 else (b / exposure_b) / (a / exposure_a)
    return RateComparison(a, exposure_a, b, exposure_b, ratio, odds_to_ratio(float(ci.low)),
                          odds_to_ratio(float(ci.high)), p)
