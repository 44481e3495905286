"""Prop's start portfolio: many feasible starts, each run to convergence, in parallel.

The AO converges to a local optimum that depends on where it starts, so Prop runs it from a
portfolio of feasible starts and keeps the best:

- ``from-ben2``: the Ben2 solution (straight line, α and powers optimized);
- ``hold α=a``: the straight line split at α = a with α *held* while trajectory and powers
  converge to ξ̂ — that run *is* Ben1 at α = a — then released; one per α of
  :data:`HOLD_ALPHAS` and one at the scheme's Ben1 α, so Prop is never below Ben1 at any of them;
- ``source bow``: phase 1 bent toward q_S (:func:`initial.source_bow`), phase 2 on the orbit:
  circling q_D at the minimum-power speed on the tightest circle a_max allows, the transit legs
  at the maximum-range speed, made flyable by :func:`flyable_trajectory` — a basin the other
  starts miss where the covert constraint is tight (small P̂ or ε);
- ``warm``: a caller's design, e.g. the neighbouring point's plan inside a sweep.

Two rounds: every start runs its AO to convergence; then the best :data:`GRAFTS` (not the source
bow, which flies the orbit already) each get an orbit graft (their own phase 1, phase 2 on the
orbit around q_D), which runs to convergence too.
Nothing is dropped on a partial run, so no start that would have won is lost to a racing rule.
Two earlier starts are not run: a detour through the S/W area and the orbit with phase 1 straight
to the S/W hub each won at one of the 46 points of the quality table, by at most 0.04 % over the
rest of the portfolio, for 17 % of its AO iterations.

Each start is an independent job: the rounds are fixed in advance and a job's result does not
depend on which process ran it, so the plan is identical for any number of workers.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import lru_cache

from planner import model
from planner.design import Design, propulsion_constants, violations
from foundation.processes import stop_pool, worker_pool
from planner.scenario import Scenario
from planner.solvers import initial
from planner.solvers.ao import AOResult, AOSettings, run_ao
from planner.solvers.flyable import flyable_trajectory
from planner.solvers.power import closed_form_powers
from planner.solvers.trajectory import TrajectorySCA

#: α values of the held starts (besides the scheme's Ben1 α).
HOLD_ALPHAS = (0.2, 0.35)
#: α of the orbit starts (the source bow; a graft keeps its own α).
ORBIT_ALPHA = 0.25
#: Converged starts, the best first, that get an orbit graft in the second round.
GRAFTS = 2


@dataclass(frozen=True)
class StartJob:
    """One start of the portfolio and how far its AO has run."""

    label: str
    design: Design
    hold: bool = False  # α held until the AO converges, then released
    graft: bool = True  # may get an orbit graft (a start whose phase 2 is the orbit need not)
    result: AOResult | None = None  # the AO's history once run


def design_at(scenario: Scenario, waypoints, alpha: float) -> Design:
    """The design flying ``waypoints`` with phase split ``alpha`` at its closed-form powers."""
    P_S, P_R = closed_form_powers(scenario, waypoints)
    return Design(alpha=alpha, waypoints=waypoints, P_S=P_S, P_R=P_R)


def orbit_start(scenario: Scenario, phase1, alpha: float = ORBIT_ALPHA) -> Design | None:
    """A start flying ``phase1`` (waypoints q[0..N1], m), then the orbit round q_D (see the module
    docstring); None where no flyable version exists."""
    sc = scenario
    constants = propulsion_constants(sc)
    v_orbit = min(model.minimum_power_speed(sc.energy_model, **constants), 0.9 * sc.V_max)
    v_transit = min(model.maximum_range_speed(sc.energy_model, **constants), 0.9 * sc.V_max)
    target = initial.orbit_path(sc, alpha, v_orbit, v_transit, phase1)
    waypoints = flyable_trajectory(sc, target, alpha)
    if waypoints is None:
        return None
    design = design_at(sc, waypoints, alpha)
    return design if not violations(sc, design) else None


def held_start(scenario: Scenario, alpha: float) -> Design | None:
    """The straight line with phase 1 covering the fraction α, flown at constant speed."""
    waypoints = initial.straight_line(scenario, split=alpha)
    lo, hi = initial.feasible_alpha_interval(scenario, waypoints)
    if not lo <= alpha <= hi:
        return None
    design = design_at(scenario, waypoints, alpha)
    return design if not violations(scenario, design) else None


def joined(first: AOResult, rest: AOResult) -> AOResult:
    """One AO history from a run and its continuation (iterations renumbered)."""
    offset = first.iterations
    label = first.trace[0]["start"]
    trace = first.trace + [{**row, "iteration": row["iteration"] + offset, "start": label}
                           for row in rest.trace[1:]]
    return AOResult(design=rest.design, cse=rest.cse, trace=trace,
                    statuses=first.statuses + rest.statuses,
                    solver_time=first.solver_time + rest.solver_time,
                    iterations=first.iterations + rest.iterations, retries=first.retries + rest.retries,
                    notes=first.notes + rest.notes, converged=rest.converged,
                    retimed_solves=first.retimed_solves + rest.retimed_solves,
                    cpu_time=first.cpu_time + rest.cpu_time)


# ---------------------------------------------------------------------- running jobs
@lru_cache(maxsize=1)  # per process, one scenario at a time: a compiled N = 100 step holds ~10 MB
def _trajectory_solver(scenario: Scenario, joint_power: bool) -> TrajectorySCA:
    return TrajectorySCA(scenario, joint_power=joint_power)


def advance(scenario: Scenario, job: StartJob, settings: AOSettings) -> StartJob:
    """Run ``job``'s AO to convergence (or the iteration cap): a held α first, then released."""
    traj = _trajectory_solver(scenario, settings.options.joint_power)
    result = None
    for hold in ((True, False) if job.hold else (False,)):
        design = job.design if result is None else result.design
        run = run_ao(scenario, design, replace(settings, optimize_alpha=not hold), traj, label=job.label)
        result = run if result is None else joined(result, run)
        if run.stopped_on_failures:  # repeated solver failures: give up
            break
    return replace(job, result=result)


class _Runner:
    """Runs rounds of jobs in this process or in one pool of worker processes kept for all rounds
    (each worker compiles its trajectory step once; workers die with this process,
    :mod:`foundation.processes`). Held jobs, the longest, are handed out
    first, so a round's last job starts early; results come back in the jobs' order, so nothing
    depends on the scheduling."""

    def __init__(self, workers: int):
        self.workers = workers
        self.pool = None

    def __enter__(self):
        if self.workers > 1:
            self.pool = worker_pool(self.workers, "fork")
        return self

    def __exit__(self, exc_type, exc, tb):
        if self.pool is not None:
            if exc_type is None:
                self.pool.shutdown(cancel_futures=True)
            else:  # an error, Ctrl-C or SIGTERM: do not wait for the running starts
                stop_pool(self.pool)

    def map(self, tasks: list[tuple]) -> list[StartJob]:
        if self.pool is None or len(tasks) <= 1:
            return [advance(*t) for t in tasks]
        order = sorted(range(len(tasks)), key=lambda k: (not tasks[k][1].hold, k))
        futures = {k: self.pool.submit(advance, *tasks[k]) for k in order}
        return [futures[k].result() for k in range(len(tasks))]


@dataclass
class PortfolioOutcome:
    best: StartJob
    jobs: list[StartJob] = field(default_factory=list)


def _graft(scenario: Scenario, job: StartJob) -> StartJob | None:
    """The orbit graft of a job: its phase 1, phase 2 on the orbit around q_D."""
    design = job.result.design
    start = orbit_start(scenario, design.waypoints[:scenario.N1 + 1], design.alpha)
    return None if start is None else StartJob(f"orbit after {job.label}", start)


def run_portfolio(scenario: Scenario, jobs: list[StartJob], settings: AOSettings,
                  workers: int = 1) -> PortfolioOutcome:
    """Run every job to convergence, then the orbit grafts of the best :data:`GRAFTS`; the
    winner is the highest φ, ties going to the earlier job, whatever ``workers`` is."""
    with _Runner(workers) as runner:
        jobs = runner.map([(scenario, job, settings) for job in jobs])
        leaders = sorted((k for k in range(len(jobs)) if jobs[k].graft),
                         key=lambda k: (-jobs[k].result.cse, k))[:GRAFTS]
        grafts = [g for g in (_graft(scenario, jobs[k]) for k in leaders) if g is not None]
        jobs += runner.map([(scenario, graft, settings) for graft in grafts])
    best = max(range(len(jobs)), key=lambda k: (jobs[k].result.cse, -k))
    return PortfolioOutcome(best=jobs[best], jobs=jobs)


def portfolio(scenario: Scenario, ben2: Design, ben1_alpha: float,
              warm: Design | None = None) -> list[StartJob]:
    """The starts of Prop, in a fixed order (the order breaks ties)."""
    jobs = [StartJob("from-ben2", ben2)]
    for a in sorted(set(HOLD_ALPHAS) | {ben1_alpha}):
        start = held_start(scenario, a)
        if start is not None:
            jobs.append(StartJob(f"hold α={a:g}", start, hold=True))
    bow = orbit_start(scenario, initial.source_bow(scenario))
    if bow is not None:
        jobs.append(StartJob("source bow", bow, graft=False))
    if warm is not None and not violations(scenario, warm):
        jobs.append(StartJob("warm", warm))
    return jobs
