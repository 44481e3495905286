"""The plan file: versioned JSON described by ``planner/schemas/plan.schema.json``.

A plan is what every downstream tool reads (linksim, the MAVLink bridge, verify). Writing is
atomic (temporary file + rename); loading validates against the schema and rebuilds the
scenario through its validator, so a plan that loads is well-formed.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import platform
import tempfile
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import metadata
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np

from planner.design import Design, evaluate, violations
from planner.scenario import Scenario, ScenarioError, scenario_from_mapping

PLAN_FORMAT = "covert-relay-plan"
PLAN_VERSION = "1.1"
#: Plan versions this software reads (1.0 files lack the covertness design keys: defaults apply).
READABLE_VERSIONS = ("1.0", "1.1")
SCHEMA_PATH = Path(__file__).with_name("schemas") / "plan.schema.json"
SCHEMES = ("prop", "ben1", "ben2")


class PlanError(ValueError):
    """A plan file is unreadable, malformed or inconsistent; ``str(err)`` is one line."""


@lru_cache(maxsize=1)
def plan_schema() -> dict:
    """The committed JSON Schema of the plan file."""
    return json.loads(SCHEMA_PATH.read_text())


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
        """Exact re-evaluation of the design (MODEL.md §2–§6)."""
        return evaluate(self.scenario, self.design)

    def violations(self) -> list[str]:
        """Constraints the plan breaks, re-checked from the design alone."""
        return violations(self.scenario, self.design)


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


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
        "energy_paper": _finite_or_none(ev.energy_paper),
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
    """The JSON document of a plan (validates against :func:`plan_schema`)."""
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
        "design": {"covert_margin": sc.covert_margin, "ratio_max": sc.covert_ratio},
        "certify": None if plan.certification is None else dict(plan.certification),
    }
    if plan.starts:
        doc["starts"] = [dict(s) for s in plan.starts]
    if plan.T_curve:
        doc["T_curve"] = [dict(p) for p in plan.T_curve]
    doc["provenance"] = {"software": software_versions(), **plan.provenance}
    return doc


def _validate_document(doc: Any, source: str) -> None:
    validator = jsonschema.Draft202012Validator(plan_schema())
    errors = sorted(validator.iter_errors(doc), key=lambda e: list(e.absolute_path))
    if errors:
        err = errors[0]
        where = "/".join(str(p) for p in err.absolute_path) or "(top level)"
        more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
        raise PlanError(f"{source}: schema violation at '{where}': {err.message}{more}")


def plan_from_dict(doc: Any, source: str = "plan") -> Plan:
    """Validate a plan document and rebuild the :class:`Plan` (raises :class:`PlanError`)."""
    if not isinstance(doc, dict):
        raise PlanError(f"{source}: a plan must be a JSON object, got {type(doc).__name__}")
    if doc.get("format") != PLAN_FORMAT:
        raise PlanError(f"{source}: 'format' is {doc.get('format')!r}, expected {PLAN_FORMAT!r}")
    if doc.get("version") not in READABLE_VERSIONS:
        raise PlanError(f"{source}: plan version {doc.get('version')!r} is not supported "
                        f"(this software reads {', '.join(map(repr, READABLE_VERSIONS))})")
    _validate_document(doc, source)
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
    design = Design(alpha=doc["alpha"], waypoints=doc["waypoints"], P_S=doc["P_S"], P_R=doc["P_R"])
    return Plan(scheme=doc["scheme"], scenario=scenario, design=design,
                trace=tuple(doc["trace"]), solver=doc["solver"],
                starts=tuple(doc.get("starts", ())), T_curve=tuple(doc.get("T_curve", ())),
                certification=(doc.get("covertness") or {}).get("certify"),
                provenance={k: v for k, v in doc.get("provenance", {}).items() if k != "software"})


def read_json_file(path: str | Path, error: type[Exception] = PlanError, what: str = "plan file"):
    """Parse a JSON file; any problem raises ``error`` with one line naming the file."""
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise error(f"{path}: no such {what}") from None
    except json.JSONDecodeError as err:
        raise error(f"{path}: not valid JSON ({err.msg} at line {err.lineno})") from None
    except (OSError, UnicodeDecodeError) as err:
        raise error(f"{path}: cannot read ({err})") from None


def read_plan_document(path: str | Path) -> dict:
    """Read and schema-validate a plan file, returning the raw JSON document."""
    doc = read_json_file(path)
    plan_from_dict(doc, str(path))
    return doc


def load_plan(path: str | Path) -> Plan:
    """Load and validate a plan file (schema, scenario, sizes)."""
    path = Path(path)
    return plan_from_dict(read_plan_document(path), str(path))


#: What a plan hash covers: the plan itself (scenario, design, claims), not how long it took.
PLAN_HASH_KEYS = ("format", "version", "scheme", "scenario", "alpha", "waypoints", "P_S", "P_R", "metrics")


def plan_hash(doc: dict) -> str:
    """SHA-256 of the canonical JSON of a plan's content (what a check result cites).

    Solver timings, the trace and provenance are left out, so two identical solves hash alike.
    """
    content = {key: doc.get(key) for key in PLAN_HASH_KEYS}
    return hashlib.sha256(json.dumps(content, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def claim_mismatches(doc: dict, rtol: float = 1e-9) -> list[str]:
    """Where a plan document's stored metrics or claims differ from the design's re-evaluation."""
    plan = plan_from_dict(doc)
    fresh = metrics_dict(plan.scenario, plan.design)
    out = []
    for key in ("cse", "rate_avg", "energy_exact", "bits_per_joule"):
        if not math.isclose(doc["metrics"][key], fresh[key], rel_tol=rtol, abs_tol=1e-12):
            out.append(f"metrics/{key}: stored {doc['metrics'][key]!r}, design gives {fresh[key]!r}")
    for key in ("R1_sec", "R2_sec", "dep_lower"):
        stored = np.asarray(doc["metrics"]["claims"][key], dtype=float)
        bad = np.flatnonzero(~np.isclose(stored, fresh["claims"][key], rtol=rtol, atol=1e-9))
        if len(bad):
            out.append(f"metrics/claims/{key}: {len(bad)} slot(s) differ from the design, first slot {bad[0] + 1}")
    return out


def write_json_atomic(doc: dict, path: str | Path) -> Path:
    """Write ``doc`` as JSON to ``path`` atomically (no partial file is ever visible)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as fh:
            json.dump(doc, fh, indent=1, allow_nan=False)
            fh.write("\n")
            fh.flush()
            os.fsync(fh.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; give the file the usual mode
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_plan(plan: Plan, path: str | Path) -> Path:
    """Validate and atomically write a plan file; returns the path."""
    doc = plan_to_dict(plan)
    _validate_document(doc, str(path))
    return write_json_atomic(doc, path)
