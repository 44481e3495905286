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


def farthest_squared_distance(q_relay, q_node, r_R):
    """Squared horizontal distance from ``q_node`` to the farthest point of the disk of radius r_R
    around ``q_relay``, (|q_R - q_X| + r_R)², in the units of the positions (docs/model.md §13).

    The worst case of a link whose gain falls with distance when the relay's true position is only
    known to within r_R. With r_R = 0 this is |q_R - q_X|², bit for bit.
    """
    if not np.any(r_R):
        return _squared_distance(q_relay, q_node)
    d = _horizontal_distance(q_relay, q_node) + r_R
    return d * d


def nearest_distance(q_relay, q_node, r_node, r_R=0.0):
    """Horizontal distance from ``q_relay`` to the nearest point of the disk of radius r_node
    around ``q_node``, the relay anywhere within r_R of ``q_relay``: max(|q_R - q_X| - r_node - r_R, 0),
    in the units of the positions (docs/model.md §2, §13; the worst case of an eavesdropper)."""
    return np.maximum(_horizontal_distance(q_relay, q_node) - r_node - r_R, 0.0)


def air_to_ground_gain(q_relay, q_node, H, beta0):
    """LoS air-to-ground gain |h_XR(n)|² = β0 / (|q_R(n) - q_X|² + H²) (``phase1abR``, ``phase2abR``).

    ``q_relay`` has shape (..., 2) in m; the result has shape (...).
    """
    return beta0 / (_squared_distance(q_relay, q_node) + H**2)


def robust_air_to_ground_gain(q_relay, q_node, r_R, H, beta0):
    """Worst-case LoS gain of a relay within r_R of ``q_relay``: β0 / ((|q_R(n) - q_X| + r_R)² + H²).

    The relay's true position is anywhere in the disk of radius r_R around its planned waypoint
    (docs/model.md §13), so the S->R and R->D links are bounded at the farthest point of that
    disk. With r_R = 0 this is :func:`air_to_ground_gain`, bit for bit.
    """
    return beta0 / (farthest_squared_distance(q_relay, q_node, r_R) + H**2)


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


def robust_relay_warden_gain(q_relay, q_W_hat, r_W, H, beta0, r_R=0.0):
    """Worst-case R->W gain |h_RW^sec(n)|² = β0 / ((|q_R(n) - q̂_W| + r_W + r_R)² + H²) (below ``P2b``).

    The warden sits as far from the jamming relay as its disk allows, and the relay, anywhere
    within r_R of its waypoint (docs/model.md §13), as far from the warden as its own disk allows.
    """
    d = _horizontal_distance(q_relay, q_W_hat) + r_W + r_R
    return beta0 / (d**2 + H**2)


def robust_relay_eavesdropper_gain(q_relay, q_E_hat, r_E, H, beta0, r_R=0.0):
    """Worst-case R->E gain |ĥ_RE(n)|² = β0 / (max(|q_R(n) - q̂_E| - r_E - r_R, 0)² + H²).

    ``phase2ratelowerbound`` with the max(·, 0) the paper omits (docs/model.md §2, §8.2): without it
    the bound is wrong when the relay is within r_E of q̂_E. The relay's own error disk of radius
    r_R (docs/model.md §13) brings it closer to the eavesdropper by up to r_R.
    """
    d = nearest_distance(q_relay, q_E_hat, r_E, r_R)
    return beta0 / (d**2 + H**2)
