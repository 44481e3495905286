"""The robust AO of the paper (Algorithm 2) with Dinkelbach updates.

Each iteration runs the α step (PDSA, Algorithm 1), the power step (closed form or the SCA
``P2.2.2``) and the trajectory step (SCA ``P2.3.3``), each at the current Dinkelbach value φ.
A step is accepted only if the exact φ does not decrease and the design stays feasible
(docs/model.md §9); a failed solve keeps the last feasible iterate and says so. The loop stops when
an iteration gains <= ξ̂ in φ or at the iteration cap.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from planner.design import Design, evaluate, violations
from planner.scenario import Scenario
from planner.solvers import alpha as alpha_step
from planner.solvers.power import closed_form_powers, sca_powers
from planner.solvers.trajectory import TrajectorySCA


@dataclass(frozen=True)
class AOSettings:
    """What the AO optimizes and how."""

    optimize_alpha: bool = True
    optimize_trajectory: bool = True
    power_method: str = "closed-form"  # or "sca"
    max_iterations: int = 60
    keep_history: bool = False  # keep every accepted design (for audits and tests)


@dataclass
class AOResult:
    design: Design
    cse: float
    trace: list[dict]
    statuses: list[str] = field(default_factory=list)
    solver_time: float = 0.0
    iterations: int = 0
    retries: int = 0
    notes: list[str] = field(default_factory=list)
    converged: bool = False
    history: list[Design] = field(default_factory=list)


def _feasible(scenario: Scenario, design: Design) -> bool:
    return not violations(scenario, design)


def run_ao(scenario: Scenario, start: Design, settings: AOSettings,
           trajectory_solver: TrajectorySCA | None = None, label: str = "") -> AOResult:
    """Algorithm 2 from a feasible ``start``; returns the best feasible iterate."""
    problems = violations(scenario, start)
    if problems:
        raise ValueError(f"initial design '{label}' is infeasible: {problems[0]}")
    if settings.optimize_trajectory and trajectory_solver is None:
        trajectory_solver = TrajectorySCA(scenario)
    design = start
    phi = evaluate(scenario, design).cse
    result = AOResult(design=design, cse=phi, trace=[{"iteration": 0, "cse": phi, "alpha": design.alpha,
                                                      "start": label}],
                      history=[design] if settings.keep_history else [])

    def accept(candidate: Design, what: str) -> bool:
        nonlocal design, phi
        new_phi = evaluate(scenario, candidate).cse
        if new_phi >= phi and _feasible(scenario, candidate):
            design, phi = candidate, new_phi
            if settings.keep_history:
                result.history.append(candidate)
            return True
        if new_phi < phi * (1 - 1e-6):  # only real losses are worth a note, not solver noise
            result.notes.append(f"iteration {result.iterations}: {what} step rejected "
                                f"(φ {new_phi:.6g} < {phi:.6g})")
        return False

    failures = 0  # consecutive failed trajectory solves
    for iteration in range(1, settings.max_iterations + 1):
        result.iterations = iteration
        phi_before = phi
        trajectory_failed = False
        if settings.optimize_alpha:
            new_alpha = alpha_step.best_alpha(alpha_step.alpha_problem(scenario, design, phi),
                                              current=design.alpha)
            if new_alpha is not None:
                accept(design.with_(alpha=new_alpha), "alpha")
        if settings.power_method == "sca":
            sca = sca_powers(scenario, design)
            result.solver_time += sca.solver_time
            accept(design.with_(P_S=sca.P_S, P_R=sca.P_R), "power (SCA)")
        else:
            P_S, P_R = closed_form_powers(scenario, design.waypoints)
            accept(design.with_(P_S=P_S, P_R=P_R), "power")
        if settings.optimize_trajectory:
            step = trajectory_solver.step(design, phi)
            result.statuses.extend(step.statuses)
            result.solver_time += step.solver_time
            result.retries += step.retries
            if step.waypoints is None:
                trajectory_failed = True
                result.notes.append(f"iteration {iteration}: trajectory solve failed "
                                    f"({', '.join(step.statuses)}); kept the last feasible iterate")
            else:
                candidate = design.with_(waypoints=step.waypoints)
                if not _feasible(scenario, candidate):
                    result.notes.append(f"iteration {iteration}: trajectory step infeasible "
                                        f"({violations(scenario, candidate)[0]}); rejected")
                else:
                    accept(candidate, "trajectory")
        result.trace.append({"iteration": iteration, "cse": phi, "alpha": design.alpha, "start": label})
        failures = failures + 1 if trajectory_failed else 0
        if failures >= 2:
            result.notes.append(f"iteration {iteration}: stopped after {failures} failed trajectory "
                                "solves in a row; the plan is the last feasible iterate")
            break
        if not trajectory_failed and phi - phi_before <= scenario.xi:
            result.converged = True
            break
    result.design, result.cse = design, phi
    return result
