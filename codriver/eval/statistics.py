"""Statistics for comparing drivers, policies and seeds: pure functions over scipy.stats.

Each test returns a small frozen dataclass. Conventions: ``a`` and ``b`` are 1-D samples (one
value per participant, track or seed: aggregate trials first, to avoid pseudo-replication);
differences are ``a - b``; ``alternative`` is "two-sided", "greater" (a > b) or "less".
The take-over thesis (§5.2) compares models with humans by paired t-tests and binomial proportions
(paired binary outcomes call for McNemar's test; many folds for Holm's correction);
Hug-DRL compares the methods' training rewards by one-way ANOVA (section 4).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats

_ALTERNATIVES = ("two-sided", "greater", "less")


def _sample(name: str, x, min_size: int = 2) -> np.ndarray:
    array = np.asarray(x, dtype=np.float64)
    if array.ndim != 1:
        raise ValueError(f"{name} must be 1-D (one value per unit), got shape {array.shape}")
    if array.size < min_size:
        raise ValueError(f"{name} needs at least {min_size} values, got {array.size}")
    if not np.isfinite(array).all():
        raise ValueError(f"{name} holds non-finite values at indices {np.flatnonzero(~np.isfinite(array)).tolist()}")
    return array


def _check_alternative(alternative: str) -> None:
    if alternative not in _ALTERNATIVES:
        raise ValueError(f"alternative={alternative!r}, expected one of {_ALTERNATIVES}")


@dataclass(frozen=True)
class ConfidenceInterval:
    """A point estimate with its interval: [low, high] at ``confidence_level``."""

    estimate: float
    low: float
    high: float
    confidence_level: float
    method: str


def bootstrap_ci(
    x,
    statistic: Callable[[np.ndarray], float] = np.mean,
    *,
    confidence_level: float = 0.95,
    method: str = "BCa",
    n_resamples: int = 9999,
    seed: int | None = 0,
) -> ConfidenceInterval:
    """Bootstrap confidence interval of ``statistic`` of the 1-D sample ``x`` (scipy.stats.bootstrap).

    ``method``: "BCa" (bias-corrected and accelerated, Efron 1987), "percentile" or "basic".
    A constant sample has the degenerate interval [v, v]. A ``statistic`` with an ``axis``
    parameter (numpy reductions) is evaluated on all resamples at once, any other one per resample.
    """
    x = _sample("x", x)
    estimate = float(statistic(x))
    if np.all(x == x[0]):
        return ConfidenceInterval(estimate, estimate, estimate, confidence_level, method)
    result = stats.bootstrap(
        (x,),
        statistic,
        confidence_level=confidence_level,
        method=method,
        n_resamples=n_resamples,
        rng=np.random.default_rng(seed),
    )
    ci = result.confidence_interval
    return ConfidenceInterval(estimate, float(ci.low), float(ci.high), confidence_level, method)


def t_ci(x, *, confidence_level: float = 0.95) -> ConfidenceInterval:
    """Student-t interval of the mean of the 1-D sample ``x`` (scipy.stats.t.interval):
    mean +- t_{(1 + level) / 2, n - 1} * s / sqrt(n), s with ddof 1. Exact for normal data at any n,
    where a percentile bootstrap of few values collapses towards [min, max]."""
    x = _sample("x", x)
    mean = float(x.mean())
    sem = float(stats.sem(x))
    if sem == 0.0:
        return ConfidenceInterval(mean, mean, mean, confidence_level, "t")
    low, high = stats.t.interval(confidence_level, df=x.size - 1, loc=mean, scale=sem)
    return ConfidenceInterval(mean, float(low), float(high), confidence_level, "t")


@dataclass(frozen=True)
class TTestResult:
    """A t-test: ``statistic`` t, ``df``, ``p_value``, the mean difference (a - b) with its
    confidence interval, and the effect size (``effect_name``: "d_z" paired, "cohen_d" Welch)."""

    statistic: float
    p_value: float
    df: float
    mean_difference: float
    ci_low: float
    ci_high: float
    confidence_level: float
    effect_size: float
    effect_name: str
    alternative: str


def paired_t_test(a, b, *, alternative: str = "two-sided", confidence_level: float = 0.95) -> TTestResult:
    """Paired t-test of a - b (scipy.stats.ttest_rel): t = mean(d) / (sd(d) / sqrt(n)), df = n - 1,
    effect size d_z = mean(d) / sd(d) (Lakens 2013, Front. Psychol. 4:863)."""
    _check_alternative(alternative)
    a, b = _sample("a", a), _sample("b", b)
    if a.shape != b.shape:
        raise ValueError(f"paired_t_test: a and b must pair up, got {a.size} and {b.size} values")
    result = stats.ttest_rel(a, b, alternative=alternative)
    ci = result.confidence_interval(confidence_level)
    return TTestResult(
        float(result.statistic),
        float(result.pvalue),
        float(result.df),
        float(np.mean(a - b)),
        float(ci.low),
        float(ci.high),
        confidence_level,
        paired_d_z(a, b),
        "d_z",
        alternative,
    )


def welch_t_test(a, b, *, alternative: str = "two-sided", confidence_level: float = 0.95) -> TTestResult:
    """Welch's unequal-variance t-test (scipy.stats.ttest_ind, equal_var=False):
    t = (mean a - mean b) / sqrt(s_a^2/n_a + s_b^2/n_b), Welch-Satterthwaite df; effect Cohen's d."""
    _check_alternative(alternative)
    a, b = _sample("a", a), _sample("b", b)
    result = stats.ttest_ind(a, b, equal_var=False, alternative=alternative)
    ci = result.confidence_interval(confidence_level)
    return TTestResult(
        float(result.statistic),
        float(result.pvalue),
        float(result.df),
        float(a.mean() - b.mean()),
        float(ci.low),
        float(ci.high),
        confidence_level,
        cohens_d(a, b),
        "cohen_d",
        alternative,
    )


def cohens_d(a, b) -> float:
    """Cohen's d of independent samples: (mean a - mean b) / s_pooled,
    s_pooled^2 = ((n_a - 1) s_a^2 + (n_b - 1) s_b^2) / (n_a + n_b - 2)."""
    a, b = _sample("a", a), _sample("b", b)
    pooled = ((a.size - 1) * a.var(ddof=1) + (b.size - 1) * b.var(ddof=1)) / (a.size + b.size - 2)
    return float((a.mean() - b.mean()) / math.sqrt(pooled))


def paired_d_z(a, b) -> float:
    """Effect size of paired samples: d_z = mean(a - b) / sd(a - b) (ddof 1)."""
    a, b = _sample("a", a), _sample("b", b)
    if a.shape != b.shape:
        raise ValueError(f"paired_d_z: a and b must pair up, got {a.size} and {b.size} values")
    d = a - b
    return float(d.mean() / d.std(ddof=1))


@dataclass(frozen=True)
class ProportionTestResult:
    """Two-proportion z-test: z, p-value, the proportions, their difference p1 - p2 and its Wald
    interval; ``pooled`` says which standard error z was divided by."""

    statistic: float
    p_value: float
    p1: float
    p2: float
    difference: float
    ci_low: float
    ci_high: float
    confidence_level: float
    alternative: str
    pooled: bool


def _normal_p_value(z: float, alternative: str) -> float:
    if alternative == "two-sided":
        return float(min(2.0 * stats.norm.sf(abs(z)), 1.0))
    return float(stats.norm.sf(z) if alternative == "greater" else stats.norm.cdf(z))


def two_proportion_z_test(
    successes1: int,
    n1: int,
    successes2: int,
    n2: int,
    *,
    pooled: bool = True,
    alternative: str = "two-sided",
    confidence_level: float = 0.95,
) -> ProportionTestResult:
    """Two-proportion z-test of independent groups (e.g. success rates of two policies).

    z = (p1 - p2) / SE with, when ``pooled``, the pooled proportion p = (x1 + x2) / (n1 + n2) and
    SE = sqrt(p (1 - p) (1/n1 + 1/n2)) (the score test: z^2 equals Pearson's chi^2 of the 2x2 table
    without continuity correction), otherwise the unpooled (Wald) SE sqrt(p1 (1 - p1)/n1 + p2 (1 - p2)/n2),
    the form of the take-over thesis §5.2.2. The p-value is from the standard normal; the confidence
    interval always uses the unpooled SE (Wald; Agresti, Categorical Data Analysis, 3rd ed., sec. 3.1).
    A zero SE (both groups all successes or all failures, or unpooled with p1, p2 in {0, 1} and equal)
    gives z = 0, p = 1; unpooled with p1 != p2 both in {0, 1} gives z = +-inf.
    """
    _check_alternative(alternative)
    for name, x, n in (("successes1", successes1, n1), ("successes2", successes2, n2)):
        if not (int(n) == n and n > 0 and int(x) == x and 0 <= x <= n):
            raise ValueError(f"two_proportion_z_test: {name}={x} of n={n} must be an integer count in [0, n], n > 0")
    p1, p2 = successes1 / n1, successes2 / n2
    se_unpooled = math.sqrt(p1 * (1 - p1) / n1 + p2 * (1 - p2) / n2)
    if pooled:
        p = (successes1 + successes2) / (n1 + n2)
        se = math.sqrt(p * (1.0 - p) * (1.0 / n1 + 1.0 / n2))
    else:
        se = se_unpooled
    if p1 == p2:
        z = 0.0
    else:
        z = (p1 - p2) / se if se > 0 else math.copysign(math.inf, p1 - p2)
    half = stats.norm.ppf(0.5 + 0.5 * confidence_level) * se_unpooled
    return ProportionTestResult(
        float(z),
        _normal_p_value(z, alternative),
        p1,
        p2,
        p1 - p2,
        float(p1 - p2 - half),
        float(p1 - p2 + half),
        confidence_level,
        alternative,
        pooled,
    )


@dataclass(frozen=True)
class McNemarResult:
    """McNemar's test of paired binary outcomes: ``b`` = a succeeded and b failed, ``c`` = the
    reverse; ``statistic`` is b for the exact test, chi^2 otherwise."""

    statistic: float
    p_value: float
    b: int
    c: int
    exact: bool


def mcnemar_test(success_a, success_b, *, exact: bool = True, correction: bool = True) -> McNemarResult:
    """McNemar's test on paired boolean outcomes (the same participants or tracks under a and b).

    Only discordant pairs count. Exact: two-sided binomial test of b successes in b + c trials at
    p = 1/2 (scipy.stats.binomtest). Otherwise chi^2 = (|b - c| - 1)^2 / (b + c) with the
    continuity correction (or (b - c)^2 / (b + c) without), 1 degree of freedom. No discordant
    pair gives p = 1.
    """
    a = np.asarray(success_a)
    b_ = np.asarray(success_b)
    if a.ndim != 1 or a.shape != b_.shape or a.dtype != bool or b_.dtype != bool:
        raise ValueError(
            f"mcnemar_test: success_a and success_b must be paired 1-D bool arrays, got "
            f"{a.dtype}{list(a.shape)} and {b_.dtype}{list(b_.shape)}"
        )
    return mcnemar_from_counts(int(np.sum(a & ~b_)), int(np.sum(~a & b_)), exact=exact, correction=correction)


def mcnemar_from_counts(b: int, c: int, *, exact: bool = True, correction: bool = True) -> McNemarResult:
    """McNemar's test from the discordant counts b (a only) and c (b only); see ``mcnemar_test``."""
    if b < 0 or c < 0:
        raise ValueError(f"mcnemar_from_counts: counts must be >= 0, got b={b}, c={c}")
    n = b + c
    if n == 0:
        return McNemarResult(0.0, 1.0, b, c, exact)
    if exact:
        return McNemarResult(float(b), float(stats.binomtest(b, n, 0.5).pvalue), b, c, True)
    chi2 = (max(abs(b - c) - 1, 0) if correction else abs(b - c)) ** 2 / n
    return McNemarResult(float(chi2), float(stats.chi2.sf(chi2, 1)), b, c, False)


def mcnemar_range_from_margins(
    successes_a: int, successes_b: int, n: int, *, exact: bool = True, correction: bool = True
) -> tuple[McNemarResult, McNemarResult]:
    """The smallest- and largest-p McNemar tests over every paired 2x2 table with these margins.

    A report that gives only each arm's success count of n paired trials (the take-over thesis'
    Table 5.1) fixes b - c = successes_a - successes_b but not b + c: b runs from
    max(0, successes_a - successes_b) to min(successes_a, n - successes_b), c = b - (successes_a - successes_b).
    Returns (most significant, least significant).
    """
    if not (0 <= successes_a <= n and 0 <= successes_b <= n):
        raise ValueError(f"mcnemar_range_from_margins: successes {successes_a}, {successes_b} must lie in [0, n={n}]")
    shift = successes_a - successes_b
    results = [
        mcnemar_from_counts(b, b - shift, exact=exact, correction=correction)
        for b in range(max(0, shift), min(successes_a, n - successes_b) + 1)
    ]
    return min(results, key=lambda r: r.p_value), max(results, key=lambda r: r.p_value)


@dataclass(frozen=True)
class HolmResult:
    """Holm's step-down correction: adjusted p-values and rejections, in the input order."""

    p_adjusted: np.ndarray
    reject: np.ndarray
    alpha: float


def holm_correction(p_values, *, alpha: float = 0.05) -> HolmResult:
    """Holm (1979) step-down correction of m p-values for the family-wise error rate.

    Sorted p_(1) <= ... <= p_(m): adjusted p_(i) = max_{j <= i} min(1, (m - j + 1) p_(j)); a
    hypothesis is rejected where its adjusted p-value is <= ``alpha`` (equivalently: reject while
    p_(i) <= alpha / (m - i + 1), stop at the first that is not).
    """
    p = _sample("p_values", p_values, min_size=1)
    if ((p < 0) | (p > 1)).any():
        raise ValueError(f"holm_correction: p-values must lie in [0, 1], got {p.tolist()}")
    if not 0 < alpha < 1:
        raise ValueError(f"holm_correction: alpha must lie in (0, 1), got {alpha}")
    order = np.argsort(p, kind="stable")
    m = p.size
    stepped = np.minimum(1.0, (m - np.arange(m)) * p[order])
    adjusted = np.empty(m)
    adjusted[order] = np.maximum.accumulate(stepped)
    return HolmResult(adjusted, adjusted <= alpha, alpha)


@dataclass(frozen=True)
class AnovaResult:
    """One-way ANOVA: F, p-value, degrees of freedom, eta^2 = SS_between / SS_total, method
    "fisher" (equal variances) or "welch"."""

    statistic: float
    p_value: float
    df_between: float
    df_within: float
    eta_squared: float
    method: str


def one_way_anova(*groups: Sequence[float], equal_var: bool = True) -> AnovaResult:
    """One-way ANOVA over k >= 2 independent groups (scipy.stats.f_oneway).

    ``equal_var=False`` gives Welch's ANOVA (Welch 1951): weights w_i = n_i / s_i^2,
    F = [sum w_i (m_i - m_w)^2 / (k - 1)] / [1 + 2 (k - 2) / (k^2 - 1) * L],
    L = sum (1 - w_i / W)^2 / (n_i - 1), df = (k - 1, (k^2 - 1) / (3 L)).
    """
    if len(groups) < 2:
        raise ValueError(f"one_way_anova needs at least 2 groups, got {len(groups)}")
    samples = [_sample(f"group {i}", g) for i, g in enumerate(groups)]
    result = stats.f_oneway(*samples, equal_var=equal_var)
    k = len(samples)
    sizes = np.array([s.size for s in samples], dtype=np.float64)
    if equal_var:
        df_within = float(sizes.sum() - k)
    else:
        w = sizes / np.array([s.var(ddof=1) for s in samples])
        lam = float(np.sum((1 - w / w.sum()) ** 2 / (sizes - 1)))
        df_within = (k * k - 1) / (3 * lam)
    everything = np.concatenate(samples)
    ss_between = float(sum(s.size * (s.mean() - everything.mean()) ** 2 for s in samples))
    ss_total = float(((everything - everything.mean()) ** 2).sum())
    return AnovaResult(
        float(result.statistic),
        float(result.pvalue),
        float(k - 1),
        df_within,
        ss_between / ss_total if ss_total > 0 else math.nan,
        "fisher" if equal_var else "welch",
    )


def welch_anova(*groups: Sequence[float]) -> AnovaResult:
    """Welch's one-way ANOVA (unequal variances); ``one_way_anova(..., equal_var=False)``."""
    return one_way_anova(*groups, equal_var=False)


def hedges_g(a, b) -> float:
    """Hedges' g of independent samples: Cohen's d times the exact small-sample correction
    J(df) = Gamma(df / 2) / (sqrt(df / 2) Gamma((df - 1) / 2)), df = n_a + n_b - 2 (Hedges 1981)."""
    a, b = _sample("a", a), _sample("b", b)
    df = a.size + b.size - 2
    correction = math.exp(math.lgamma(df / 2) - math.lgamma((df - 1) / 2)) / math.sqrt(df / 2)
    return correction * cohens_d(a, b)
