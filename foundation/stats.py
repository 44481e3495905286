"""Confidence intervals, trial planning and interval verdicts.

Conventions: ``alpha`` is an error probability (1 - confidence) of a *two-sided* interval; a
check over S slots gives each slot alpha/S (Bonferroni), and a DEP = P_FA + P_MD interval gives
each of its two probabilities half of its slot's alpha again.
"""

from __future__ import annotations

import math

import numpy as np

from foundation.verdicts import FAIL, INCONCLUSIVE, PASS

#: Confidence of a check when none is given: of ``linksim check``, of a campaign's checks and of
#: the check a certified plan is designed for.
DEFAULT_CONFIDENCE = 0.99


def clopper_pearson(successes, trials, alpha):
    """Exact two-sided Clopper–Pearson interval (lower, upper) of a binomial proportion.

    Each tail has probability at most alpha/2. Vectorized over ``successes`` and ``trials``.
    """
    from scipy import special  # here: loading scipy.special costs a few tenths of a second (not scipy.stats: a second)

    k = np.asarray(successes, dtype=float)
    n = np.asarray(trials, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        lower = np.where(k > 0, special.betaincinv(k, n - k + 1, alpha / 2), 0.0)
        upper = np.where(k < n, special.betaincinv(k + 1, n - k, 1 - alpha / 2), 1.0)
    return lower, upper


def sum_of_probabilities_interval(k1, k2, trials, alpha):
    """Two-sided interval of p1 + p2 from two binomial counts at joint error ``alpha``.

    Each proportion gets a Clopper–Pearson interval at alpha/2 (Bonferroni split), so the
    interval [L1 + L2, min(1, U1 + U2)] holds with probability >= 1 - alpha whatever the
    dependence between the two counts (here P_FA and P_MD share their random draws).
    """
    lo1, hi1 = clopper_pearson(k1, trials, alpha / 2)
    lo2, hi2 = clopper_pearson(k2, trials, alpha / 2)
    return lo1 + lo2, np.minimum(1.0, hi1 + hi2)


def sum_of_probabilities_estimate(k1, k2, trials, alpha):
    """(estimate, lower, upper) of p1 + p2 from two binomial counts: (k1 + k2)/trials and
    :func:`sum_of_probabilities_interval` (e.g. a DEP = P_FA + P_MD from its two counts)."""
    lower, upper = sum_of_probabilities_interval(k1, k2, trials, alpha)
    return (k1 + k2) / trials, lower, upper


def empirical_bernstein_halfwidth(variance, trials, value_range, alpha):
    """Half-width of the two-sided empirical-Bernstein interval of a bounded mean.

    Maurer & Pontil (2009), Theorem 4, with each side at alpha/2: for i.i.d. samples in an
    interval of length ``value_range`` with unbiased sample variance V over n trials,
    |mean - E| <= sqrt(2 V ln(4/alpha) / n) + 7 range ln(4/alpha) / (3 (n - 1)) with probability
    >= 1 - alpha. Valid for every n >= 2, no normal approximation.
    """
    n = np.asarray(trials, dtype=float)
    log_term = math.log(4.0 / alpha)
    return np.sqrt(2.0 * np.asarray(variance) * log_term / n) + 7.0 * np.asarray(value_range) * log_term / (3.0 * (n - 1.0))


def bernstein_halfwidth_from_moments(mean, mean_square, trials, value_range, alpha):
    """:func:`empirical_bernstein_halfwidth` from the first two sample moments (1/n)Σx and
    (1/n)Σx² (of the samples or of any shift of them: the variance does not change), with the
    unbiased variance n/(n-1) x (mean_square - mean²); infinite for one trial, which says
    nothing beyond the range."""
    if trials <= 1:
        return np.full(np.shape(mean), np.inf)
    variance = np.maximum(mean_square - mean * mean, 0.0) * trials / (trials - 1)
    return empirical_bernstein_halfwidth(variance, trials, value_range, alpha)


def okamoto_trials(halfwidth, alpha):
    """Trials n with P(|p̂ - p| >= halfwidth) <= alpha for any p (Okamoto 1959: 2 exp(-2 n h²))."""
    return int(math.ceil(math.log(2.0 / alpha) / (2.0 * halfwidth**2)))


def zero_failure_trials(p_max, alpha):
    """Trials n such that zero failures in n trials shows P(failure) <= p_max at confidence 1 - alpha.

    (1 - p_max)^n <= alpha, the "rule of three" generalized.
    """
    return int(math.ceil(math.log(alpha) / math.log1p(-p_max)))


def zero_failure_upper(trials, alpha):
    """One-sided upper confidence bound on a failure probability after zero failures in ``trials``."""
    return -math.expm1(math.log(alpha) / trials)


def trials_to_decide(estimate, margin, alpha):
    """Rough number of trials that would make a Bernoulli-type interval narrower than |margin|."""
    from scipy import special

    if margin == 0:
        return None
    z = -special.ndtri(alpha / 4)
    var = max(estimate * (1.0 - estimate), 1e-300)
    return int(math.ceil(z * z * var / margin**2))


def verdict(lower, upper, bound):
    """PASS if the whole interval is at or above ``bound``, FAIL if wholly below, else INCONCLUSIVE."""
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    out = np.full(np.broadcast(lower, upper, bound).shape, INCONCLUSIVE, dtype=object)
    out[lower >= bound] = PASS
    out[upper < bound] = FAIL
    return out
