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
from planner.design import ENDPOINT_ATOL, Evaluation, Requirement
from planner.plan import Plan, check_integrity, claim_mismatches
from foundation.verdicts import FAIL, PASS, CheckEntry, check_dicts

PLANNER_WARDEN = "robust bound (P2b)"


def _check(requirement: str, lines: list[str], ok_message: str, worst_slot, margin, unit: str,
           **extra) -> CheckEntry:
    return CheckEntry(f"planner.{requirement}", requirement, FAIL if lines else PASS, worst_slot, margin,
                      "; ".join(lines) if lines else ok_message, {"unit": unit, "source": "planner", **extra})


def _flight_limit_checks(plan: Plan, ev: Evaluation, broken: dict[Requirement, list[str]]) -> list[CheckEntry]:
    """Speed (``P1f``, ``P1g``) and, when ``a_max`` is set, the transition acceleration."""
    sc, d, speeds = plan.scenario, plan.design, ev.speeds
    k = int(np.argmax(speeds))
    out = [_check(Requirement.SPEED.value, broken[Requirement.SPEED],
                  f"max segment speed {speeds[k]:.4g} m/s <= V_max = {sc.V_max:g} m/s (segment {k + 1})",
                  k + 1, sc.V_max - speeds[k], "m/s")]
    if sc.a_max is not None and sc.N > 1:
        acc = model.transition_accelerations(d.waypoints, d.alpha, sc.T, sc.N1, sc.N2)
        k = int(np.argmax(acc))
        out.append(_check(Requirement.ACCELERATION.value, broken[Requirement.ACCELERATION],
                          f"max transition acceleration {acc[k]:.4g} m/s² <= a_max = {sc.a_max:g} m/s² "
                          f"(waypoint {k + 1})", k + 1, sc.a_max - acc[k], "m/s²"))
    return out


def _endpoint_check(plan: Plan, broken: dict[Requirement, list[str]]) -> CheckEntry:
    sc, d = plan.scenario, plan.design
    misses = [float(np.linalg.norm(d.waypoints[0] - sc.point("q_I"))),
              float(np.linalg.norm(d.waypoints[-1] - sc.point("q_F")))]
    return _check(Requirement.ENDPOINT.value, broken[Requirement.ENDPOINT],
                  f"q[0] and q[N] within {max(misses):.2g} m of q_I and q_F (tolerance {ENDPOINT_ATOL:g} m)",
                  0 if misses[0] >= misses[1] else sc.N, ENDPOINT_ATOL - max(misses), "m")


def _covertness_check(plan: Plan, ev: Evaluation, broken: dict[Requirement, list[str]]) -> CheckEntry:
    """The robust DEP bound (``P2b``) in every phase-1 slot."""
    sc = plan.scenario
    dep_margin = ev.dep_lower - (1.0 - sc.eps)
    n = int(np.argmin(dep_margin))
    ratio = model.scenario_covert_ratio(sc)
    return _check(Requirement.COVERTNESS.value, broken[Requirement.COVERTNESS],
                  f"robust DEP lower bound >= 1 - ε = {1 - sc.eps:g} in all {sc.N1} phase-1 slots "
                  f"(lowest {ev.dep_lower[n]:.6g} in slot {n + 1}"
                  + (f"; designed for >= 1 - λ_max = {1 - ratio:.6g})" if ratio < sc.eps else ")"),
                  n + 1, dep_margin[n], "probability", warden=PLANNER_WARDEN)


def _power_check(plan: Plan, broken: dict[Requirement, list[str]]) -> CheckEntry:
    sc, d = plan.scenario, plan.design
    head_S, head_R = sc.P_S_max - d.P_S, sc.P_R_max - d.P_R
    i, j = int(np.argmin(head_S)), int(np.argmin(head_R))
    worst = (i + 1, head_S[i]) if head_S[i] <= head_R[j] else (sc.N1 + j + 1, head_R[j])
    return _check(Requirement.POWER.value, broken[Requirement.POWER],
                  f"0 <= P_S <= {sc.P_S_max:g} W and 0 <= P_R <= {sc.P_R_max:g} W in every slot",
                  worst[0], worst[1], "W")


def _energy_check(plan: Plan, ev: Evaluation, broken: dict[Requirement, list[str]]) -> CheckEntry:
    """A finite energy, and the paper's model bounding the exact one (docs/model.md §5)."""
    sc = plan.scenario
    bound_gap = ev.energy_paper - ev.energy_exact
    lines = list(broken[Requirement.ENERGY])
    if math.isfinite(ev.energy_paper) and bound_gap < -1e-9 * ev.energy_exact:
        lines.append(f"energy: paper-model energy {ev.energy_paper:.6g} J is below the exact "
                     f"{ev.energy_exact:.6g} J (docs/model.md §5 says it is an upper bound)")
    return _check(Requirement.ENERGY.value, lines,
                  f"E_sum = {ev.energy:.6g} J under the '{sc.energy_model}' model; the paper model "
                  f"({ev.energy_paper:.6g} J) bounds the exact one ({ev.energy_exact:.6g} J)",
                  None, bound_gap, "J")


def _integrity_check(plan_doc: dict, broken: dict[Requirement, list[str]]) -> CheckEntry:
    """The sealed content, the stored claims, and a well-formed design (``Requirement.DESIGN``)."""
    sealed = check_integrity(plan_doc, allow_edited=True)
    lines = ([f"plan {sealed}: its content does not match its integrity hash"] if sealed != "sealed" else []) \
        + claim_mismatches(plan_doc) + broken[Requirement.DESIGN]
    return _check("plan_integrity", lines,
                  "content matches its hash; stored metrics and per-slot claims equal the design's "
                  "re-evaluation",
                  None, None, "")


def plan_checks(plan: Plan, plan_doc: dict) -> list[dict]:
    """Planner-side verdicts of a plan: speed, acceleration, endpoint, covertness (P2b), power,
    energy, integrity (a malformed design counts against the integrity)."""
    broken: dict[Requirement, list[str]] = {requirement: [] for requirement in Requirement}
    for violation in plan.violations():
        broken[violation.requirement].append(violation.message)
    ev = plan.evaluation()
    return check_dicts([*_flight_limit_checks(plan, ev, broken), _endpoint_check(plan, broken),
                        _covertness_check(plan, ev, broken), _power_check(plan, broken),
                        _energy_check(plan, ev, broken), _integrity_check(plan_doc, broken)])
