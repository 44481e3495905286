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

from planner import model
from planner.scenario import Scenario

LENGTH_UNIT = 100.0  # m per scaled unit, as in the trajectory step
#: Fraction of the limits kept as margin, so that solver inaccuracy never yields a violation.
MARGIN = 1e-4


class FlyableProjection:
    """The projection problem of one scenario, compiled once; call it with (target, α)."""

    def __init__(self, scenario: Scenario):
        sc = self.scenario = scenario
        L, N, N1 = LENGTH_UNIT, sc.N, sc.N1
        self.inner = cp.Variable((N - 1, 2))
        q = cp.vstack([sc.point("q_I")[None, :] / L, self.inner, sc.point("q_F")[None, :] / L])
        dq = q[1:] - q[:-1]
        p = self.params = {"target": cp.Parameter((N - 1, 2)), "seg_max": cp.Parameter(N, nonneg=True)}
        cons = [cp.norm(dq, 2, axis=1) <= p["seg_max"]]
        if sc.a_max is not None and N > 1:
            # the trajectory step's acceleration constraint (trajectory._acceleration_constraints)
            p.update(turn_budget=cp.Parameter(N - 1, nonneg=True), delta1=cp.Parameter(nonneg=True),
                     delta2=cp.Parameter(nonneg=True), switch_budget=cp.Parameter(nonneg=True))
            turn = cp.norm(dq[1:] - dq[:-1], 2, axis=1)
            inside = np.r_[np.arange(N1 - 1), np.arange(N1, N - 1)].astype(int)
            if inside.size:
                cons.append(turn[inside] <= p["turn_budget"][inside])
            if N1 < N:
                cons.append(cp.norm(p["delta1"] * dq[N1] - p["delta2"] * dq[N1 - 1], 2) <= p["switch_budget"])
        self.problem = cp.Problem(cp.Minimize(cp.sum_squares(self.inner - p["target"])), cons)

    def __call__(self, target, alpha: float) -> np.ndarray | None:
        sc, p, L = self.scenario, self.params, LENGTH_UNIT
        keep = 1 - MARGIN
        delta = model.segment_durations(alpha, sc.T, sc.N1, sc.N2)
        p["target"].value = np.asarray(target, dtype=float)[1:-1] / L
        p["seg_max"].value = delta * sc.V_max / L * keep
        if "turn_budget" in p:
            a = sc.a_max / L * keep
            d1, d2 = float(delta[0]), float(delta[-1])
            p["turn_budget"].value = a * delta[:-1] * delta[1:]
            p["delta1"].value, p["delta2"].value = d1, d2
            p["switch_budget"].value = a * d1 * d2 * 0.5 * (d1 + d2)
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
