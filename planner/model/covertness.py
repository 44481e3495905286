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


def covert_power_cap(gain_SW, gain_RW, eps, P_J_max):
    """Largest P_S(n) meeting the covert constraint, ε P̂ |h_RW(n)|² / |h̄_SW|², in W (``P1b``, ``P2b``).

    Pass the robust gains |h̄_SW^sec|², |h_RW^sec(n)|² for the robust constraint ``P2b``.
    """
    return eps * P_J_max * np.asarray(gain_RW, dtype=float) / gain_SW
