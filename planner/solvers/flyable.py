"""The flyable trajectory closest to a target path: speed and acceleration limits restored.

A start built from geometry (an orbit), or an over-relaxed AO step, may ask for more
speed or acceleration than the scenario allows at a given α. The closest flyable trajectory, in
the least-squares sense over the waypoints, is a second-order cone program: endpoints fixed,
|q[n] - q[n-1]| <= δk V_max and the acceleration constraint of the trajectory step at every
interior waypoint. It is compiled once per scenario (cvxpy Parameters, DPP) and re-solved for
each target and α: the AO projects several candidates per iteration.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cvxpy as cp
import numpy as np

from planner.scenario import Scenario
from planner.solvers.direct_clarabel import DirectClarabel
from planner.solvers.flight_limits import acceleration_constraints, set_flight_limits, speed_constraints
from planner.solvers.trajectory import CANON_BACKEND, LENGTH_UNIT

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
        p = {"target": cp.Parameter((N - 1, 2))}
        cons = speed_constraints(sc, dq, p) + acceleration_constraints(sc, dq, p)
        self.problem = cp.Problem(cp.Minimize(cp.sum_squares(self.inner - p["target"])), cons)
        self.direct = DirectClarabel(self.problem, p, {"inner": self.inner}, CANON_BACKEND)

    def __call__(self, target, alpha: float) -> "Projection":
        sc, L = self.scenario, LENGTH_UNIT
        values = {"target": np.asarray(target, dtype=float)[1:-1] / L}
        set_flight_limits(sc, values, alpha, L, 1 - MARGIN)
        # iterative refinement off: ~40 % faster here, and the answer is checked by the caller
        solution = self.direct.solve(values, {"iterative_refinement_enable": False})
        if solution.status != cp.OPTIMAL:
            return Projection(None, solution.clarabel_time)
        inner = solution.values["inner"] * L
        return Projection(np.vstack([sc.point("q_I"), inner, sc.point("q_F")]), solution.clarabel_time)


@dataclass(frozen=True)
class Projection:
    """The closest flyable waypoints q[0..N] (m), None if none was found, and the time inside
    Clarabel (its setup and solve, s)."""

    waypoints: np.ndarray | None
    solver_time: float


@lru_cache(maxsize=1)  # per process, one scenario at a time
def _projection(scenario: Scenario) -> FlyableProjection:
    return FlyableProjection(scenario)


def project_flyable(scenario: Scenario, target, alpha: float) -> Projection:
    """The trajectory nearest ``target`` that meets V_max and a_max at ``alpha`` (see
    :func:`flyable_trajectory`), with the solver time it took."""
    return _projection(scenario)(target, alpha)


def flyable_trajectory(scenario: Scenario, target, alpha: float) -> np.ndarray | None:
    """Waypoints q[0..N] (m) nearest ``target`` that meet V_max and a_max at ``alpha``; None
    if no such trajectory exists (or the solve fails)."""
    return project_flyable(scenario, target, alpha).waypoints
