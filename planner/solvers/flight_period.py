"""Optimal flight period T — the paper's stated future work (its §VI, Fig. 6).

φ(T) rises while the extra time buys rate faster than it costs energy, then falls. T is
searched on a grid over a range, then refined by a bounded scalar search around the best grid
point; every evaluation is a full solve of the scheme at that T.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from scipy.optimize import minimize_scalar

from planner.design import evaluate
from planner.scenario import Scenario, ScenarioError
from planner.solvers.options import SolveOptions
from planner.solvers.schemes import InfeasibleScenario, SchemeSolution, solve

DEFAULT_T_MAX = 200.0


def default_T_range(scenario: Scenario) -> tuple[float, float]:
    """About 1.5x the shortest possible flight up to 200 s (or 2x the scenario's T if larger)."""
    shortest = math.dist(scenario.q_I, scenario.q_F) / scenario.V_max
    return max(1.5 * shortest, 1.0), max(DEFAULT_T_MAX, 2 * scenario.T)


@dataclass(frozen=True)
class PeriodSearch:
    """How the flight period is searched: ``T_range`` (s; None: :func:`default_T_range`), the
    grid points, then at most ``refine_evaluations`` solves of the bounded scalar refinement."""

    T_range: tuple[float, float] | None = None
    n_grid: int = 8
    refine_evaluations: int = 6


@dataclass(frozen=True)
class PeriodSolution:
    """The best solution over T, the evaluated φ(T) curve (one row per T, sorted), the number of
    solves made and the range searched (s)."""

    best: SchemeSolution
    curve: tuple[dict, ...]
    solves: int
    T_range: tuple[float, float]


def optimize_flight_period(scenario: Scenario, scheme: str = "prop", search: PeriodSearch = PeriodSearch(),
                           options: SolveOptions = SolveOptions()) -> PeriodSolution:
    """The best solution of ``scheme`` over T (see the module docstring)."""
    lo, hi = search.T_range if search.T_range is not None else default_T_range(scenario)
    n_grid = search.n_grid
    if not (0 < lo < hi) or n_grid < 2:  # a PeriodSearch from Python is not checked by the CLI
        raise ScenarioError(f"--T-range: need 0 < LO < HI and at least 2 grid points, got {lo}, {hi}, {n_grid}")
    solutions: dict[float, SchemeSolution] = {}
    curve: list[dict] = []

    def at(T: float) -> float:
        T = float(T)
        if T in solutions:
            return _evaluation(solutions[T]).cse
        try:
            solution = solve(scenario.replace(T=T), scheme, options)
        except (ScenarioError, InfeasibleScenario) as err:
            curve.append({"T": T, "cse": None, "note": str(err)})
            return -math.inf
        solutions[T] = solution
        ev = _evaluation(solution)
        curve.append({"T": T, "cse": ev.cse, "alpha": solution.best.design.alpha, "rate_avg": ev.rate_avg,
                      "energy": ev.energy})
        return ev.cse

    grid = [lo + (hi - lo) * k / (n_grid - 1) for k in range(n_grid)]
    values = [at(T) for T in grid]
    best_k = max(range(n_grid), key=values.__getitem__)
    if not math.isfinite(values[best_k]):
        raise ScenarioError(f"T: no feasible plan for any T in [{lo:g}, {hi:g}] s")
    a = grid[max(best_k - 1, 0)]
    b = grid[min(best_k + 1, n_grid - 1)]
    if search.refine_evaluations > 0 and b > a:
        minimize_scalar(lambda T: -at(T), bounds=(a, b), method="bounded",
                        options={"maxiter": search.refine_evaluations, "xatol": 1e-3 * (hi - lo)})
    best_T = max(solutions, key=lambda T: _evaluation(solutions[T]).cse)
    return PeriodSolution(best=solutions[best_T], curve=tuple(sorted(curve, key=lambda p: p["T"])),
                          solves=len(solutions), T_range=(lo, hi))


def _evaluation(solution: SchemeSolution):
    return evaluate(solution.scenario, solution.best.design)
