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
from contextlib import contextmanager
from typing import Any, Iterator

from foundation.io import json_safe
from planner.certify import Certify, certified_problem
from planner.plan import Plan, plan_hash, plan_to_dict
from planner.scenario import ScenarioError, scenario_from_mapping
from planner.solvers.options import SolveOptions
from verify.campaign.identity import RUN_FORMAT_VERSION
from verify.campaign.model import RunSpec
from verify.plan_rechecks import plan_checks
from verify.provenance import package_versions
from verify.report_rows import run_verdicts, worst
from verify.runs import steps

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


class _StepLog:
    """Which step of a run is under way (a failure names it: scenario, solve, planner_checks,
    montecarlo, flight) and how long the timed ones took."""

    def __init__(self, timings: dict[str, float]):
        self.current = "scenario"
        self.timings = timings

    @contextmanager
    def step(self, name: str) -> Iterator[None]:
        """Enter step ``name`` and record its wall time as ``timings[name + "_s"]``."""
        self.current = name
        t0 = time.perf_counter()
        yield
        self.timings[f"{name}_s"] = time.perf_counter() - t0


def _planned(spec: RunSpec, log: _StepLog, record: dict[str, Any]) -> Plan:
    """``planner solve [--flight-ready] [--certify]`` as a campaign run: the run's plan.

    The scenario (flight-ready changes, certified margin) is the ``scenario`` step, stored in
    ``record``; the solve is the timed ``solve`` step.
    """
    problem = certified_problem(scenario_from_mapping(spec.scenario, ""),
                                None if spec.certify is None else Certify(**spec.certify),
                                None if spec.flight_ready is None else spec.flight_ready["gust"],
                                option="certify")
    record["scenario"] = problem.scenario.to_dict()
    log.current = "solve"  # the heavy import (cvxpy, only where runs execute) fails as the solve, untimed
    import planner.solvers.schemes  # noqa: F401

    with log.step("solve"):
        warm = None
        if spec.warm_start is not None:
            from planner.design import Design

            warm = Design(**{k: spec.warm_start[k] for k in ("alpha", "waypoints", "P_S", "P_R")})
        return problem.solve(spec.scheme, SolveOptions(**spec.planner), warm_start=warm)


def _new_record(spec: RunSpec) -> dict[str, Any]:
    """A run's record before its steps: what it is, where it runs, nothing produced yet."""
    return {
        "format": RUN_FORMAT_VERSION, "run_id": spec.run_id, "index": spec.index, "label": spec.label,
        "point": spec.point, "scheme": spec.scheme, "seed": spec.seed, "variant": spec.variant,
        "scenario": spec.scenario,
        "status": "running", "failed_step": None, "error": None, "traceback": None,
        "plan": None, "plan_hash": None, "metrics": None, "planner_checks": None,
        "montecarlo": None, "flight": None, "timings": {}, "warnings": [],
        "versions": package_versions(),
        "worker": {"host": platform.node(), "pid": os.getpid()},
    }


def _run_steps(spec: RunSpec, record: dict[str, Any], log: _StepLog) -> None:
    """Plan, re-check, Monte-Carlo check and fly, filling ``record`` (raises on a step's failure)."""
    plan = _planned(spec, log, record)
    doc = plan_to_dict(plan)
    record["plan"], record["plan_hash"] = doc, plan_hash(doc)
    record["metrics"] = _plan_metrics(plan)
    with log.step("planner_checks"):
        checks = plan_checks(plan, doc)
        record["planner_checks"] = {"checks": checks, "overall": worst(c["verdict"] for c in checks)}
    for step in steps.STEPS:  # the Monte-Carlo check, then the flight
        if getattr(spec, step) is not None:
            with log.step(step):
                record[step] = steps.run_step(step, doc, getattr(spec, step), spec.seed)


def run_point(spec: RunSpec | dict) -> dict[str, Any]:
    """Run one campaign point and return its record (JSON-ready; never raises for run problems)."""
    if isinstance(spec, dict):
        spec = RunSpec(**spec)
    t_start = time.perf_counter()
    record = _new_record(spec)
    log = _StepLog(record["timings"])
    caught: list[warnings.WarningMessage] = []
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            _run_steps(spec, record, log)
        record["status"] = "done"
    except Exception as err:  # a run's own failure is data, not a crash of the campaign
        record["status"] = "failed"
        record["failed_step"] = log.current
        record["error"] = f"{log.current}: {_one_line(err)}"
        record["traceback"] = traceback.format_exc(limit=20)
    record["warnings"] = sorted({f"{w.category.__name__}: {w.message}" for w in caught})
    record["verdicts"] = run_verdicts(record)
    record["overall"] = worst(record["verdicts"].values())
    record["timings"]["total_s"] = time.perf_counter() - t_start
    return json_safe(record)
