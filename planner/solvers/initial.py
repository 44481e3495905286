"""Feasible initial trajectories for the AO (docs/model.md §7, §8.6).

Each returns waypoints q[0..N] (m) and an α at which every segment respects V_max.
"""

from __future__ import annotations

import numpy as np

from planner import model
from planner.scenario import Scenario


def resample_polyline(points, n_segments: int) -> np.ndarray:
    """``n_segments`` + 1 points equally spaced by arc length along a polyline, shape (n+1, 2)."""
    points = np.asarray(points, dtype=float)
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    target = np.linspace(0.0, arc[-1], n_segments + 1)
    out = np.column_stack([np.interp(target, arc, points[:, k]) for k in range(2)])
    out[0], out[-1] = points[0], points[-1]
    return out


def two_phase_path(scenario: Scenario, phase1_points, phase2_points) -> np.ndarray:
    """Waypoints with phase 1 along ``phase1_points`` in N1 equal steps, then phase 2 in N2."""
    first = resample_polyline(phase1_points, scenario.N1)
    second = resample_polyline(phase2_points, scenario.N2)
    return np.vstack([first, second[1:]])


def feasible_alpha_interval(scenario: Scenario, waypoints) -> tuple[float, float]:
    """[β1, 1-β2]: the α for which both phases of ``waypoints`` respect V_max (``P3.1.2d/e``)."""
    sc = scenario
    lengths = model.segment_lengths(waypoints)
    beta1 = sc.N1 * lengths[:sc.N1].max() / (sc.T * sc.V_max)
    beta2 = sc.N2 * lengths[sc.N1:].max() / (sc.T * sc.V_max)
    return float(beta1), float(1 - beta2)


def straight_line(scenario: Scenario, split: float | None = None) -> np.ndarray:
    """q^I -> q^F in a straight line: N equal segments (the Ben2 trajectory, docs/model.md §7), or
    with phase 1 covering the fraction ``split`` of the line in N1 equal steps (then phase 2).

    Flown with α = ``split`` (or N1/N for equal segments) the speed is constant, so the start
    also meets an acceleration limit.
    """
    q_I, q_F = scenario.point("q_I"), scenario.point("q_F")
    if split is None:
        t = np.linspace(0.0, 1.0, scenario.N + 1)
    else:
        t = np.concatenate([np.linspace(0.0, split, scenario.N1 + 1),
                            np.linspace(split, 1.0, scenario.N2 + 1)[1:]])
    out = q_I + t[:, None] * (q_F - q_I)
    out[0], out[-1] = q_I, q_F
    return out


def smooth_polyline(points, iterations: int = 5) -> np.ndarray:
    """Chaikin corner cutting with the end points kept: a polyline with rounded corners."""
    pts = np.asarray(points, dtype=float)
    for _ in range(iterations):
        a, b = pts[:-1], pts[1:]
        cut = np.empty((2 * len(a), 2))
        cut[0::2] = 0.75 * a + 0.25 * b
        cut[1::2] = 0.25 * a + 0.75 * b
        pts = np.vstack([pts[:1], cut[1:-1], pts[-1:]])
    return pts


def source_bow(scenario: Scenario, hub_fraction: float = 0.2) -> np.ndarray:
    """Phase 1 bent toward the source: q^I -> q_S -> a hub ``hub_fraction`` of the way from q_D
    to q̂_W, corners rounded (Chaikin), in N1 equal steps; waypoints q[0..N1] (m).

    Started from the straight line, the AO leaves phase 1 close to the line
    q^I -> D; where the covert constraint is tight (small P̂ or ε) a phase 1 bent further toward
    S, which the AO reaches from this start, is worth up to 0.7 % more (the random-start column
    of ``benchmarks/results/planner-quality.md``). The hub, close to D on the side of W, is where
    the phase-1 ends of the converged plans lie; :func:`orbit_path` then takes phase 2 round D.
    """
    sc = scenario
    q_D = sc.point("q_D")
    hub = q_D + hub_fraction * (sc.point("q_W") - q_D)
    curve = smooth_polyline([sc.point("q_I"), sc.point("q_S"), hub])
    return resample_polyline(curve, sc.N1)


def orbit_path(scenario: Scenario, alpha: float, orbit_speed: float, transit_speed: float,
               phase1) -> np.ndarray:
    """Phase 1 as given (waypoints q[0..N1], m), phase 2 over to a circle around q_D, round it,
    and on to q^F.

    The circle's radius is v²/a_max (the tightest turn at the orbit speed; v δ2 / 2 without a
    limit). Phase 2's N2 equal-time segments are laid out by arc length: the transit legs at
    ``transit_speed``, the orbit at ``orbit_speed`` (m/s). The path is a target, not necessarily
    flyable: :func:`planner.solvers.flyable.flyable_trajectory` makes it so.
    """
    sc = scenario
    q_F, q_D = sc.point("q_F"), sc.point("q_D")
    phase1 = np.asarray(phase1, dtype=float)
    hub = phase1[-1]
    delta2 = float(model.slot_durations(alpha, sc.T, sc.N1, sc.N2)[1])
    radius = orbit_speed**2 / sc.a_max if sc.a_max is not None else 0.5 * orbit_speed * delta2
    entry_dir = (hub - q_D) / max(np.linalg.norm(hub - q_D), 1e-9)
    entry = q_D + radius * entry_dir
    leg_in = np.linalg.norm(entry - hub)
    leg_out = max(np.linalg.norm(q_F - q_D) - radius, 0.0)
    step_transit = transit_speed * delta2
    n_in = int(np.ceil(leg_in / step_transit))
    n_out = int(np.ceil(leg_out / step_transit))
    n_orbit = sc.N2 - n_in - n_out
    if n_orbit < 1:  # no time to circle: straight over q_D
        return np.vstack([phase1, resample_polyline([hub, q_D, q_F], sc.N2)[1:]])
    # phase 2: hub -> entry (n_in steps), n_orbit steps round the circle, exit -> q_F (n_out)
    inbound = hub + np.linspace(0.0, 1.0, n_in + 1)[1:, None] * (entry - hub)
    start_angle = np.arctan2(entry_dir[1], entry_dir[0])
    arc = orbit_speed * delta2 / max(radius, 1e-9)  # angle per step (rad)
    angles = start_angle + arc * np.arange(1, n_orbit + 1)
    circle = q_D + radius * np.column_stack([np.cos(angles), np.sin(angles)])
    exit_point = circle[-1]
    outbound = exit_point + np.linspace(0.0, 1.0, n_out + 1)[1:, None] * (q_F - exit_point)
    phase2 = np.vstack([inbound, circle, outbound])
    out = np.vstack([phase1, phase2])
    out[-1] = q_F
    return out
