"""The three schemes of the paper's §V: Prop, Ben1 and Ben2, each returning a :class:`Plan`.

- ``ben2``: the straight-line trajectory fixed; α and powers optimized.
- ``ben1``: α fixed (default 0.5); trajectory and powers optimized.
- ``prop``: everything optimized, run from several feasible starts (the Ben2 solution, a detour
  through the S/W area, the Ben1 solution) keeping the best, so it is never below either
  benchmark on the same scenario (docs/model.md §8.6).
"""

from __future__ import annotations

import time
from dataclasses import replace

from planner.design import Design, violations
from planner.plan import SCHEMES, Plan
from planner.scenario import Scenario
from planner.solvers import initial, portfolio
from planner.solvers.ao import AOResult, AOSettings, run_ao
from planner.solvers.portfolio import detour_start
from planner.solvers.trajectory import TrajectorySCA

BEN1_ALPHA = 0.5
SOLVER_NAME = "CLARABEL via cvxpy (DPP)"


class InfeasibleScenario(ValueError):
    """No feasible starting design exists for the requested scheme."""


def straight_start(scenario: Scenario, alpha: float | None = None) -> Design:
    """The straight line flown at constant speed: N equal segments with α = N1/N (the Ben2
    trajectory), or, for a fixed ``alpha`` (Ben1), phase 1 covering that fraction of the line."""
    if alpha is None:
        w = initial.straight_line(scenario)
        a = scenario.N1 / scenario.N
    else:
        w = initial.straight_line(scenario, split=alpha)
        a = alpha
    lo, hi = initial.feasible_alpha_interval(scenario, w)
    if not lo <= a <= hi:
        raise InfeasibleScenario(
            f"alpha: the straight line q_I -> q_F cannot be flown with alpha = {a:g} "
            f"within T = {scenario.T:g} s at V_max = {scenario.V_max:g} m/s")
    return portfolio.design_at(scenario, w, a)


def _solver_block(results: list[AOResult], wall: float, power_method: str) -> dict:
    return {
        "name": SOLVER_NAME,
        "statuses": [s for r in results for s in r.statuses],
        "solver_time": sum(r.solver_time for r in results),
        "cpu_time": sum(r.cpu_time for r in results),  # the AO's processes, summed
        "wall_time": wall,
        "iterations": sum(r.iterations for r in results),
        "retries": sum(r.retries for r in results),
        "retimed_solves": sum(r.retimed_solves for r in results),
        "power_method": power_method,
        "notes": [n for r in results for n in r.notes],
    }


def solve(scenario: Scenario, scheme: str = "prop", power_method: str = "closed-form",
          max_iterations: int = 60, ben1_alpha: float = BEN1_ALPHA, workers: int = 1,
          warm_start: Design | None = None, joint_power: bool = True) -> Plan:
    """Plan ``scenario`` with ``scheme``; every returned plan is feasible.

    For ``prop``: ``workers`` processes run the start portfolio (the plan does not depend on
    the number), ``warm_start`` adds a caller's feasible design to it (e.g. the neighbouring
    point's plan in a sweep); every start runs to convergence.
    ``joint_power=False`` uses the paper's trajectory step with P_S held.
    """
    if scheme not in SCHEMES:
        raise ValueError(f"scheme must be one of {', '.join(SCHEMES)}, got {scheme!r}")
    t0 = time.perf_counter()
    settings = AOSettings(power_method=power_method, max_iterations=max_iterations,
                          joint_power=joint_power)
    runs: list[tuple[str, AOResult]] = []
    if scheme == "ben2":
        best = run_ao(scenario, straight_start(scenario), replace(settings, optimize_trajectory=False),
                      label="straight")
        runs.append(("straight", best))
    elif scheme == "ben1":
        traj = TrajectorySCA(scenario, joint_power=joint_power)
        held = replace(settings, optimize_alpha=False)
        best = run_ao(scenario, straight_start(scenario, ben1_alpha), held, traj, label="straight")
        runs.append(("straight", best))
        if warm_start is not None and warm_start.alpha == ben1_alpha and not violations(scenario, warm_start):
            warm = run_ao(scenario, warm_start, held, traj, label="warm")
            runs.append(("warm", warm))
            best = max((best, warm), key=lambda r: r.cse)
    else:
        # Ben2's and every held start's (Ben1's) solutions are feasible points of Prop, so the
        # portfolio can only end above them (docs/model.md: Prop is never below a benchmark).
        ben2 = run_ao(scenario, straight_start(scenario), replace(settings, optimize_trajectory=False),
                      label="ben2")
        runs.append(("ben2", ben2))
        jobs = portfolio.portfolio(scenario, ben2.design, ben1_alpha, warm_start)
        outcome = portfolio.run_portfolio(scenario, jobs, settings, workers=workers)
        runs += [(job.label, job.result) for job in outcome.jobs]
        best = outcome.best.result
    wall = time.perf_counter() - t0
    results = [r for _, r in runs]
    chosen = best.trace[0]["start"]
    starts = tuple({"start": label, "cse": r.cse, "alpha": r.design.alpha, "iterations": r.iterations,
                    "converged": r.converged, "used": label == chosen} for label, r in runs)
    solver = _solver_block(results, wall, power_method)
    solver["workers"] = workers
    if not best.converged:
        solver["notes"].append(f"stopped at the iteration cap ({max_iterations}) before the gain "
                               f"in φ fell to ξ̂ = {scenario.xi:g}")
    return Plan(scheme=scheme, scenario=scenario, design=best.design, trace=tuple(best.trace),
                solver=solver,
                starts=starts if scheme == "prop" or len(runs) > 1 else ())
