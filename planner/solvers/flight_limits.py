"""The speed and acceleration limits as convex constraints on the waypoint steps, with α fixed.

One home for the constraints that the trajectory step (``P2.3.3``) and the closest-flyable
projection share: |q[n] - q[n-1]| <= δk V_max per segment (``P1f``, ``P1g``) and the acceleration
limit a_max at every interior waypoint (not in the paper; docs/model.md §1 and §11). Positions
are in the solvers' scaled length unit; the limits enter as cvxpy Parameters, so a compiled
problem is re-solved at another α by :func:`set_flight_limits`.
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np

from planner import model
from planner.scenario import Scenario


def speed_constraints(scenario: Scenario, dq, params: dict) -> list:
    """|dq[n]| <= δk V_max (``P1f``, ``P1g``) on the steps ``dq`` (N x 2 expression); adds the
    Parameter ``seg_max`` to ``params``."""
    params["seg_max"] = cp.Parameter(scenario.N, nonneg=True)  # δk V_max per segment
    return [cp.norm(dq, 2, axis=1) <= params["seg_max"]]


def acceleration_constraints(scenario: Scenario, dq, params: dict) -> list:
    """The acceleration limit at every interior waypoint (none without a limit); adds its
    Parameters to ``params``."""
    sc = scenario
    N, N1 = sc.N, sc.N1
    cons = []
    if sc.a_max is not None and N > 1:
        # |v(n+1) - v(n)| <= a_max (δ_n + δ_{n+1})/2 at every interior waypoint (keeps the plan
        # flyable by a multicopter; convex for fixed α). Inside phase k it is |dq(n+1) - dq(n)| <=
        # a_max δk², at the switch |δ1 dq(N1+1) - δ2 dq(N1)| <= a_max δ1 δ2 (δ1+δ2)/2: multiplied
        # out so that only two scalars multiply variables (DPP).
        turn = cp.norm(dq[1:] - dq[:-1], 2, axis=1)
        params.update(turn_budget=cp.Parameter(N - 1, nonneg=True), delta1=cp.Parameter(nonneg=True),
                      delta2=cp.Parameter(nonneg=True), switch_budget=cp.Parameter(nonneg=True))
        inside = np.r_[np.arange(N1 - 1), np.arange(N1, N - 1)].astype(int)
        if inside.size:
            cons.append(turn[inside] <= params["turn_budget"][inside])
        if N1 < N:
            cons.append(cp.norm(params["delta1"] * dq[N1] - params["delta2"] * dq[N1 - 1], 2)
                        <= params["switch_budget"])
    return cons


def set_flight_limits(scenario: Scenario, params: dict, alpha: float, length_unit: float, keep: float) -> None:
    """The limits' values at phase split ``alpha``, in units of ``length_unit`` m, each kept
    below its bound by the factor ``keep`` (a margin against solver inaccuracy)."""
    sc = scenario
    delta = model.segment_durations(alpha, sc.T, sc.N1, sc.N2)
    params["seg_max"].value = delta * sc.V_max / length_unit * keep
    if "turn_budget" in params:
        a = sc.a_max / length_unit * keep
        d1, d2 = float(delta[0]), float(delta[-1])
        params["turn_budget"].value = a * delta[:-1] * delta[1:]  # δk² inside a phase
        params["delta1"].value, params["delta2"].value = d1, d2
        params["switch_budget"].value = a * d1 * d2 * 0.5 * (d1 + d2)
