"""The three schemes of the paper's §V: Prop, Ben1 and Ben2, each returning a :class:`SchemeSolution`.

- ``ben2``: the straight-line trajectory fixed; α and powers optimized.
- ``ben1``: α fixed (default 0.5); trajectory and powers optimized.
- ``prop``: everything optimized, run from a portfolio of feasible starts (the Ben2 solution,
  Ben1's solutions, the source bow, orbit grafts; :mod:`planner.solvers.portfolio`) keeping the
  best, so it is never below either benchmark on the same scenario (docs/model.md §8.6).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

from planner.design import Design, violations
from planner.scenario import Scenario
from planner.solvers import initial, portfolio
from planner.solvers.ao import AOResult, AOSettings, run_ao
from planner.solvers.options import SCHEMES, SolveOptions
from planner.solvers.trajectory import TrajectorySCA


class InfeasibleScenario(ValueError):
    """No feasible starting design exists for the requested scheme."""


def straight_start(scenario: Scenario, alpha: float | None = None) -> Design:
    """The straight line flown at constant speed: N equal segments with α = N1/N (the Ben2
    trajectory), or, for a fixed ``alpha`` (Ben1), phase 1 covering that fraction of the line."""
    w = initial.straight_line(scenario, split=alpha)
    a = scenario.N1 / scenario.N if alpha is None else alpha
    lo, hi = initial.feasible_alpha_interval(scenario, w)
    if not lo <= a <= hi:
        raise InfeasibleScenario(
            f"alpha: the straight line q_I -> q_F cannot be flown with alpha = {a:g} "
            f"within T = {scenario.T:g} s at V_max = {scenario.V_max:g} m/s")
    return portfolio.design_at(scenario, w, a)


@dataclass(frozen=True)
class SchemeSolution:
    """What :func:`solve` found: every AO run of the scheme by its start's label, in order, and
    the best one (its design is the plan's); ``wall_time`` in s. :mod:`planner.plan` makes the
    plan of it."""

    scheme: str
    scenario: Scenario
    options: SolveOptions
    runs: tuple[tuple[str, AOResult], ...]
    best: AOResult
    wall_time: float


def _ben1_runs(scenario: Scenario, settings: AOSettings, warm_start: Design | None) -> list[tuple[str, AOResult]]:
    """Ben1 from the straight line at its α, and from ``warm_start`` when it is a feasible design
    at the same α."""
    alpha = settings.options.ben1_alpha
    traj = TrajectorySCA(scenario, joint_power=settings.options.joint_power)
    held = replace(settings, optimize_alpha=False)
    runs = [("straight", run_ao(scenario, straight_start(scenario, alpha), held, traj, label="straight"))]
    if warm_start is not None and warm_start.alpha == alpha and not violations(scenario, warm_start):
        runs.append(("warm", run_ao(scenario, warm_start, held, traj, label="warm")))
    return runs


def _prop_runs(scenario: Scenario, settings: AOSettings, warm_start: Design | None) -> tuple[list, AOResult]:
    """Prop: Ben2, then the start portfolio; the runs and the portfolio's winner."""
    # Ben2's and every held start's (Ben1's) solutions are feasible points of Prop, so the
    # portfolio can only end above them (docs/model.md: Prop is never below a benchmark).
    ben2 = run_ao(scenario, straight_start(scenario), replace(settings, optimize_trajectory=False), label="ben2")
    jobs = portfolio.portfolio(scenario, ben2.design, settings.options.ben1_alpha, warm_start)
    outcome = portfolio.run_portfolio(scenario, jobs, settings, workers=settings.options.workers)
    return [("ben2", ben2)] + [(job.label, job.result) for job in outcome.jobs], outcome.best.result


def solve(scenario: Scenario, scheme: str = "prop", options: SolveOptions = SolveOptions(),
          warm_start: Design | None = None) -> SchemeSolution:
    """Solve ``scenario`` with ``scheme``; every solution is feasible.

    For ``prop``: ``options.workers`` processes run the start portfolio (the solution does not
    depend on the number), ``warm_start`` adds a caller's feasible design to it (e.g. the
    neighbouring point's plan in a sweep); every start runs to convergence.
    """
    if scheme not in SCHEMES:
        raise ValueError(f"scheme must be one of {', '.join(SCHEMES)}, got {scheme!r}")
    t0 = time.perf_counter()
    settings = AOSettings(options=options)
    if scheme == "ben2":
        best = run_ao(scenario, straight_start(scenario), replace(settings, optimize_trajectory=False),
                      label="straight")
        runs = [("straight", best)]
    elif scheme == "ben1":
        runs = _ben1_runs(scenario, settings, warm_start)
        best = max((r for _, r in runs), key=lambda r: r.cse)
    else:
        runs, best = _prop_runs(scenario, settings, warm_start)
    return SchemeSolution(scheme=scheme, scenario=scenario, options=options, runs=tuple(runs), best=best,
                          wall_time=time.perf_counter() - t0)
