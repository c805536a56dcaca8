"""eval.stats against analytic cases."""
import math

import numpy as np
import pytest
from scipy import stats as sps

from eval.stats import (compare_rates, describe, mean_band, paired_test, poisson_rate_interval, resample_hold,
                        significance_sentence, t_interval, wilcoxon_min_p)


def test_describe_known_sample():
    d = describe([1.0, 2.0, 3.0, np.nan])
    assert d.n == 3 and d.n_dropped == 1
    assert d.mean == pytest.approx(2.0) and d.std == pytest.approx(1.0)
    half = sps.t.ppf(0.975, 2) / math.sqrt(3)  # 4.3027 / sqrt(3)
    assert (d.ci_low, d.ci_high) == pytest.approx((2.0 - half, 2.0 + half))
    assert half == pytest.approx(2.4842, abs=1e-4)


def test_describe_degenerate():
    one = describe([5.0])
    assert one.n == 1 and one.mean == 5.0 and math.isnan(one.std) and math.isnan(one.ci_low)
    empty = describe([np.nan, np.nan])
    assert empty.n == 0 and empty.n_dropped == 2 and math.isnan(empty.mean)
    with pytest.raises(ValueError, match="confidence"):
        t_interval(0.0, 1.0, 5, confidence=1.5)


def test_paired_known_differences_give_known_t():
    b = np.array([5.0, 7.0, 2.0])
    a = b + np.array([1.0, 2.0, 3.0])  # d: mean 2, std 1 -> t = 2 / (1 / sqrt 3) = 2 sqrt 3
    t = paired_test(a, b, alternative="greater")
    assert t.n == 3 and t.mean_diff == pytest.approx(2.0) and t.std_diff == pytest.approx(1.0)
    assert t.t_stat == pytest.approx(2.0 * math.sqrt(3.0))
    assert t.p_t == pytest.approx(sps.t.sf(2.0 * math.sqrt(3.0), 2))
    assert t.effect_dz == pytest.approx(2.0)
    assert t.w_stat == pytest.approx(6.0) and t.p_w == pytest.approx(1 / 8)  # exact: all 8 sign patterns
    two = paired_test(a, b)
    assert two.p_t == pytest.approx(2 * t.p_t) and two.p_w == pytest.approx(0.25)
    less = paired_test(a, b, alternative="less")  # wrong direction: large p
    assert less.p_t == pytest.approx(1 - t.p_t) and less.p_w > 0.5


def test_paired_identical_and_constant():
    x = [0.3, 0.5, 0.7, 0.2]
    same = paired_test(x, x, alternative="less")
    assert same.t_stat == 0.0 and same.p_t == 1.0 and same.p_w == 1.0 and same.n_w == 0
    assert "zero" in same.note and "No difference" in significance_sentence(same)
    shift = paired_test(np.array(x) - 0.1, x, alternative="less")
    assert shift.t_stat == -math.inf and shift.p_t == 0.0
    assert shift.p_w == pytest.approx(1 / 16)
    assert paired_test(np.array(x) - 0.1, x, alternative="greater").p_t == 1.0


def test_paired_nan_pairs_dropped_and_counted():
    t = paired_test([1.0, np.nan, 3.0, 4.0], [0.0, 1.0, np.nan, 3.0])
    assert t.n == 2 and t.n_dropped == 2
    tiny = paired_test([1.0], [0.0])
    assert tiny.n == 1 and math.isnan(tiny.p_t) and "n < 2" in tiny.note
    assert "no significance test" in significance_sentence(tiny)


def test_paired_bad_input():
    with pytest.raises(ValueError, match="alternative='bigger'"):
        paired_test([1, 2], [1, 2], alternative="bigger")
    with pytest.raises(ValueError, match="equal lengths"):
        paired_test([1, 2, 3], [1, 2])


def test_wilcoxon_min_p_and_small_n_sentence():
    assert wilcoxon_min_p(3, "less") == pytest.approx(0.125)
    assert wilcoxon_min_p(5, "two-sided") == pytest.approx(1 / 16)
    rng = np.random.default_rng(0)
    b = rng.normal(size=3)
    t = paired_test(b - np.array([1.0, 1.1, 1.3]), b, alternative="less")
    assert t.p_t < 0.05 and t.p_w == pytest.approx(0.125)
    s = significance_sentence(t)
    assert "t-test only" in s and "n too small" in s and ">= 5 pairs" in s
    b5 = rng.normal(size=6)
    t5 = paired_test(b5 - np.linspace(1, 2, 6), b5, alternative="less")
    assert "both tests" in significance_sentence(t5) and "n too small" not in significance_sentence(t5)


def test_resample_hold_and_band():
    grid = np.array([0.0, 1.0, 2.0, 5.0])
    assert resample_hold([0.0, 2.0], [0.0, 10.0], grid) == pytest.approx([0, 5, 10, 10])
    mean, std, n = mean_band([([0.0, 2.0], [0.0, 10.0]), ([0.0, 5.0], [0.0, 20.0])], grid)
    assert n == 2 and mean == pytest.approx([0, 4.5, 9, 15])
    assert std == pytest.approx(np.std([[0, 5, 10, 10], [0, 4, 8, 20]], axis=0, ddof=1))
    with pytest.raises(ValueError, match="non-decreasing"):
        resample_hold([1.0, 0.0], [0.0, 1.0], grid)


def test_poisson_rate_interval_exact_values():
    # k = 0: upper bound solves exp(-mu) = alpha / 2, i.e. mu = -ln(0.025)
    assert poisson_rate_interval(0, 1.0) == pytest.approx((0.0, -math.log(0.025)))
    # k = 1: lower bound solves 1 - exp(-mu) = 0.025; upper P(X <= 1; mu) = 0.025 (5.5716, Garwood's table)
    lo, hi = poisson_rate_interval(1, 1.0)
    assert lo == pytest.approx(-math.log(0.975))
    assert math.exp(-hi) * (1 + hi) == pytest.approx(0.025) and hi == pytest.approx(5.5716, abs=1e-4)
    # a rate: the same interval over twice the exposure is half as wide
    assert poisson_rate_interval(10, 2.0) == pytest.approx(tuple(v / 2 for v in poisson_rate_interval(10, 1.0)))
    for bad in ((-1, 1.0), (1.5, 1.0), (math.nan, 1.0), (math.inf, 1.0), (1, 0.0), (1, math.nan)):
        with pytest.raises(ValueError, match="count|exposure"):
            poisson_rate_interval(*bad)


def test_compare_rates_exact_binomial():
    # 10 events against none over equal exposure: two-sided p = 2 * 0.5 ** 10; ratio 0 with an exact upper bound
    c = compare_rates(10, 1.0, 0, 1.0)
    assert c.p == pytest.approx(2 * 0.5 ** 10) and c.ratio == 0.0 and c.ci_low == 0.0
    pi_hi = 1 - 0.025 ** (1 / 10)  # Clopper-Pearson upper bound of b / N for b = 0, N = 10
    assert c.ci_high == pytest.approx(pi_hi / (1 - pi_hi))
    # equal rates over unequal exposures (5 in 1 h, 10 in 2 h): ratio 1, nothing to detect
    c = compare_rates(5, 1.0, 10, 2.0)
    assert c.ratio == pytest.approx(1.0) and c.p == pytest.approx(1.0) and c.ci_low < 1.0 < c.ci_high
    # unequal exposures, exact bound: 3 events in 1 h against none in 2 h; pi = b / N has the Clopper-Pearson upper
    # bound 1 - 0.025 ** (1 / 3), and the rate ratio is its odds times e_a / e_b = 0.5
    c = compare_rates(3, 1.0, 0, 2.0)
    q = 0.025 ** (1 / 3)
    assert c.ratio == 0.0 and c.ci_high == pytest.approx((1 - q) / q * 0.5)
    # the 12-seed protocol's 4 vs 8 falls cannot be told apart
    c = compare_rates(4, 1.0, 8, 1.0)
    assert c.ratio == pytest.approx(2.0) and c.p > 0.05 and c.ci_low < 1.0
    # no events at all: undefined ratio, no evidence
    c = compare_rates(0, 1.0, 0, 1.0)
    assert math.isnan(c.ratio) and c.p == 1.0
    assert compare_rates(0, 1.0, 3, 1.0).ratio == math.inf
