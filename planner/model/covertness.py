"""Covertness against the radiometer warden (``binary hypothesis`` ... ``P1b``; docs/model.md §3)."""

from __future__ import annotations

import numpy as np


def detection_ratio(P_S, gain_SW, gain_RW, P_J_max):
    """λ(n) = P_S(n) |h̄_SW|² / (P̂ |h_RW(n)|²), the source's power at the warden over the largest
    jamming power there (dimensionless). DEP* = 1 - λ; the covert constraint is λ <= ε (``P1b``)."""
    return np.asarray(P_S, dtype=float) * gain_SW / (P_J_max * np.asarray(gain_RW, dtype=float))


def detection_error_probability(P_S, gain_SW, gain_RW, P_J_max):
    """Minimum detection error probability ξ*_W(n) = 1 - P_S |h̄_SW|² / (P̂ |h_RW(n)|²).

    The warden's optimal infinite-sample radiometer against the uniform jammer P_J ~ U[0, P̂]
    (the unlabelled equation above ``P1b``). Where P_S |h̄_SW|² >= P̂ |h_RW|² the warden separates
    the hypotheses perfectly and the DEP is 0, so the result is clipped to [0, 1].
    """
    return np.clip(1.0 - detection_ratio(P_S, gain_SW, gain_RW, P_J_max), 0.0, 1.0)


def covert_power_cap(gain_SW, gain_RW, ratio, P_J_max):
    """Largest P_S(n) meeting the covert constraint, λ_max P̂ |h_RW(n)|² / |h̄_SW|², in W (``P1b``, ``P2b``).

    ``ratio`` is λ_max: ε for the paper's constraint, or :func:`design_covert_ratio` of the
    scenario (what the planner designs against). Pass the robust gains |h̄_SW^sec|²,
    |h_RW^sec(n)|² for the robust constraint ``P2b``.
    """
    return ratio * P_J_max * np.asarray(gain_RW, dtype=float) / gain_SW


def design_covert_ratio(eps, covert_margin=0.0, criterion="mean", outage_max=None):
    """Largest ratio λ = P_S |h̄_SW|² / (P̂ |h_RW|²) a plan is designed for (dimensionless).

    The covert constraint of every scheme is λ(n) <= λ_max at the robust gains (``P2b`` with ε
    replaced by λ_max); the plan still claims covertness against ε. With the certification
    margin m (designing against ε(1 - m) so a finite Monte-Carlo check can decide), the
    criteria are (docs/model.md §12):

    - ``mean``: the paper's mean-channel DEP* = 1 - λ >= 1 - ε(1 - m), so λ_max = ε(1 - m).
    - ``outage``: the warden knows the block fading X = |ζ|² ~ Exp(1); its per-block DEP is
      max(0, 1 - λX) and P(DEP < 1 - ε) = P(X > ε/λ) = e^{-ε/λ}. Asking this to be <= δ
      (``outage_max``) gives λ <= ε / ln(1/δ); the plan keeps the mean constraint it claims as
      well, which binds only for δ > e^{-1}: λ_max = ε(1 - m) min(1, 1/ln(1/δ)).
    """
    base = np.asarray(eps, dtype=float) * (1.0 - covert_margin)
    if criterion == "mean":
        return base
    if criterion == "outage":
        if outage_max is None or not 0 < outage_max < 1:
            raise ValueError(f"outage_max: must lie in (0, 1) for the outage criterion, got {outage_max!r}")
        return base * min(1.0, 1.0 / np.log(1.0 / outage_max))
    raise ValueError(f"covert_criterion: unknown criterion {criterion!r} (known: mean, outage)")


def scenario_covert_ratio(scenario) -> float:
    """λ_max a plan of ``scenario`` is designed against: :func:`design_covert_ratio` of its ε,
    covert_margin, covert_criterion and outage_max (dimensionless)."""
    return float(design_covert_ratio(scenario.eps, scenario.covert_margin, scenario.covert_criterion,
                                     scenario.outage_max))
