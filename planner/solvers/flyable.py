"""The flyable trajectory closest to a target path: speed and acceleration limits restored.

A start built from geometry (an orbit, a detour), or an over-relaxed AO step, may ask for more
speed or acceleration than the scenario allows at a given α. The closest flyable trajectory, in
the least-squares sense over the waypoints, is a second-order cone program: endpoints fixed,
|q[n] - q[n-1]| <= δk V_max and the acceleration constraint of the trajectory step at every
interior waypoint. It is compiled once per scenario (cvxpy Parameters, DPP) and re-solved for
each target and α: the AO projects several candidates per iteration.
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np

from planner.scenario import Scenario
from planner.solvers.flight_limits import acceleration_constraints, set_flight_limits, speed_constraints

LENGTH_UNIT = 100.0  # m per scaled unit, as in the trajectory step
#: Fraction of the limits kept as margin, so that solver inaccuracy never yields a violation.
MARGIN = 1e-4


class FlyableProjection:
    """The projection problem of one scenario, compiled once; call it with (target, α)."""

    def __init__(self, scenario: Scenario):
        sc = self.scenario = scenario
        L, N = LENGTH_UNIT, sc.N
        self.inner = cp.Variable((N - 1, 2))
        q = cp.vstack([sc.point("q_I")[None, :] / L, self.inner, sc.point("q_F")[None, :] / L])
        dq = q[1:] - q[:-1]
        p = self.params = {"target": cp.Parameter((N - 1, 2))}
        cons = speed_constraints(sc, dq, p) + acceleration_constraints(sc, dq, p)
        self.problem = cp.Problem(cp.Minimize(cp.sum_squares(self.inner - p["target"])), cons)

    def __call__(self, target, alpha: float) -> np.ndarray | None:
        sc, p, L = self.scenario, self.params, LENGTH_UNIT
        p["target"].value = np.asarray(target, dtype=float)[1:-1] / L
        set_flight_limits(sc, p, alpha, L, 1 - MARGIN)
        try:
            self.problem.solve(solver=cp.CLARABEL, warm_start=False, canon_backend="COO")
        except cp.error.SolverError:
            return None
        if self.problem.status != cp.OPTIMAL:
            return None
        return np.vstack([sc.point("q_I"), self.inner.value * L, sc.point("q_F")])


_PROJECTIONS: dict[str, FlyableProjection] = {}  # per process, one scenario at a time


def flyable_trajectory(scenario: Scenario, target, alpha: float) -> np.ndarray | None:
    """Waypoints q[0..N] (m) nearest ``target`` that meet V_max and a_max at ``alpha``; None
    if no such trajectory exists (or the solve fails)."""
    key = scenario.model_dump_json()
    if key not in _PROJECTIONS:
        _PROJECTIONS.clear()
        _PROJECTIONS[key] = FlyableProjection(scenario)
    return _PROJECTIONS[key](target, alpha)
