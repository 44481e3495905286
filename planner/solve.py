"""The one way a plan is solved: the scenario made flight-ready and certified (if asked), then
the scheme solved (over the flight period, if asked) and the plan built from the solution.

``planner solve`` and a campaign run both go through :func:`certified_problem`; the solvers are
imported where a solve runs (cvxpy is a heavy import).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from planner.certify import certified_scenario
from planner.design import Design
from planner.flight_ready import flight_ready_scenario
from planner.plan import Plan, plan_from_period_solution, plan_from_solution
from planner.scenario import Scenario
from planner.solvers.options import SolveOptions


@dataclass(frozen=True)
class Certify:
    """A certification request: a Monte-Carlo check of ``trials`` per slot at ``confidence``,
    sequential with ``looks`` looks (:func:`planner.certify.certification_margin`)."""

    trials: int
    confidence: float
    looks: int = 1


def solve_plan(scenario: Scenario, scheme: str = "prop", options: SolveOptions = SolveOptions(),
               warm_start: Design | None = None, period=None) -> Plan:
    """The plan of ``scheme`` on ``scenario``; with ``period`` (a
    :class:`planner.solvers.flight_period.PeriodSearch`) the best over the flight period T."""
    if period is not None:
        from planner.solvers.flight_period import optimize_flight_period

        return plan_from_period_solution(optimize_flight_period(scenario, scheme, period, options))
    from planner.solvers.schemes import solve

    return plan_from_solution(solve(scenario, scheme, options, warm_start))


@dataclass(frozen=True)
class CertifiedProblem:
    """A scenario made flight-ready and certified, and the record of how its covert_margin was
    chosen (None: not certified), ready to solve."""

    scenario: Scenario
    certification: dict | None = None

    def solve(self, scheme: str = "prop", options: SolveOptions = SolveOptions(),
              warm_start: Design | None = None, period=None) -> Plan:
        """The plan (:func:`solve_plan`), carrying the certification record."""
        plan = solve_plan(self.scenario, scheme, options, warm_start, period)
        return plan if self.certification is None else replace(plan, certification=self.certification)


def certified_problem(scenario: Scenario, certify: Certify | None = None, flight_ready_gust: float | None = None,
                      option: str = "--certify") -> CertifiedProblem:
    """``scenario`` made flight-ready for gusts of ``flight_ready_gust`` m/s (None: as it is),
    then certified for ``certify`` (None: not certified). ``option`` names the certification
    setting in its errors."""
    if flight_ready_gust is not None:
        scenario = flight_ready_scenario(scenario, flight_ready_gust)
    if certify is None:
        return CertifiedProblem(scenario)
    scenario, record = certified_scenario(scenario, certify.trials, certify.confidence, looks=certify.looks,
                                          option=option)
    return CertifiedProblem(scenario, record)


def certified_solve(scenario: Scenario, scheme: str = "prop", options: SolveOptions = SolveOptions(), *,
                    certify: Certify | None = None, flight_ready_gust: float | None = None,
                    warm_start: Design | None = None, period=None, option: str = "--certify") -> Plan:
    """Certify, then solve: :func:`certified_problem`, then its :meth:`CertifiedProblem.solve`."""
    problem = certified_problem(scenario, certify, flight_ready_gust, option)
    return problem.solve(scheme, options, warm_start, period)
