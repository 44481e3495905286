"""The plan file: versioned JSON described by ``planner/schemas/plan.schema.json``.

A plan is what every downstream tool reads (linksim, the MAVLink bridge, verify). Writing is
atomic (temporary file + rename); loading validates against the schema and rebuilds the
scenario through its validator, so a plan that loads is well-formed.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import math
import platform
from dataclasses import dataclass, field, replace

from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from planner.design import Design, evaluate, violations
from planner.model import scenario_covert_ratio
from foundation.io import finite_or_none, read_json_file, write_json_atomic
from foundation.schemas import Schema
from foundation.strict_parsing import find_non_finite, key_path
from planner.scenario import MAXIMUM, Scenario, ScenarioError, scenario_from_mapping

if TYPE_CHECKING:  # the solvers' results are read, not built, here (no cvxpy import)
    from planner.solvers.flight_period import PeriodSearch, PeriodSolution
    from planner.solvers.options import SolveOptions
    from planner.solvers.schemes import SchemeSolution

PLAN_FORMAT = "covert-relay-plan"
PLAN_VERSION = "1.2"
#: Versions this software reads: 1.0 files carry no content hash (see :func:`check_integrity`)
#: and lack the covertness design keys (their defaults apply).
READABLE_VERSIONS = ("1.0", "1.1", PLAN_VERSION)
#: The message an edited plan is refused with.
EDITED = "plan edited after it was solved"
PLAN_SCHEMA = Schema("planner", "plan")


class PlanError(ValueError):
    """A plan file is unreadable, malformed or inconsistent; ``str(err)`` is one line."""


@dataclass(frozen=True)
class Plan:
    """A solved design with the scenario it was solved for and how it was solved."""

    scheme: str
    scenario: Scenario
    design: Design
    trace: tuple[dict, ...] = ()
    solver: dict = field(default_factory=dict)
    starts: tuple[dict, ...] = ()
    T_curve: tuple[dict, ...] = ()
    provenance: dict = field(default_factory=dict)
    certification: dict | None = None  # how --certify chose covert_margin (None: set by hand)

    @property
    def alpha(self) -> float:
        return self.design.alpha

    @property
    def waypoints(self) -> np.ndarray:
        return self.design.waypoints

    def evaluation(self):
        """Exact re-evaluation of the design (docs/model.md §2–§6)."""
        return evaluate(self.scenario, self.design)

    def violations(self) -> list[str]:
        """Constraints the plan breaks, re-checked from the design alone."""
        return violations(self.scenario, self.design)


#: The solver a plan's ``solver`` block names.
SOLVER_NAME = "CLARABEL via cvxpy (DPP)"


def solver_block(solution: "SchemeSolution") -> dict:
    """The ``solver`` block of a plan file: the solver, every run's statuses, times (s),
    iterations and notes summed over the runs, the options that mattered."""
    results = [r for _, r in solution.runs]
    block = {
        "name": SOLVER_NAME,
        "statuses": [s for r in results for s in r.statuses],
        "solver_time": sum(r.solver_time for r in results),
        "cpu_time": sum(r.cpu_time for r in results),  # the AO's processes, summed
        "wall_time": solution.wall_time,
        "iterations": sum(r.iterations for r in results),
        "retries": sum(r.retries for r in results),
        "retimed_solves": sum(r.retimed_solves for r in results),
        "power_method": solution.options.power_method,
        "notes": [n for r in results for n in r.notes],
        "workers": solution.options.workers,
    }
    if not solution.best.converged:
        block["notes"].append(f"stopped at the iteration cap ({solution.options.max_iterations}) before the "
                              f"gain in φ fell to ξ̂ = {solution.scenario.xi:g}")
    return block


def plan_from_solution(solution: "SchemeSolution") -> Plan:
    """The plan of a scheme's solution: its best design and trace, the solver block and, for
    Prop or a scheme run from more than one start, every start's outcome."""
    best, runs = solution.best, solution.runs
    chosen = best.trace[0]["start"]
    starts = tuple({"start": label, "cse": r.cse, "alpha": r.design.alpha, "iterations": r.iterations,
                    "converged": r.converged, "used": label == chosen} for label, r in runs)
    return Plan(scheme=solution.scheme, scenario=solution.scenario, design=best.design, trace=tuple(best.trace),
                solver=solver_block(solution),
                starts=starts if solution.scheme == "prop" or len(runs) > 1 else ())


def plan_from_period_solution(period: "PeriodSolution") -> Plan:
    """The plan of the best flight period, with the φ(T) curve and a note on the search."""
    plan = plan_from_solution(period.best)
    lo, hi = period.T_range
    notes = list(plan.solver.get("notes", [])) + [
        f"--optimize-T: {period.solves} solves over T in [{lo:g}, {hi:g}] s, best T = {plan.scenario.T:.4g} s"]
    return replace(plan, T_curve=period.curve, solver={**plan.solver, "notes": notes})


def solve_plan(scenario: Scenario, scheme: str = "prop", options: "SolveOptions | None" = None,
               warm_start: Design | None = None, period: "PeriodSearch | None" = None) -> Plan:
    """The plan of ``scheme`` on ``scenario`` (``options``: :class:`SolveOptions`' defaults if
    None); with ``period``, the best over the flight period T. The solvers are imported here, where
    a solve runs (cvxpy is a heavy import for the readers of plan files)."""
    from planner.solvers.options import SolveOptions

    options = SolveOptions() if options is None else options
    if period is not None:
        from planner.solvers.flight_period import optimize_flight_period

        return plan_from_period_solution(optimize_flight_period(scenario, scheme, period, options))
    from planner.solvers.schemes import solve

    return plan_from_solution(solve(scenario, scheme, options, warm_start))


#: The distributions a plan's provenance names (other documents pass their own).
PLAN_DISTRIBUTIONS = ("covert-relay", "numpy", "scipy", "cvxpy", "clarabel")


def software_versions(distributions=PLAN_DISTRIBUTIONS) -> dict[str, str]:
    """Python and the installed version of each distribution, for provenance."""
    out = {"python": platform.python_version()}
    for dist in distributions:
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "not installed"
    return out


def metrics_dict(scenario: Scenario, design: Design) -> dict[str, Any]:
    """The ``metrics`` block of a plan file: φ, R̄, both energies, bit/J and the claims."""
    ev = evaluate(scenario, design)
    return {
        "cse": ev.cse,
        "rate_avg": ev.rate_avg,
        "energy_paper": finite_or_none(ev.energy_paper),
        "energy_exact": ev.energy_exact,
        "bits_per_joule": ev.bits_per_joule,
        "claims": {
            "R1_sec": ev.R1.tolist(),
            "R2_sec": ev.R2.tolist(),
            "dep_lower": ev.dep_lower.tolist(),
            "covert_cap": ev.covert_cap.tolist(),
        },
    }


def plan_to_dict(plan: Plan) -> dict[str, Any]:
    """The JSON document of a plan (validates against :data:`PLAN_SCHEMA`)."""
    doc: dict[str, Any] = {
        "format": PLAN_FORMAT,
        "version": PLAN_VERSION,
        "scheme": plan.scheme,
        "scenario": plan.scenario.to_dict(),
        "alpha": plan.design.alpha,
        "waypoints": plan.design.waypoints.tolist(),
        "P_S": plan.design.P_S.tolist(),
        "P_R": plan.design.P_R.tolist(),
        "metrics": metrics_dict(plan.scenario, plan.design),
        "trace": [dict(row) for row in plan.trace],
        "solver": dict(plan.solver),
    }
    sc = plan.scenario
    doc["covertness"] = {
        "claim": {"eps": sc.eps, "criterion": sc.covert_criterion, "outage_max": sc.outage_max},
        "design": {"covert_margin": sc.covert_margin, "ratio_max": scenario_covert_ratio(sc)},
        "certify": None if plan.certification is None else dict(plan.certification),
    }
    if plan.starts:
        doc["starts"] = [dict(s) for s in plan.starts]
    if plan.T_curve:
        doc["T_curve"] = [dict(p) for p in plan.T_curve]
    doc["provenance"] = {"software": software_versions(), **plan.provenance}
    return seal_plan_document(doc)


def _refuse_oversized(doc: dict, source: str) -> None:
    """Refuse arrays longer than any valid scenario allows before the (slow) schema validation."""
    most = {"waypoints": MAXIMUM["N1"] + MAXIMUM["N2"] + 1, "P_S": MAXIMUM["N1"], "P_R": MAXIMUM["N2"]}
    for key, limit in most.items():
        value = doc.get(key)
        if isinstance(value, list) and len(value) > limit:
            raise PlanError(f"{source}: '{key}' has {len(value):,} entries; a plan has at most {limit:,} "
                            f"(N1, N2 <= {MAXIMUM['N1']:,})")


def plan_from_dict(doc: Any, source: str = "plan", *, allow_edited: bool = False,
                   sign_key: bytes | None = None) -> Plan:
    """Validate a plan document and rebuild the :class:`Plan` (raises :class:`PlanError`).

    The structure is checked first (its errors say more), then the integrity as
    :func:`check_integrity` does with ``allow_edited`` and ``sign_key``.
    """
    if not isinstance(doc, dict):
        raise PlanError(f"{source}: a plan must be a JSON object, got {type(doc).__name__}")
    if doc.get("format") != PLAN_FORMAT:
        raise PlanError(f"{source}: 'format' is {doc.get('format')!r}, expected {PLAN_FORMAT!r}")
    if doc.get("version") not in READABLE_VERSIONS:
        raise PlanError(f"{source}: plan version {doc.get('version')!r} is not supported "
                        f"(this software reads {', '.join(map(repr, READABLE_VERSIONS))})")
    _refuse_oversized(doc, source)
    PLAN_SCHEMA.validate(doc, source, PlanError)
    where = find_non_finite({key: doc[key] for key in PLAN_HASH_KEYS if key in doc})
    if where is not None:  # JSON Schema's "number" admits NaN and infinities from Python
        raise PlanError(f"{source}: '{key_path(where)}' is not a finite number")
    try:
        scenario = scenario_from_mapping(doc["scenario"], f"{source}: scenario")
    except ScenarioError as err:
        raise PlanError(str(err)) from None
    n_way, n1, n2 = len(doc["waypoints"]), len(doc["P_S"]), len(doc["P_R"])
    if n1 != scenario.N1 or n2 != scenario.N2 or n_way != scenario.N + 1:
        raise PlanError(f"{source}: sizes do not match the scenario: {n_way} waypoints, {n1} P_S, "
                        f"{n2} P_R for N1 = {scenario.N1}, N2 = {scenario.N2} "
                        f"(expected {scenario.N + 1}, {scenario.N1}, {scenario.N2})")
    claims = doc["metrics"]["claims"]
    for key, want in (("R1_sec", n1), ("R2_sec", n2), ("dep_lower", n1)):
        if len(claims[key]) != want:
            raise PlanError(f"{source}: metrics/claims/{key} has {len(claims[key])} values, expected {want}")
    check_integrity(doc, source, allow_edited=allow_edited, sign_key=sign_key)
    design = Design(alpha=doc["alpha"], waypoints=doc["waypoints"], P_S=doc["P_S"], P_R=doc["P_R"])
    return Plan(scheme=doc["scheme"], scenario=scenario, design=design,
                trace=tuple(doc["trace"]), solver=doc["solver"],
                starts=tuple(doc.get("starts", ())), T_curve=tuple(doc.get("T_curve", ())),
                certification=(doc.get("covertness") or {}).get("certify"),
                provenance={k: v for k, v in doc.get("provenance", {}).items() if k != "software"})


def read_plan_document(path: str | Path, *, allow_edited: bool = False, sign_key: bytes | None = None) -> dict:
    """Read and validate a plan file (strict JSON, schema, integrity), returning the raw document."""
    doc = read_json_file(path, PlanError, "plan file")
    plan_from_dict(doc, str(path), allow_edited=allow_edited, sign_key=sign_key)
    return doc


def load_plan(path: str | Path, *, allow_edited: bool = False, sign_key: bytes | None = None) -> Plan:
    """Load and validate a plan file (schema, scenario, sizes, integrity)."""
    path = Path(path)
    return plan_from_dict(read_json_file(path, PlanError, "plan file"), str(path), allow_edited=allow_edited,
                          sign_key=sign_key)


#: What a plan hash covers: the plan itself (scenario, design, claims), not how long it took.
PLAN_HASH_KEYS = ("format", "version", "scheme", "scenario", "alpha", "waypoints", "P_S", "P_R", "metrics",
                  "covertness")


def plan_hash(doc: dict) -> str:
    """SHA-256 of the canonical JSON of a plan's content (what a check result cites).

    Solver timings, the trace and provenance are left out, so two identical solves hash alike.
    """
    return hashlib.sha256(_canonical_content(doc)).hexdigest()


def _canonical_content(doc: dict) -> bytes:
    content = {key: doc.get(key) for key in PLAN_HASH_KEYS}
    return json.dumps(content, sort_keys=True, separators=(",", ":"), allow_nan=False).encode()


# ------------------------------------------------------------------ integrity and signatures
def sign_key_id(key: bytes) -> str:
    """A short public name of an HMAC key (first 16 hex digits of its SHA-256)."""
    return hashlib.sha256(key).hexdigest()[:16]


def plan_signature(doc: dict, key: bytes) -> str:
    """HMAC-SHA256 of a plan's canonical content under ``key`` (hex)."""
    return hmac.new(key, _canonical_content(doc), hashlib.sha256).hexdigest()


def seal_plan_document(doc: dict, sign_key: bytes | None = None) -> dict:
    """``doc`` with its ``integrity`` block: the content hash, and an HMAC signature with a key."""
    integrity: dict[str, Any] = {"content_sha256": plan_hash(doc)}
    if sign_key is not None:
        integrity["hmac_sha256"] = plan_signature(doc, sign_key)
        integrity["key_id"] = sign_key_id(sign_key)
    return {**doc, "integrity": integrity}


def check_integrity(doc: dict, source: str = "plan", *, allow_edited: bool = False,
                    sign_key: bytes | None = None) -> str:
    """Judge a plan document's integrity; returns what the verifiers record, or raises PlanError.

    - ``sealed``: the content hash matches (a signature, if any, not checked: no key given);
    - ``signed``: the content hash and the HMAC under ``sign_key`` match;
    - ``edited``: the content differs from its hash, accepted because ``allow_edited``;
    - ``unsealed``: a 1.0 plan (no hash), accepted only with ``allow_edited`` — a file without a
      hash cannot show it was not edited, so a compliance check refuses it by default.
    A key given for an unsigned plan, or a signature that does not match the key, is refused
    whatever ``allow_edited`` says: origin is what a signature proves.
    """
    integrity = doc.get("integrity")
    unsealed = doc.get("version") == "1.0" or not isinstance(integrity, dict)
    if unsealed and not allow_edited:
        raise PlanError(f"{source}: plan {doc.get('version')} file has no content hash, so edits cannot "
                        f"be ruled out; solve it again, or pass --allow-edited to check it as it is")
    status = "unsealed" if unsealed else "sealed"
    if not unsealed and integrity.get("content_sha256") != plan_hash(doc):
        if not allow_edited:
            raise PlanError(f"{source}: {EDITED} (its content no longer matches integrity/content_sha256; "
                            f"pass --allow-edited to check it as edited)")
        status = "edited"
    if sign_key is not None:
        signature = None if unsealed else integrity.get("hmac_sha256")
        if signature is None:
            raise PlanError(f"{source}: plan is not signed, but a signing key was given")
        if not hmac.compare_digest(signature, plan_signature(doc, sign_key)):
            raise PlanError(f"{source}: signature does not match the given key (plan signed with key "
                            f"{integrity.get('key_id')}, the key given is {sign_key_id(sign_key)})")
        status = "signed" if status == "sealed" else status
    return status


def claim_mismatches(doc: dict, rtol: float = 1e-9) -> list[str]:
    """Where a plan document's stored metrics or claims differ from the design's re-evaluation.

    Every stored number is re-derived: φ, R̄, both energies (``energy_paper`` null exactly when
    the paper model's energy is infinite), bit/J and each per-slot claim, covert cap included.
    """
    plan = plan_from_dict(doc, allow_edited=True)  # the re-derivation is what judges the numbers
    fresh = metrics_dict(plan.scenario, plan.design)
    stored_metrics = doc["metrics"]
    out = []
    for key in ("cse", "rate_avg", "energy_paper", "energy_exact", "bits_per_joule"):
        stored, want = stored_metrics[key], fresh[key]
        same = (stored is None and want is None) or (
            stored is not None and want is not None and math.isclose(stored, want, rel_tol=rtol, abs_tol=1e-12))
        if not same:
            out.append(f"metrics/{key}: stored {stored!r}, design gives {want!r}")
    for key in ("R1_sec", "R2_sec", "dep_lower", "covert_cap"):
        if key not in stored_metrics["claims"]:
            out.append(f"metrics/claims/{key}: missing (the design gives {len(fresh['claims'][key])} values)")
            continue
        stored = np.asarray(stored_metrics["claims"][key], dtype=float)
        want = np.asarray(fresh["claims"][key], dtype=float)
        if stored.shape != want.shape:
            out.append(f"metrics/claims/{key}: {stored.size} values, the design gives {want.size}")
            continue
        bad = np.flatnonzero(~np.isclose(stored, want, rtol=rtol, atol=1e-9))
        if len(bad):
            out.append(f"metrics/claims/{key}: {len(bad)} slot(s) differ from the design, first slot {bad[0] + 1}")
    return out


def write_plan(plan: Plan, path: str | Path, sign_key: bytes | None = None) -> Path:
    """Validate and atomically write a plan file (sealed; signed with ``sign_key``); returns the path."""
    doc = plan_to_dict(plan)  # sealed, unsigned
    if sign_key is not None:
        doc = seal_plan_document(doc, sign_key)
    PLAN_SCHEMA.validate(doc, str(path), PlanError)
    return write_json_atomic(doc, path)
