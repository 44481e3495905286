"""One campaign run: plan, re-check, Monte-Carlo check and mock flight of one point.

:func:`run_point` never raises for a problem of the run itself: a bad scenario combination, a
solver failure or a step that raises becomes a record with ``status = "failed"``, the step that
failed and a one-line error, next to whatever the earlier steps produced. That is what lets a
campaign record the failure and go on.
"""

from __future__ import annotations

import os
import platform
import time
import traceback
import warnings
from typing import Any

from foundation.io import json_safe
from planner.plan import plan_hash, plan_to_dict
from planner.scenario import ScenarioError, scenario_from_mapping
from planner.certify import Certify, certified_problem
from planner.solvers.options import SolveOptions
from verify import linksim_steps
from verify.campaign_file import RUN_FORMAT_VERSION, RunSpec
from verify.plan_rechecks import plan_checks
from verify.provenance import package_versions
from verify.verdicts import run_verdicts, worst

STEPS = ("scenario", "solve", "planner_checks", "montecarlo", "flight")


def _one_line(err: BaseException) -> str:
    text = " ".join(str(err).split()) or "(no message)"
    if isinstance(err, ScenarioError):
        return text
    return f"{type(err).__name__}: {text}"


def _plan_metrics(plan) -> dict[str, Any]:
    ev = plan.evaluation()
    return {"cse": ev.cse, "rate_avg": ev.rate_avg, "energy": ev.energy, "energy_paper": ev.energy_paper,
            "energy_exact": ev.energy_exact, "bits_per_joule": ev.bits_per_joule, "alpha": plan.alpha,
            "iterations": plan.solver.get("iterations"), "trace_length": len(plan.trace)}


def run_point(spec: RunSpec | dict) -> dict[str, Any]:
    """Run one campaign point and return its record (JSON-ready; never raises for run problems)."""
    if isinstance(spec, dict):
        spec = RunSpec(**spec)
    t_start = time.perf_counter()
    record: dict[str, Any] = {
        "format": RUN_FORMAT_VERSION, "run_id": spec.run_id, "index": spec.index, "label": spec.label,
        "point": spec.point, "scheme": spec.scheme, "seed": spec.seed, "variant": spec.variant,
        "scenario": spec.scenario,
        "status": "running", "failed_step": None, "error": None, "traceback": None,
        "plan": None, "plan_hash": None, "metrics": None, "planner_checks": None,
        "montecarlo": None, "flight": None, "timings": {}, "warnings": [],
        "versions": package_versions(),
        "worker": {"host": platform.node(), "pid": os.getpid()},
    }
    step = "scenario"
    caught: list[warnings.WarningMessage] = []
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            # planner solve --flight-ready and --certify, as a campaign run
            problem = certified_problem(scenario_from_mapping(spec.scenario, ""),
                                        None if spec.certify is None else Certify(**spec.certify),
                                        None if spec.flight_ready is None else spec.flight_ready["gust"],
                                        option="certify")
            record["scenario"] = problem.scenario.to_dict()

            step = "solve"
            t0 = time.perf_counter()
            warm = None
            if spec.warm_start is not None:
                from planner.design import Design

                warm = Design(**{k: spec.warm_start[k] for k in ("alpha", "waypoints", "P_S", "P_R")})
            plan = problem.solve(spec.scheme, SolveOptions(**spec.planner), warm_start=warm)
            doc = plan_to_dict(plan)
            record["timings"]["solve_s"] = time.perf_counter() - t0
            record["plan"], record["plan_hash"] = doc, plan_hash(doc)
            record["metrics"] = _plan_metrics(plan)

            step = "planner_checks"
            t0 = time.perf_counter()
            checks = plan_checks(plan, doc)
            record["planner_checks"] = {"checks": checks, "overall": worst(c["verdict"] for c in checks)}
            record["timings"]["planner_checks_s"] = time.perf_counter() - t0

            if spec.montecarlo is not None:
                step = "montecarlo"
                t0 = time.perf_counter()
                record["montecarlo"] = linksim_steps.run_montecarlo(doc, spec.montecarlo, spec.seed)
                record["timings"]["montecarlo_s"] = time.perf_counter() - t0

            if spec.flight is not None:
                step = "flight"
                t0 = time.perf_counter()
                record["flight"] = linksim_steps.run_flight(doc, spec.flight, spec.seed)
                record["timings"]["flight_s"] = time.perf_counter() - t0
        record["status"] = "done"
    except Exception as err:  # a run's own failure is data, not a crash of the campaign
        record["status"] = "failed"
        record["failed_step"] = step
        record["error"] = f"{step}: {_one_line(err)}"
        record["traceback"] = traceback.format_exc(limit=20)
    record["warnings"] = sorted({f"{w.category.__name__}: {w.message}" for w in caught})
    record["verdicts"] = run_verdicts(record)
    record["overall"] = worst(record["verdicts"].values())
    record["timings"]["total_s"] = time.perf_counter() - t_start
    return json_safe(record)
