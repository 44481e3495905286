"""``reproduce_paper``: solve every point of the paper's figures, then write the figures, the data
behind them, ``paper.json`` (every solve), ``claims.json`` and ``README.md``.

The solves go through the same executor and run function as a campaign (planner only).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from foundation.io import write_json_atomic, write_text_atomic
from planner.model import average_rate_lower_bound
from planner.scenario import ScenarioError, build_scenario
from verify.campaign.model import CampaignError
from verify.paper.claims import consistency_checks, evaluate_claims
from verify.paper.figures import write_figures
from verify.paper.readme import readme_markdown
from verify.paper.warm import warm_start_sweeps
from verify.paper.sweeps import (CONVERGENCE_T, PAPER_OVERRIDES, SCHEMES, SWEEPS, Results, Sweep, paper_points,
                                 rec_point, solve_points)


def rate_bottleneck(plan_doc: dict) -> str:
    """Which phase's term is the min in R̄ (``Averatelowerbound``): would 1% more phase-1 rate raise R̄?"""
    claims = plan_doc["metrics"]["claims"]
    R1, R2 = np.asarray(claims["R1_sec"]), np.asarray(claims["R2_sec"])
    rate = average_rate_lower_bound(plan_doc["alpha"], R1, R2)
    return "phase 1" if average_rate_lower_bound(plan_doc["alpha"], 1.01 * R1, R2) > rate else "phase 2"


def _solve_summary(rec: dict) -> dict:
    out = {"point": rec["point"], "scheme": rec["scheme"], "status": rec["status"], "error": rec["error"]}
    if rec["status"] == "done":
        out.update({"metrics": rec["metrics"], "rate_bottleneck": rate_bottleneck(rec["plan"]),
                    "trace": [{"iteration": r["iteration"], "cse": r["cse"], "alpha": r["alpha"]}
                              for r in rec["plan"]["trace"]],
                    "starts": rec["plan"].get("starts", []), "solve_s": rec["timings"].get("solve_s"),
                    "plan_hash": rec["plan_hash"], "warm_start_from": rec.get("warm_start_from")})
    return out


def _base_scenario(overrides: Sequence[str]) -> dict:
    try:
        return build_scenario(None, (*PAPER_OVERRIDES, *overrides)).to_dict()
    except ScenarioError as err:
        raise CampaignError(str(err)) from None


def reproduce_paper(output: Path, workers: int | None = None, executor: str = "local",
                    scheduler: str | None = None, overrides: Sequence[str] = (), progress: bool = True,
                    echo: Callable[[str], None] = print, sweeps: Sequence[Sweep] = SWEEPS,
                    convergence_T: Sequence[float] = CONVERGENCE_T, command_line: str | None = None) -> dict:
    """Solve every point of Figs. 2-8, write figures, data and claims into ``output``; returns the summary."""
    from verify.provenance import git_commit, machine, package_versions

    source = git_commit()  # before anything is written: the outputs would count as local changes

    base = _base_scenario(overrides)
    points = paper_points(base, sweeps, convergence_T)
    echo(f"paper: {len(points)} scenario points x {len(SCHEMES)} schemes = {len(points) * len(SCHEMES)} solves")
    t0 = time.perf_counter()
    specs, records = solve_points(base, points, workers, executor, scheduler, progress)
    warmed = warm_start_sweeps(records, specs, base, sweeps, echo)
    wall = time.perf_counter() - t0

    output.mkdir(parents=True, exist_ok=True)
    figure_files = write_figures(output, Results(records, base), sweeps, convergence_T)
    claims = evaluate_claims(records, base, sweeps, convergence_T)
    consistency = consistency_checks(records, base, sweeps)
    failures = [{"point": r["point"], "scheme": r["scheme"], "error": r["error"]}
                for r in records.values() if r["status"] != "done"]
    summary = {
        "format": "covert-relay-paper-reproduction", "version": "1.0",
        "command_line": command_line or "python -m verify paper -o reports/paper",
        "base_scenario": base, "overrides": list(overrides),
        "sweeps": [{"figure": s.figure, "key": s.key, "values": list(s.values), "label": s.label} for s in sweeps],
        "convergence_T": list(convergence_T), "solves": len(specs), "warm_started": warmed, "wall_s": wall,
        "workers": workers, "executor": executor, "claims": claims, "consistency": consistency,
        "failures": failures,
        "figures": figure_files, "provenance": {"versions": package_versions(), "git": source,
                                                "machine": machine()},
        "results": [_solve_summary(r) for r in sorted(records.values(), key=lambda r: (rec_point(r), r["scheme"]))],
    }
    write_json_atomic(summary, output / "paper.json")
    write_json_atomic({"claims": claims, "consistency": consistency}, output / "claims.json")
    write_text_atomic(output / "README.md", readme_markdown(summary, claims, failures))
    return summary
