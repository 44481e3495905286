"""Channel power gains (``phase1abR``, ``phase2abR``, ``phase1StoW``, ``P2b``; docs/model.md §2).

All gains are linear power gains |h|² (dimensionless); positions in m.
"""

from __future__ import annotations

import numpy as np


def _squared_distance(q_relay, q_node):
    # explicit dx² + dy²: an order of magnitude faster than np.linalg.norm on (..., 2) arrays,
    # which matters for the Monte-Carlo verifier's millions of drawn positions
    q_relay = np.asarray(q_relay, dtype=float)
    q_node = np.asarray(q_node, dtype=float)
    dx = q_relay[..., 0] - q_node[..., 0]
    dy = q_relay[..., 1] - q_node[..., 1]
    return dx * dx + dy * dy


def _horizontal_distance(q_relay, q_node):
    return np.sqrt(_squared_distance(q_relay, q_node))


def air_to_ground_gain(q_relay, q_node, H, beta0):
    """LoS air-to-ground gain |h_XR(n)|² = β0 / (|q_R(n) - q_X|² + H²) (``phase1abR``, ``phase2abR``).

    ``q_relay`` has shape (..., 2) in m; the result has shape (...).
    """
    return beta0 / (_squared_distance(q_relay, q_node) + H**2)


def ground_to_ground_mean_gain(q_S, q_W, beta0, eta):
    """Mean S->W gain |h̄_SW|² = E|h_SW|² = β0 / |q_S - q_W|^η (``phase1StoW``, ``T_W``)."""
    d = _horizontal_distance(q_S, q_W)
    return beta0 / d**eta


def robust_source_warden_gain(q_S, q_W_hat, r_W, beta0, eta):
    """Worst-case S->W mean gain |h̄_SW^sec|² = β0 / (|q_S - q̂_W| - r_W)^η (below ``P2b``).

    The warden sits as close to S as its error disk allows. Requires r_W < |q_S - q̂_W|.
    """
    d = _horizontal_distance(q_S, q_W_hat) - r_W
    if np.any(d <= 0):
        raise ValueError("r_W must be smaller than |q_S - q_W|")
    return beta0 / d**eta


def robust_relay_warden_gain(q_relay, q_W_hat, r_W, H, beta0):
    """Worst-case R->W gain |h_RW^sec(n)|² = β0 / ((|q_R(n) - q̂_W| + r_W)² + H²) (below ``P2b``).

    The warden sits as far from the jamming relay as its disk allows.
    """
    d = _horizontal_distance(q_relay, q_W_hat) + r_W
    return beta0 / (d**2 + H**2)


def robust_relay_eavesdropper_gain(q_relay, q_E_hat, r_E, H, beta0):
    """Worst-case R->E gain |ĥ_RE(n)|² = β0 / (max(|q_R(n) - q̂_E| - r_E, 0)² + H²).

    ``phase2ratelowerbound`` with the max(·, 0) the paper omits (docs/model.md §2, §8.2): without it
    the bound is wrong when the relay is within r_E of q̂_E.
    """
    d = np.maximum(_horizontal_distance(q_relay, q_E_hat) - r_E, 0.0)
    return beta0 / (d**2 + H**2)
