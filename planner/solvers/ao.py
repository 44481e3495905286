"""The robust AO of the paper (Algorithm 2) with Dinkelbach updates.

Each iteration runs the α step (PDSA, Algorithm 1), the power step (closed form or the SCA
``P2.2.2``) and the trajectory step (SCA ``P2.3.3``), each at the current Dinkelbach value φ.
A step is accepted only if the exact φ does not decrease and the design stays feasible
(docs/model.md §9); a failed solve keeps the last feasible iterate and says so. The loop stops when
an iteration gains <= ξ̂ in φ or at the iteration cap.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import time

from planner.design import FLIGHT_LIMITS, Design, efficiency, violations
from planner.scenario import Scenario
from planner.solvers import alpha as alpha_step
from planner.solvers.flyable import project_flyable
from planner.solvers.options import SolveOptions
from planner.solvers.power import closed_form_powers, sca_powers
from planner.solvers.trajectory import TrajectorySCA


@dataclass(frozen=True)
class AOSettings:
    """What the AO optimizes, and how (``options``: the power step, the trajectory step's P_S
    and the iteration cap)."""

    optimize_alpha: bool = True
    optimize_trajectory: bool = True
    options: SolveOptions = SolveOptions()
    extrapolate: bool = True  # over-relax accepted trajectory steps (see _extrapolate)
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
    retimed_solves: int = 0  # trajectory solves spent by the re-timed α step
    cpu_time: float = 0.0  # s of CPU of the process that ran the AO (solver included)
    stopped_on_failures: bool = False  # ended by repeated trajectory-solve failures


#: Fractions of the way from the current α toward PDSA's α tried by the re-timed α step.
RETIME_FRACTIONS = (1.0, 0.3, 0.1)
#: Smallest |PDSA α − current α| for which the re-timed α step is tried.
RETIME_MIN_STEP = 1e-3


def _with_trajectory(scenario: Scenario, design: Design, waypoints, joint_power: bool) -> Design:
    """``design`` moved to ``waypoints``; with the joint step P_S follows at its closed form."""
    candidate = design.with_(waypoints=waypoints)
    if joint_power:
        P_S, _ = closed_form_powers(scenario, waypoints)
        candidate = candidate.with_(P_S=P_S)
    return candidate


#: Step multiples tried beyond an accepted trajectory step (over-relaxation), largest first.
EXTRAPOLATION_FACTORS = (4.0, 2.0, 1.0, 0.5)
#: Of those, the ones whose candidate is made flyable when it breaks only V_max or a_max.
PROJECTED_FACTORS = (4.0, 2.0)


def _extrapolate(scenario: Scenario, before: Design, after: Design, phi: float, joint_power: bool,
                 accept, result: "AOResult") -> None:
    """Try q + f (q - q_before) for the factors above; the first that raises φ (``after``'s is
    ``phi``) is accepted.

    An SCA step is a conservative move along a direction the surrogate trusts; consecutive steps
    point the same way, so going further costs one exact evaluation and often saves iterations.
    Under the acceleration limit the steady late steps run along the limit, and their
    extrapolation overshoots it by a few per cent: the large factors are then tried once more
    after the closest-flyable projection restores V_max and a_max (a small least-squares SOCP,
    whose solver time is added to ``result``). Candidates are checked exactly (feasibility and
    φ) like any step.
    """
    move = after.waypoints - before.waypoints
    for factor in EXTRAPOLATION_FACTORS:
        target = after.waypoints + factor * move
        candidate = _with_trajectory(scenario, after, target, joint_power)
        candidate_phi = efficiency(scenario, candidate)
        if accept(candidate, "extrapolation", note=False, new_phi=candidate_phi):  # a guess: no note
            return
        # worth a projection only if the overshooting candidate itself would pay
        if (factor in PROJECTED_FACTORS and scenario.a_max is not None
                and candidate_phi > phi and _only_flight_limits(scenario, candidate)):
            projection = project_flyable(scenario, target, after.alpha)
            result.solver_time += projection.solver_time
            if projection.waypoints is not None and accept(
                    _with_trajectory(scenario, after, projection.waypoints, joint_power),
                    "extrapolation (made flyable)", note=False):
                return


def _only_flight_limits(scenario: Scenario, design: Design) -> bool:
    """Whether every violation of ``design`` is of the speed or acceleration limit."""
    found = violations(scenario, design)
    return bool(found) and all(v.requirement in FLIGHT_LIMITS for v in found)


def _retimed(scenario: Scenario, design: Design, wanted_alpha: float, phi: float,
             trajectory_solver: TrajectorySCA, result: "AOResult"):
    """Feasible designs with α moved toward ``wanted_alpha`` and the trajectory re-solved there.

    The trajectory step at the new α starts from the current waypoints, which the new timing may
    make too fast or too sharp; the step's constraints restore feasibility (or the solve fails and
    the candidate is skipped). Yields candidates, the largest move first.
    """
    for fraction in RETIME_FRACTIONS:
        alpha = design.alpha + fraction * (wanted_alpha - design.alpha)
        if not 0 < alpha < 1:
            continue
        step = trajectory_solver.step(design.with_(alpha=alpha), phi)
        result.statuses.extend(step.statuses)
        result.solver_time += step.solver_time
        result.retries += step.retries
        result.retimed_solves += 1
        if step.waypoints is None:
            continue
        candidate = _with_trajectory(scenario, design.with_(alpha=alpha), step.waypoints,
                                     trajectory_solver.joint_power)
        if not violations(scenario, candidate):
            yield candidate


def _alpha_step(scenario: Scenario, current, settings: AOSettings, trajectory_solver, result, accept) -> None:
    """The α step: PDSA (constrained by a_max where set), then, when the acceleration limit holds
    α away from PDSA's choice, the re-timed α step. ``current()`` gives the (design, φ) now."""
    design, phi = current()
    problem = alpha_step.alpha_problem(scenario, design, phi)
    wanted = alpha_step.pdsa(problem)
    new_alpha = alpha_step.best_alpha(problem, current=design.alpha, unconstrained=wanted)
    if new_alpha is not None:
        accept(design.with_(alpha=new_alpha), "alpha")
    design, phi = current()
    if (settings.optimize_trajectory and scenario.a_max is not None
            and abs(wanted - design.alpha) > RETIME_MIN_STEP):
        # the acceleration limit holds α where it is: changing α re-times every segment, so move
        # α toward PDSA's choice with the trajectory re-solved at the new timing
        for candidate in _retimed(scenario, design, wanted, phi, trajectory_solver, result):
            if accept(candidate, "alpha (re-timed)", note=False):
                break


def _power_step(scenario: Scenario, design: Design, power_method: str, result: "AOResult", accept) -> None:
    """The power step: the closed form, or the paper's SCA ``P2.2.2``."""
    if power_method == "sca":
        sca = sca_powers(scenario, design)
        result.solver_time += sca.solver_time
        accept(design.with_(P_S=sca.P_S, P_R=sca.P_R), "power (SCA)")
    else:
        P_S, P_R = closed_form_powers(scenario, design.waypoints)
        accept(design.with_(P_S=P_S, P_R=P_R), "power")


def _trajectory_step(scenario: Scenario, current, extrapolate: bool, trajectory_solver: TrajectorySCA,
                     result: "AOResult", accept) -> bool:
    """The trajectory step (SCA ``P2.3.3``) and, once accepted, its extrapolation; whether the
    solve failed. ``current()`` gives the (design, φ) now."""
    design, phi = current()
    step = trajectory_solver.step(design, phi)
    result.statuses.extend(step.statuses)
    result.solver_time += step.solver_time
    result.retries += step.retries
    if step.waypoints is None:
        result.notes.append(f"iteration {result.iterations}: trajectory solve failed "
                            f"({', '.join(step.statuses)}); kept the last feasible iterate")
        return True
    candidate = _with_trajectory(scenario, design, step.waypoints, trajectory_solver.joint_power)
    problems = violations(scenario, candidate)
    if problems:
        result.notes.append(f"iteration {result.iterations}: trajectory step infeasible "
                            f"({problems[0]}); rejected")
    elif accept(candidate, "trajectory", feasible=True) and extrapolate:
        after, phi = current()
        _extrapolate(scenario, design, after, phi, trajectory_solver.joint_power, accept, result)
    return False


def run_ao(scenario: Scenario, start: Design, settings: AOSettings,
           trajectory_solver: TrajectorySCA | None = None, label: str = "") -> AOResult:
    """Algorithm 2 from a feasible ``start``; returns the best feasible iterate."""
    cpu0 = time.process_time()
    problems = violations(scenario, start)
    if problems:
        raise ValueError(f"initial design '{label}' is infeasible: {problems[0]}")
    if settings.optimize_trajectory and trajectory_solver is None:
        trajectory_solver = TrajectorySCA(scenario, joint_power=settings.options.joint_power)
    design = start
    phi = efficiency(scenario, design)
    result = AOResult(design=design, cse=phi, trace=[{"iteration": 0, "cse": phi, "alpha": design.alpha,
                                                      "start": label}],
                      history=[design] if settings.keep_history else [])

    def accept(candidate: Design, what: str, note: bool = True, new_phi: float | None = None,
               feasible: bool = False) -> bool:
        """Take ``candidate`` if its exact φ (``new_phi`` when the caller has it) is no lower and it
        is feasible (``feasible``: the caller has checked that already)."""
        nonlocal design, phi
        if new_phi is None:
            new_phi = efficiency(scenario, candidate)
        if new_phi >= phi and (feasible or not violations(scenario, candidate)):
            design, phi = candidate, new_phi
            if settings.keep_history:
                result.history.append(candidate)
            return True
        if note and new_phi < phi * (1 - 1e-6):  # real losses are worth a note, not solver noise
            result.notes.append(f"iteration {result.iterations}: {what} step rejected "
                                f"(φ {new_phi:.6g} < {phi:.6g})")
        return False

    failures = 0  # consecutive failed trajectory solves
    for iteration in range(1, settings.options.max_iterations + 1):
        result.iterations = iteration
        phi_before = phi
        trajectory_failed = False
        if settings.optimize_alpha:
            _alpha_step(scenario, lambda: (design, phi), settings, trajectory_solver, result, accept)
        _power_step(scenario, design, settings.options.power_method, result, accept)
        if settings.optimize_trajectory:
            trajectory_failed = _trajectory_step(scenario, lambda: (design, phi), settings.extrapolate,
                                                 trajectory_solver, result, accept)
        result.trace.append({"iteration": iteration, "cse": phi, "alpha": design.alpha, "start": label})
        failures = failures + 1 if trajectory_failed else 0
        if failures >= 2:
            result.stopped_on_failures = True
            result.notes.append(f"iteration {iteration}: stopped after {failures} failed trajectory "
                                "solves in a row; the plan is the last feasible iterate")
            break
        if not trajectory_failed and phi - phi_before <= scenario.xi:
            result.converged = True
            break
    result.design, result.cse = design, phi
    result.cpu_time = time.process_time() - cpu0
    return result
