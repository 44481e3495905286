"""Optimal flight period T — the paper's stated future work (its §VI, Fig. 6).

φ(T) rises while the extra time buys rate faster than it costs energy, then falls. T is
searched on a grid over a range, then refined by a bounded scalar search around the best grid
point; every evaluation is a full solve of the scheme at that T.
"""

from __future__ import annotations

import math
from dataclasses import replace

from scipy.optimize import minimize_scalar

from planner.plan import Plan
from planner.scenario import Scenario, ScenarioError
from planner.solvers.schemes import InfeasibleScenario, solve

DEFAULT_T_MAX = 200.0


def default_T_range(scenario: Scenario) -> tuple[float, float]:
    """About 1.5x the shortest possible flight up to 200 s (or 2x the scenario's T if larger)."""
    shortest = math.dist(scenario.q_I, scenario.q_F) / scenario.V_max
    return max(1.5 * shortest, 1.0), max(DEFAULT_T_MAX, 2 * scenario.T)


def optimize_flight_period(scenario: Scenario, scheme: str = "prop", T_range=None,
                           n_grid: int = 8, refine_evaluations: int = 6, **solve_kw) -> Plan:
    """Best plan over T in ``T_range``, with the evaluated φ(T) curve in ``plan.T_curve``."""
    lo, hi = T_range if T_range is not None else default_T_range(scenario)
    if not (0 < lo < hi) or n_grid < 2:
        raise ScenarioError(f"--T-range: need 0 < LO < HI and at least 2 grid points, got {lo}, {hi}, {n_grid}")
    plans: dict[float, Plan] = {}
    curve: list[dict] = []

    def at(T: float) -> float:
        T = float(T)
        if T in plans:
            return plans[T].evaluation().cse
        try:
            sc_T = scenario.replace(T=T)
            plan = solve(sc_T, scheme, **solve_kw)
        except (ScenarioError, InfeasibleScenario) as err:
            curve.append({"T": T, "cse": None, "note": str(err)})
            return -math.inf
        plans[T] = plan
        ev = plan.evaluation()
        curve.append({"T": T, "cse": ev.cse, "alpha": plan.alpha, "rate_avg": ev.rate_avg,
                      "energy": ev.energy})
        return ev.cse

    grid = [lo + (hi - lo) * k / (n_grid - 1) for k in range(n_grid)]
    values = [at(T) for T in grid]
    best_k = max(range(n_grid), key=values.__getitem__)
    if not math.isfinite(values[best_k]):
        raise ScenarioError(f"T: no feasible plan for any T in [{lo:g}, {hi:g}] s")
    a = grid[max(best_k - 1, 0)]
    b = grid[min(best_k + 1, n_grid - 1)]
    if refine_evaluations > 0 and b > a:
        minimize_scalar(lambda T: -at(T), bounds=(a, b), method="bounded",
                        options={"maxiter": refine_evaluations, "xatol": 1e-3 * (hi - lo)})
    best_T = max(plans, key=lambda T: plans[T].evaluation().cse)
    best = plans[best_T]
    curve.sort(key=lambda p: p["T"])
    solver = dict(best.solver)
    solver["notes"] = list(solver.get("notes", [])) + [
        f"--optimize-T: {len(plans)} solves over T in [{lo:g}, {hi:g}] s, best T = {best_T:.4g} s"]
    return replace(best, T_curve=tuple(curve), solver=solver)
