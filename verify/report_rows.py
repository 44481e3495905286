"""Verdict rows: which requirement a check belongs to, and how verdicts combine.

A *row* of the compliance report is one requirement as checked by one source -- e.g.
covertness against the ``paper`` warden by Monte Carlo, or the speed constraint re-checked by
the planner. Within a run, several checks of the same row combine to the worst verdict.
"""

from __future__ import annotations

from typing import Iterable

from foundation.verdicts import SEVERITY, combine

#: Verdicts from the most to the least severe, as the report orders them.
VERDICT_ORDER = {str(v): i for i, v in enumerate(SEVERITY)}

#: The sources of checks, in report order, and how the report names them.
SOURCE_LABELS = {"planner": "plan re-check", "montecarlo": "Monte Carlo", "flight": "mock flight"}
SOURCES = tuple(SOURCE_LABELS)

#: The requirements in report order (anything else follows alphabetically), and their labels.
REQUIREMENT_LABELS = {
    "covertness": "covertness DEP >= 1-ε",
    "covert_outage": "per-block covert outage <= δ",
    "dep_claim": "DEP claim of the plan",
    "rate_R1": "R1 bound (phase 1)",
    "rate_R2": "R2 bound (phase 2)",
    "rate_avg": "average rate R̄",
    "secrecy": "secrecy",
    "speed": "speed <= V_max",
    "endpoint": "endpoints q_I, q_F",
    "power": "power bounds",
    "energy": "energy",
    "tracking": "flight tracking",
    "timing": "flight timing",
    "geofence": "inside the operating-area fence",
    "plan_integrity": "plan integrity (claims = design)",
    "design": "design well-formed",
}
REQUIREMENT_ORDER = tuple(REQUIREMENT_LABELS)


def worst(verdicts: Iterable[str]) -> str | None:
    """FAIL if any FAIL, else INCONCLUSIVE if any, else PASS; None for no verdicts."""
    verdicts = list(verdicts)
    return combine(verdicts) if verdicts else None


def row_key(source: str, check: dict) -> str:
    """``source:requirement`` or ``source:covertness[warden]``."""
    req = check.get("requirement", "?")
    warden = check.get("warden")
    return f"{source}:{req}[{warden}]" if warden else f"{source}:{req}"


def parse_row_key(key: str) -> tuple[str, str, str | None]:
    source, rest = key.split(":", 1)
    if rest.endswith("]") and "[" in rest:
        req, warden = rest[:-1].split("[", 1)
        return source, req, warden
    return source, rest, None


def row_label(key: str) -> str:
    source, req, warden = parse_row_key(key)
    label = REQUIREMENT_LABELS.get(req, req)
    if warden:
        label += f" — warden {warden}"
    return f"{label} ({SOURCE_LABELS.get(source, source)})"


def row_sort_key(key: str) -> tuple:
    source, req, warden = parse_row_key(key)
    r = REQUIREMENT_ORDER.index(req) if req in REQUIREMENT_ORDER else len(REQUIREMENT_ORDER)
    s = SOURCES.index(source) if source in SOURCES else len(SOURCES)
    return (r, req, s, warden or "")


def run_checks(record: dict) -> list[tuple[str, dict]]:
    """Every check of a run record as (row key, check), planner first."""
    out = []
    for source, doc in (("planner", record.get("planner_checks")), ("montecarlo", record.get("montecarlo")),
                        ("flight", record.get("flight"))):
        if doc:
            out.extend((row_key(source, c), c) for c in doc.get("checks", []))
    return out


def run_verdicts(record: dict) -> dict[str, str]:
    """Worst verdict per row for one run record."""
    rows: dict[str, list[str]] = {}
    for key, check in run_checks(record):
        rows.setdefault(key, []).append(check["verdict"])
    return {key: worst(v) for key, v in sorted(rows.items(), key=lambda kv: row_sort_key(kv[0]))}
