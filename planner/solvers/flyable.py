"""The flyable trajectory closest to a target path: speed and acceleration limits restored.

A start built from geometry (an orbit, a detour) may ask for more speed or acceleration than the
scenario allows at a given α. The closest flyable trajectory, in the least-squares sense over the
waypoints, is a second-order cone program: endpoints fixed, |q[n] - q[n-1]| <= δk V_max and the
acceleration constraint of the trajectory step at every interior waypoint.
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np

from planner import model
from planner.scenario import Scenario

LENGTH_UNIT = 100.0  # m per scaled unit, as in the trajectory step
#: Fraction of the limits kept as margin, so that solver inaccuracy never yields a violation.
MARGIN = 1e-4


def flyable_trajectory(scenario: Scenario, target, alpha: float) -> np.ndarray | None:
    """Waypoints q[0..N] (m) nearest ``target`` that meet V_max and a_max at ``alpha``; None
    if no such trajectory exists (or the solve fails)."""
    sc = scenario
    L = LENGTH_UNIT
    target = np.asarray(target, dtype=float) / L
    delta = model.segment_durations(alpha, sc.T, sc.N1, sc.N2)
    inner = cp.Variable((sc.N - 1, 2))
    q = cp.vstack([sc.point("q_I")[None, :] / L, inner, sc.point("q_F")[None, :] / L])
    dq = q[1:] - q[:-1]
    keep = 1 - MARGIN
    cons = [cp.norm(dq, 2, axis=1) <= delta * sc.V_max / L * keep]
    if sc.a_max is not None and sc.N > 1:
        a = sc.a_max / L * keep
        d1, d2 = float(delta[0]), float(delta[-1])
        turn = cp.norm(dq[1:] - dq[:-1], 2, axis=1)
        inside = np.r_[np.arange(sc.N1 - 1), np.arange(sc.N1, sc.N - 1)].astype(int)
        if inside.size:
            cons.append(turn[inside] <= a * delta[:-1][inside] * delta[1:][inside])
        if sc.N1 < sc.N:
            cons.append(cp.norm(d1 * dq[sc.N1] - d2 * dq[sc.N1 - 1], 2) <= a * d1 * d2 * 0.5 * (d1 + d2))
    problem = cp.Problem(cp.Minimize(cp.sum_squares(inner - target[1:-1])), cons)
    try:
        problem.solve(solver=cp.CLARABEL, warm_start=False)
    except cp.error.SolverError:
        return None
    if problem.status != cp.OPTIMAL:
        return None
    out = np.vstack([sc.point("q_I"), inner.value * L, sc.point("q_F")])
    return out
