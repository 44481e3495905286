"""Statistics of the Monte-Carlo verifier: intervals, trial planning, verdicts."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats as sps

from foundation import stats
from foundation.verdicts import combine


def test_clopper_pearson_matches_scipy_exact_interval():
    for k, n in [(0, 10), (3, 10), (10, 10), (991, 1000), (5, 100000)]:
        lo, hi = stats.clopper_pearson(k, n, 0.01)
        ref = sps.binomtest(k, n).proportion_ci(confidence_level=0.99, method="exact")
        assert float(lo) == pytest.approx(ref.low, rel=1e-9, abs=1e-15)
        assert float(hi) == pytest.approx(ref.high, rel=1e-9, abs=1e-15)


def test_clopper_pearson_coverage_and_a_wrong_value_outside():
    rng = np.random.default_rng(5)
    p, n, alpha = 0.0123, 2000, 0.05
    k = rng.binomial(n, p, size=4000)
    lo, hi = stats.clopper_pearson(k, n, alpha)
    miss = np.mean((p < lo) | (p > hi))
    assert miss <= alpha  # exact intervals are conservative
    # negative control: a value far from the truth is excluded almost always
    assert np.mean((3 * p >= lo) & (3 * p <= hi)) < 0.01


def test_sum_of_probabilities_interval_covers_the_sum_with_shared_draws():
    rng = np.random.default_rng(7)
    n, alpha, misses = 500, 0.1, 0
    for _ in range(2000):
        u = rng.random(n)
        k1, k2 = np.count_nonzero(u < 0.2), np.count_nonzero(u > 0.7)  # dependent counts
        lo, hi = stats.sum_of_probabilities_interval(k1, k2, n, alpha)
        misses += not (lo <= 0.5 <= hi)
    assert misses / 2000 <= alpha


def test_empirical_bernstein_covers_and_is_honest_about_range():
    rng = np.random.default_rng(3)
    alpha, n, reps = 0.05, 400, 3000
    x = rng.beta(2.0, 30.0, size=(reps, n))  # in [0, 1], true mean 2/32
    hw = stats.empirical_bernstein_halfwidth(x.var(axis=1, ddof=1), n, 1.0, alpha)
    miss = np.mean(np.abs(x.mean(axis=1) - 2 / 32) > hw)
    assert miss <= alpha
    # a wider range can only widen the interval
    assert stats.empirical_bernstein_halfwidth(0.01, n, 2.0, alpha) > stats.empirical_bernstein_halfwidth(0.01, n, 1.0, alpha)


def test_trial_planning_bounds():
    n = stats.okamoto_trials(0.01, 0.001)
    assert 2 * math.exp(-2 * n * 0.01**2) <= 0.001 < 2 * math.exp(-2 * (n - 1) * 0.01**2)
    m = stats.zero_failure_trials(1e-3, 0.01)
    assert (1 - 1e-3) ** m <= 0.01 < (1 - 1e-3) ** (m - 1)
    assert stats.zero_failure_upper(m, 0.01) <= 1e-3
    assert stats.zero_failure_upper(m - 1, 0.01) > 1e-3


def test_verdicts_and_their_combination():
    v = stats.verdict([0.991, 0.985, 0.989], [0.995, 0.988, 0.992], 0.99)
    assert list(v) == ["PASS", "FAIL", "INCONCLUSIVE"]
    assert combine(["PASS", "INCONCLUSIVE"]) == "INCONCLUSIVE"
    assert combine(["PASS", "FAIL", "INCONCLUSIVE"]) == "FAIL"
    assert combine(["PASS", "PASS"]) == "PASS"
