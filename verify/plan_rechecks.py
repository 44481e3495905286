"""The plan's own re-checks as verdicts: ``Plan.violations()`` grouped by their requirement.

These are the planner-side checks of a run: they re-evaluate the design under the planner's
robust model (so they show the plan is what it claims to be, not that the physics agrees --
that is the Monte-Carlo check's job). Each requirement gets one check entry in the contract's
shape ``{id, requirement, verdict, worst_slot, margin, message}`` plus ``unit`` and
``source = "planner"``.
"""

from __future__ import annotations

import math

import numpy as np

from planner import model
from planner.design import ENDPOINT_ATOL, Requirement
from planner.plan import Plan, check_integrity, claim_mismatches
from foundation.verdicts import FAIL, PASS, CheckEntry, check_dicts

PLANNER_WARDEN = "robust bound (P2b)"


def _check(requirement: str, lines: list[str], ok_message: str, worst_slot, margin, unit: str,
           **extra) -> CheckEntry:
    return CheckEntry(f"planner.{requirement}", requirement, FAIL if lines else PASS, worst_slot, margin,
                      "; ".join(lines) if lines else ok_message, {"unit": unit, "source": "planner", **extra})


def plan_checks(plan: Plan, plan_doc: dict) -> list[dict]:
    """Planner-side verdicts of a plan: speed, acceleration, endpoint, covertness (P2b), power,
    energy, integrity (a malformed design counts against the integrity)."""
    sc, d = plan.scenario, plan.design
    by_req: dict[str, list[str]] = {}
    for violation in plan.violations():
        by_req.setdefault(violation.requirement.value, []).append(violation.message)
    ev = plan.evaluation()
    out: list[CheckEntry] = []

    speeds = ev.speeds
    k = int(np.argmax(speeds))
    out.append(_check("speed", by_req.get("speed", []),
                      f"max segment speed {speeds[k]:.4g} m/s <= V_max = {sc.V_max:g} m/s (segment {k + 1})",
                      k + 1, sc.V_max - speeds[k], "m/s"))

    if sc.a_max is not None and sc.N > 1:
        acc = model.transition_accelerations(d.waypoints, d.alpha, sc.T, sc.N1, sc.N2)
        k = int(np.argmax(acc))
        out.append(_check(Requirement.ACCELERATION.value, by_req.get(Requirement.ACCELERATION.value, []),
                          f"max transition acceleration {acc[k]:.4g} m/s² <= a_max = {sc.a_max:g} m/s² "
                          f"(waypoint {k + 1})", k + 1, sc.a_max - acc[k], "m/s²"))

    misses = [float(np.linalg.norm(d.waypoints[0] - sc.point("q_I"))),
              float(np.linalg.norm(d.waypoints[-1] - sc.point("q_F")))]
    out.append(_check("endpoint", by_req.get("endpoint", []),
                      f"q[0] and q[N] within {max(misses):.2g} m of q_I and q_F (tolerance {ENDPOINT_ATOL:g} m)",
                      0 if misses[0] >= misses[1] else sc.N, ENDPOINT_ATOL - max(misses), "m"))

    dep_margin = ev.dep_lower - (1.0 - sc.eps)
    n = int(np.argmin(dep_margin))
    out.append(_check("covertness", by_req.get("covertness", []),
                      f"robust DEP lower bound >= 1 - ε = {1 - sc.eps:g} in all {sc.N1} phase-1 slots "
                      f"(lowest {ev.dep_lower[n]:.6g} in slot {n + 1}"
                      + (f"; designed for >= 1 - λ_max = {1 - model.scenario_covert_ratio(sc):.6g})" if model.scenario_covert_ratio(sc) < sc.eps
                         else ")"),
                      n + 1, dep_margin[n], "probability", warden=PLANNER_WARDEN))

    head_S, head_R = sc.P_S_max - d.P_S, sc.P_R_max - d.P_R
    i, j = int(np.argmin(head_S)), int(np.argmin(head_R))
    worst = (i + 1, head_S[i]) if head_S[i] <= head_R[j] else (sc.N1 + j + 1, head_R[j])
    out.append(_check("power", by_req.get("power", []),
                      f"0 <= P_S <= {sc.P_S_max:g} W and 0 <= P_R <= {sc.P_R_max:g} W in every slot",
                      worst[0], worst[1], "W"))

    bound_gap = ev.energy_paper - ev.energy_exact
    energy_lines = list(by_req.get("energy", []))
    if math.isfinite(ev.energy_paper) and bound_gap < -1e-9 * ev.energy_exact:
        energy_lines.append(f"energy: paper-model energy {ev.energy_paper:.6g} J is below the exact "
                            f"{ev.energy_exact:.6g} J (docs/model.md §5 says it is an upper bound)")
    out.append(_check("energy", energy_lines,
                      f"E_sum = {ev.energy:.6g} J under the '{sc.energy_model}' model; the paper model "
                      f"({ev.energy_paper:.6g} J) bounds the exact one ({ev.energy_exact:.6g} J)",
                      None, bound_gap, "J"))

    sealed = check_integrity(plan_doc, allow_edited=True)
    integrity = ([f"plan {sealed}: its content does not match its integrity hash"] if sealed != "sealed" else []) \
        + claim_mismatches(plan_doc) + by_req.get("design", [])
    out.append(_check("plan_integrity", integrity,
                      "content matches its hash; stored metrics and per-slot claims equal the design's "
                      "re-evaluation",
                      None, None, ""))
    return check_dicts(out)
