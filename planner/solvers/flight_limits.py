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


def speed_constraints(scenario: Scenario, dq, params: dict, length=None) -> list:
    """|dq[n]| <= δk V_max (``P1f``, ``P1g``) on the steps ``dq`` (N x 2 expression); adds the
    Parameters ``seg_max1`` and ``seg_max2`` (δ1 V_max and δ2 V_max) to ``params``. ``length``:
    an upper bound on |dq[n]| the caller already has (its cone stands for the norm's).

    One scalar per phase, not one per segment: every segment of a phase lasts δk, and fewer
    parameter entries make cvxpy's one-off DPP compilation cheaper.
    """
    params.update(seg_max1=cp.Parameter(nonneg=True), seg_max2=cp.Parameter(nonneg=True))
    if length is None:
        length = cp.norm(dq, 2, axis=1)
    N1 = scenario.N1  # both phases have at least one segment (N1, N2 >= 1)
    return [length[:N1] <= params["seg_max1"], length[N1:] <= params["seg_max2"]]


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
        # written as second-order cones directly: cvxpy's norm(...) <= b adds a variable and a
        # row per waypoint
        turn = dq[1:] - dq[:-1]
        params.update(turn_budget1=cp.Parameter(nonneg=True), turn_budget2=cp.Parameter(nonneg=True),
                      delta1=cp.Parameter(nonneg=True), delta2=cp.Parameter(nonneg=True),
                      switch_budget=cp.Parameter(nonneg=True))
        if N1 > 1:  # turns at waypoints 1..N1-1, inside phase 1
            cons.append(cp.SOC(params["turn_budget1"] * np.ones(N1 - 1), turn[:N1 - 1], axis=1))
        if N - 1 > N1:  # turns at waypoints N1+1..N-1, inside phase 2
            cons.append(cp.SOC(params["turn_budget2"] * np.ones(N - 1 - N1), turn[N1:], axis=1))
        switch = params["delta1"] * dq[N1] - params["delta2"] * dq[N1 - 1]  # at waypoint N1 (N2 >= 1)
        cons.append(cp.SOC(params["switch_budget"], switch))
    return cons


def set_flight_limits(scenario: Scenario, values: dict, alpha: float, length_unit: float, keep: float) -> None:
    """The limits' parameter values at phase split ``alpha`` into ``values`` (by parameter name),
    in units of ``length_unit`` m, each kept below its bound by the factor ``keep`` (a margin
    against solver inaccuracy)."""
    sc = scenario
    d1, d2 = (float(d) for d in model.slot_durations(alpha, sc.T, sc.N1, sc.N2))
    values["seg_max1"] = d1 * sc.V_max / length_unit * keep
    values["seg_max2"] = d2 * sc.V_max / length_unit * keep
    if sc.a_max is not None and sc.N > 1:  # the parameters acceleration_constraints adds
        a = sc.a_max / length_unit * keep
        values["turn_budget1"], values["turn_budget2"] = a * d1**2, a * d2**2
        values["delta1"], values["delta2"] = d1, d2
        values["switch_budget"] = a * d1 * d2 * 0.5 * (d1 + d2)
