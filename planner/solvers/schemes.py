"""The three schemes of the paper's §V: Prop, Ben1 and Ben2, each returning a :class:`Plan`.

- ``ben2``: the straight-line trajectory fixed; α and powers optimized.
- ``ben1``: α fixed (default 0.5); trajectory and powers optimized.
- ``prop``: everything optimized, run from several feasible starts (the Ben2 solution, a detour
  through the S/W area, the Ben1 solution) keeping the best, so it is never below either
  benchmark on the same scenario (docs/model.md §8.6).
"""

from __future__ import annotations

import time

from planner.design import Design
from planner.plan import SCHEMES, Plan
from planner.scenario import Scenario
from planner.solvers import initial
from planner.solvers.ao import AOResult, AOSettings, run_ao
from planner.solvers.power import closed_form_powers
from planner.solvers.trajectory import TrajectorySCA

BEN1_ALPHA = 0.5
#: AO iterations each Prop start runs before only the best start is run on.
PROBE_ITERATIONS = 4
SOLVER_NAME = "CLARABEL via cvxpy (DPP)"


class InfeasibleScenario(ValueError):
    """No feasible starting design exists for the requested scheme."""


def _start(scenario: Scenario, waypoints, alpha: float) -> Design:
    P_S, P_R = closed_form_powers(scenario, waypoints)
    return Design(alpha=alpha, waypoints=waypoints, P_S=P_S, P_R=P_R)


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
    return _start(scenario, w, a)


def detour_start(scenario: Scenario) -> Design | None:
    found = initial.detour_through_source(scenario)
    return None if found is None else _start(scenario, *found)


def _joined(first: AOResult, rest: AOResult) -> AOResult:
    """One AO history from a probe and its continuation (iterations renumbered)."""
    offset = first.iterations
    trace = first.trace + [{**row, "iteration": row["iteration"] + offset, "start": first.trace[0]["start"]}
                           for row in rest.trace[1:]]
    return AOResult(design=rest.design, cse=rest.cse, trace=trace,
                    statuses=first.statuses + rest.statuses,
                    solver_time=first.solver_time + rest.solver_time,
                    iterations=first.iterations + rest.iterations, retries=first.retries + rest.retries,
                    notes=first.notes + rest.notes, converged=rest.converged)


def _solver_block(results: list[AOResult], wall: float, power_method: str) -> dict:
    return {
        "name": SOLVER_NAME,
        "statuses": [s for r in results for s in r.statuses],
        "solver_time": sum(r.solver_time for r in results),
        "wall_time": wall,
        "iterations": sum(r.iterations for r in results),
        "retries": sum(r.retries for r in results),
        "power_method": power_method,
        "notes": [n for r in results for n in r.notes],
    }


def solve(scenario: Scenario, scheme: str = "prop", power_method: str = "closed-form",
          max_iterations: int = 60, ben1_alpha: float = BEN1_ALPHA) -> Plan:
    """Plan ``scenario`` with ``scheme``; every returned plan is feasible."""
    if scheme not in SCHEMES:
        raise ValueError(f"scheme must be one of {', '.join(SCHEMES)}, got {scheme!r}")
    t0 = time.perf_counter()
    traj = None if scheme == "ben2" else TrajectorySCA(scenario)
    runs: list[tuple[str, AOResult]] = []

    def run(label: str, start: Design, **kw) -> AOResult:
        kw.setdefault("max_iterations", max_iterations)
        settings = AOSettings(power_method=power_method, **kw)
        res = run_ao(scenario, start, settings, traj, label=label)
        runs.append((label, res))
        return res

    if scheme == "ben2":
        best = run("straight", straight_start(scenario), optimize_trajectory=False)
    elif scheme == "ben1":
        best = run("straight", straight_start(scenario, ben1_alpha), optimize_alpha=False)
    else:
        # Ben2's and Ben1's solutions are feasible points of Prop, so AO started from them can
        # only end above them. Every start is probed for a few iterations and the best probe
        # is run on to convergence (successive halving: the starts' tails cost most).
        ben2 = run("ben2", straight_start(scenario), optimize_trajectory=False)
        starts = [("from-ben2", ben2.design), ("detour", detour_start(scenario))]
        try:
            ben1 = run("ben1", straight_start(scenario, ben1_alpha), optimize_alpha=False)
            starts.append(("from-ben1", ben1.design))
        except InfeasibleScenario:
            pass
        probe_cap = min(PROBE_ITERATIONS, max_iterations)
        probes = [run(label, start, max_iterations=probe_cap)
                  for label, start in starts if start is not None]
        best = max(probes, key=lambda r: r.cse)
        if not best.converged and max_iterations > probe_cap:
            label = best.trace[0]["start"]
            rest = run(f"{label} (continued)", best.design, max_iterations=max_iterations - probe_cap)
            best = _joined(best, rest)
    wall = time.perf_counter() - t0
    results = [r for _, r in runs]
    chosen = best.trace[0]["start"]
    starts = tuple({"start": label, "cse": r.cse, "alpha": r.design.alpha, "iterations": r.iterations,
                    "converged": r.converged, "used": label.startswith(chosen)} for label, r in runs)
    solver = _solver_block(results, wall, power_method)
    if not best.converged:
        solver["notes"].append(f"stopped at the iteration cap ({max_iterations}) before the gain "
                               f"in φ fell to ξ̂ = {scenario.xi:g}")
    return Plan(scheme=scheme, scenario=scenario, design=best.design, trace=tuple(best.trace),
                solver=solver,
                starts=starts if scheme == "prop" else ())
