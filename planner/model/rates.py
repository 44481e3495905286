"""Achievable covert and secure rates, in bit/s (``phase1rate``, ``phase2rate``,
``Averatelowerbound``, ``phase2ratelowerbound``; docs/model.md §4)."""

from __future__ import annotations

import numpy as np


def jamming_power_in_rate(P_J_max, mode="peak"):
    """The jamming power P̄_J the phase-1 rate bound assumes, in W (docs/model.md §4).

    ``peak`` uses P̂ (the bound then holds for every jamming draw); ``mean`` uses P̂/2 (holds on
    average over P_J ~ U[0, P̂]).
    """
    if mode == "peak":
        return float(P_J_max)
    if mode == "mean":
        return 0.5 * float(P_J_max)
    raise ValueError(f"jam_in_rate must be 'peak' or 'mean', got {mode!r}")


def phase1_rate_lower_bound(P_S, gain_SR, P_J_bar, psi, sigma2, B):
    """R1^sec(n) = B log2(1 + P_S(n)|h_SR(n)|² / (P̄_J ψ + σ²)), bit/s (``phase1rate``, Jensen step (a))."""
    snr = np.asarray(P_S, dtype=float) * gain_SR / (P_J_bar * psi + sigma2)
    return B * np.log2(1.0 + snr)


def secrecy_capacity_term(P_R, gain, sigma2, B):
    """B log2(1 + P_R |h|² / σ²), the rate of one link in phase 2, bit/s (``phase2rate``)."""
    return B * np.log2(1.0 + np.asarray(P_R, dtype=float) * gain / sigma2)


def phase2_secrecy_rate_lower_bound(P_R, gain_RD, gain_RE_robust, sigma2, B):
    """R2^sec(n) = R_D(n) - B log2(1 + P_R(n)|ĥ_RE(n)|²/σ²), bit/s (``phase2ratelowerbound``).

    May be negative where the eavesdropper's robust channel beats the destination's; the average
    rate takes its positive part.
    """
    return (secrecy_capacity_term(P_R, gain_RD, sigma2, B)
            - secrecy_capacity_term(P_R, gain_RE_robust, sigma2, B))


def phase1_average_rate(alpha, R1):
    """The phase-1 term of R̄, (α/N1) Σ_{n<=N1} R1^sec(n), bit/s (``Averatelowerbound``).

    The sum is over the last axis of ``R1`` (N1).
    """
    return alpha * np.asarray(R1, dtype=float).mean(axis=-1)


def phase2_average_rate(alpha, R2):
    """The phase-2 term of R̄, ((1-α)/N2) Σ_{n>N1} [R2^sec(n)]^+, bit/s (``Averatelowerbound``).

    The sum is over the last axis of ``R2`` (N2); negative slot rates count as 0.
    """
    return (1.0 - alpha) * np.maximum(np.asarray(R2, dtype=float), 0.0).mean(axis=-1)


def average_rate_lower_bound(alpha, R1, R2):
    """R̄ = min((α/N1) Σ R1^sec(n), ((1-α)/N2) Σ [R2^sec(n)]^+), bit/s (``Averatelowerbound``).

    The phase-1 and phase-2 sums are over the last axis of ``R1`` (N1) and ``R2`` (N2).
    """
    return np.minimum(phase1_average_rate(alpha, R1), phase2_average_rate(alpha, R2))
