"""Statistics against textbook values (R outputs of classic data sets) and closed forms."""

import math

import numpy as np
import pytest
from scipy import stats

from codriver.eval.statistics import (
    bootstrap_ci,
    cohens_d,
    holm_correction,
    mcnemar_from_counts,
    mcnemar_range_from_margins,
    mcnemar_test,
    one_way_anova,
    paired_d_z,
    paired_t_test,
    two_proportion_z_test,
    welch_anova,
    welch_t_test,
)

# Student's sleep data (Cushny & Peebles 1905; R `sleep`): extra hours of sleep under two drugs.
SLEEP_1 = [0.7, -1.6, -0.2, -1.2, -0.1, 3.4, 3.7, 0.8, 0.0, 2.0]
SLEEP_2 = [1.9, 0.8, 1.1, 0.1, -0.1, 4.4, 5.5, 1.6, 4.6, 3.4]


def test_paired_t_test_matches_r_on_the_sleep_data():
    # R: t.test(extra ~ group, data = sleep, paired = TRUE)
    #    t = -4.0621, df = 9, p-value = 0.002833, 95 % CI -2.4598858 -0.7001142, mean diff -1.58
    r = paired_t_test(SLEEP_1, SLEEP_2)
    assert r.statistic == pytest.approx(-4.0621, abs=1e-4) and r.df == 9
    assert r.p_value == pytest.approx(0.002833, abs=1e-6)
    assert (r.ci_low, r.ci_high) == pytest.approx((-2.4598858, -0.7001142), abs=1e-7)
    assert r.mean_difference == pytest.approx(-1.58)
    d = np.subtract(SLEEP_1, SLEEP_2)
    assert r.effect_size == pytest.approx(-1.58 / d.std(ddof=1)) and r.effect_name == "d_z"
    assert r.effect_size == pytest.approx(r.statistic / math.sqrt(10))  # t = d_z sqrt(n)
    assert paired_t_test(SLEEP_1, SLEEP_2, alternative="less").p_value == pytest.approx(0.002833 / 2, abs=1e-6)


def test_welch_t_test_matches_r_on_the_sleep_data():
    # R: t.test(extra ~ group, data = sleep)   (Welch by default)
    #    t = -1.8608, df = 17.776, p-value = 0.07939, 95 % CI -3.3654832 0.2054832
    r = welch_t_test(SLEEP_1, SLEEP_2)
    assert r.statistic == pytest.approx(-1.8608, abs=1e-4)
    assert r.df == pytest.approx(17.776, abs=1e-3)
    assert r.p_value == pytest.approx(0.07939, abs=1e-5)
    assert (r.ci_low, r.ci_high) == pytest.approx((-3.3654832, 0.2054832), abs=1e-7)


def test_effect_sizes_by_hand():
    # means 3 and 5, both variances 2.5: d = -2 / sqrt(2.5)
    assert cohens_d([1, 2, 3, 4, 5], [3, 4, 5, 6, 7]) == pytest.approx(-2 / math.sqrt(2.5))
    # differences [1, 2, 3]: mean 2, sd 1
    assert paired_d_z([2, 4, 6], [1, 2, 3]) == pytest.approx(2.0)
    with pytest.raises(ValueError, match="pair up"):
        paired_d_z([1, 2, 3], [1, 2])


def test_two_proportion_z_test_by_hand():
    # 45/100 vs 30/100: pooled p = 0.375, SE = sqrt(0.375 * 0.625 * 0.02), z^2 = 0.15^2 / 0.0046875 = 4.8
    # (R: prop.test(c(45, 30), c(100, 100), correct = FALSE): X-squared = 4.8, p-value = 0.02846)
    r = two_proportion_z_test(45, 100, 30, 100)
    assert r.statistic**2 == pytest.approx(4.8)
    assert r.p_value == pytest.approx(0.02846, abs=1e-5)
    half = 1.959964 * math.sqrt(0.45 * 0.55 / 100 + 0.3 * 0.7 / 100)
    assert (r.ci_low, r.ci_high) == pytest.approx((0.15 - half, 0.15 + half), abs=1e-6)
    greater = two_proportion_z_test(45, 100, 30, 100, alternative="greater")
    less = two_proportion_z_test(45, 100, 30, 100, alternative="less")
    assert (greater.p_value, less.p_value) == pytest.approx((0.02846 / 2, 1 - 0.02846 / 2), abs=1e-5)
    same = two_proportion_z_test(10, 10, 20, 20)
    assert (same.statistic, same.p_value) == (0.0, 1.0)
    with pytest.raises(ValueError, match="successes2=21 of n=20"):
        two_proportion_z_test(1, 10, 21, 20)


def test_unpooled_two_proportion_z_test_by_hand():
    # 45/100 vs 30/100: SE = sqrt(0.45 * 0.55 / 100 + 0.3 * 0.7 / 100) = sqrt(0.004575), z = 0.15 / 0.0676387
    r = two_proportion_z_test(45, 100, 30, 100, pooled=False)
    assert r.statistic == pytest.approx(0.15 / math.sqrt(0.004575)) and not r.pooled
    assert r.p_value == pytest.approx(2 * stats.norm.sf(0.15 / math.sqrt(0.004575)))
    assert two_proportion_z_test(45, 100, 30, 100).pooled
    # unpooled SE vanishes at 10/10 vs 0/10 while the proportions differ: z is infinite, p = 0
    extreme = two_proportion_z_test(10, 10, 0, 10, pooled=False)
    assert extreme.statistic == math.inf and extreme.p_value == 0.0


def test_holm_correction_matches_r_p_adjust():
    # R: p.adjust(c(0.01, 0.04, 0.03, 0.005), "holm") = 0.03 0.06 0.06 0.02
    r = holm_correction([0.01, 0.04, 0.03, 0.005])
    assert r.p_adjusted == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert r.reject.tolist() == [True, False, False, True]
    # the step-down keeps adjusted p-values monotone: 2 * 0.5 = 1 caps the larger 0.9 at 1
    assert holm_correction([0.5, 0.9]).p_adjusted == pytest.approx([1.0, 1.0])
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        holm_correction([0.5, 1.5])


def test_mcnemar_range_from_margins_by_enumeration():
    # 3 of 4 vs 2 of 4: b - c = 1, b in {1, 2}: (b, c) = (1, 0) gives p = 1, (2, 1) gives p = 1 as well
    most, least = mcnemar_range_from_margins(3, 2, 4)
    assert (most.b, most.c, least.p_value) == (1, 0, 1.0)
    # 8 of 10 vs 2 of 10: b - c = 6, b in 6..8: (6, 0) p = 2/64, (8, 2) p = 2 * 56 / 1024
    most, least = mcnemar_range_from_margins(8, 2, 10)
    assert (most.b, most.c, most.p_value) == (6, 0, pytest.approx(2 / 64))
    assert (least.b, least.c, least.p_value) == (8, 2, pytest.approx(2 * (1 + 10 + 45) / 1024))


def test_mcnemar_matches_agresti_presidential_approval():
    # Agresti, Categorical Data Analysis: approval at two surveys, 794 / 150 / 86 / 570.
    # R: mcnemar.test(matrix(c(794, 86, 150, 570), 2)): McNemar's chi-squared = 16.818, p-value = 4.115e-05
    r = mcnemar_from_counts(150, 86, exact=False)
    assert r.statistic == pytest.approx(16.818, abs=1e-3) and r.p_value == pytest.approx(4.115e-05, abs=1e-8)
    assert mcnemar_from_counts(150, 86, exact=False, correction=False).statistic == pytest.approx(64**2 / 236)
    exact = mcnemar_from_counts(150, 86)
    assert exact.p_value == pytest.approx(2 * stats.binom.cdf(86, 236, 0.5))
    assert mcnemar_from_counts(0, 0).p_value == 1.0
    # paired outcomes: a alone succeeds on 3 items, b alone on 1; exact p = 2 * P(X <= 1 | 4, 1/2) = 10/16
    a = np.array([True, True, True, False, True, False])
    b = np.array([False, False, False, True, True, False])
    r = mcnemar_test(a, b)
    assert (r.b, r.c) == (3, 1) and r.p_value == pytest.approx(10 / 16)
    with pytest.raises(ValueError, match="bool"):
        mcnemar_test([1, 0], [0, 1])


def test_anova_and_welch_anova_closed_forms():
    groups = ([1, 2, 3], [4, 5, 6], [7, 8, 9])
    # SS_between = 54 (df 2), SS_within = 6 (df 6): F = 27; P(F(2, 6) > 27) = (1 + 2 * 27 / 6) ** -3 = 0.001
    r = one_way_anova(*groups)
    assert (r.statistic, r.df_between, r.df_within) == pytest.approx((27.0, 2, 6))
    assert r.p_value == pytest.approx(0.001) and r.eta_squared == pytest.approx(54 / 60)
    # Welch: w_i = 3, A = 27, L = 3 (2/3)^2 / 2 = 2/3, B = 1 + 2/8 * L = 7/6: F = 162/7, df2 = 8 / (3 L) = 4
    w = welch_anova(*groups)
    assert (w.statistic, w.df_within) == pytest.approx((162 / 7, 4.0))
    assert w.p_value == pytest.approx((1 + 2 * (162 / 7) / 4) ** -2)  # P(F(2, 4) > F) in closed form
    with pytest.raises(ValueError, match="at least 2 groups"):
        one_way_anova([1, 2, 3])


def test_bootstrap_interval_of_the_mean():
    x = np.random.default_rng(1).normal(10.0, 2.0, size=400)
    for method in ("BCa", "percentile"):
        ci = bootstrap_ci(x, method=method)
        half = 1.959964 * x.std(ddof=0) / math.sqrt(x.size)  # the bootstrap's normal limit
        assert ci.estimate == pytest.approx(x.mean())
        assert ci.low == pytest.approx(x.mean() - half, abs=0.1 * half)
        assert ci.high == pytest.approx(x.mean() + half, abs=0.1 * half)
    assert bootstrap_ci(x, seed=3) == bootstrap_ci(x, seed=3)
    by_loop = bootstrap_ci(x[:30], lambda s: float(np.median(s)), n_resamples=199, method="percentile")
    vectorised = bootstrap_ci(x[:30], np.median, n_resamples=199, method="percentile")
    assert (by_loop.low, by_loop.high) == pytest.approx((vectorised.low, vectorised.high))
    assert bootstrap_ci([2.0, 2.0, 2.0]) == bootstrap_ci([2.0, 2.0, 2.0], method="BCa")
    assert (bootstrap_ci([2.0, 2.0, 2.0]).low, bootstrap_ci([2.0, 2.0, 2.0]).high) == (2.0, 2.0)
    with pytest.raises(ValueError, match="at least 2"):
        bootstrap_ci([1.0])
    with pytest.raises(ValueError, match="non-finite.*\\[1\\]"):
        bootstrap_ci([1.0, float("nan")])


def test_bootstrap_coverage_is_near_nominal():
    rng = np.random.default_rng(0)
    covered = sum(
        ci.low <= 0.0 <= ci.high
        for ci in (bootstrap_ci(rng.normal(size=40), method="percentile", n_resamples=999, seed=k) for k in range(100))
    )
    assert 85 <= covered <= 100  # 95 expected; binomial sd 2.2


def test_welch_anova_of_two_groups_matches_r_on_the_sleep_data():
    # R: t.test(extra ~ group, data = sleep) (Welch): t = -1.8608, df = 17.776, p-value = 0.07939;
    # oneway.test(extra ~ group, data = sleep) gives F = t^2 on (1, 17.776) df with the same p.
    from codriver.eval.statistics import welch_anova

    r = welch_anova(SLEEP_1, SLEEP_2)
    assert r.statistic == pytest.approx(1.8608**2, rel=1e-4)
    assert (r.df_between, r.df_within) == pytest.approx((1.0, 17.776), abs=1e-3)
    assert r.p_value == pytest.approx(0.07939, abs=1e-5)


def test_hedges_g_closed_form():
    from codriver.eval.statistics import hedges_g

    # d = (2 - 5) / 1 = -3, df = 4: J = Gamma(2) / (sqrt(2) Gamma(3/2)) = 1 / (sqrt(2) sqrt(pi) / 2) = sqrt(2 / pi)
    assert hedges_g([1, 2, 3], [4, 5, 6]) == pytest.approx(-3 * math.sqrt(2 / math.pi))
    a, b = np.arange(40.0), np.arange(40.0) + 5
    assert hedges_g(a, b) == pytest.approx(cohens_d(a, b) * (1 - 3 / (4 * 78 - 1)), rel=1e-4)  # Hedges' approximation


def test_holm_adjusted_p_values_by_hand():
    def holm_adjust(p_values):
        return holm_correction(p_values).p_adjusted

    # sorted 0.005, 0.01, 0.03, 0.04 times 4, 3, 2, 1 = 0.02, 0.03, 0.06, 0.04 -> running max 0.02, 0.03, 0.06, 0.06
    assert holm_adjust([0.01, 0.04, 0.03, 0.005]) == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert holm_adjust([0.6, 0.9]) == pytest.approx([1.0, 1.0])
    with pytest.raises(ValueError, match="\\[0, 1\\]"):
        holm_adjust([0.5, 1.5])
