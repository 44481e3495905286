"""The ``covert-relay-check`` 1.0 document: its schema and its assembly from a finished check."""

from __future__ import annotations

from foundation.schemas import Schema
from planner import model
from planner.plan import plan_hash, software_versions
from foundation.verdicts import CheckEntry, check_dicts, combine
from linksim.montecarlo.dep_claim import ROBUST_TOL
from linksim.montecarlo.jobs import PreparedCheck
from linksim.montecarlo.slot_rows import xy
from linksim.montecarlo.trials import Look, TrialPlan
from linksim.montecarlo.worst_case import RELAY_SEARCH

CHECK_FORMAT = "covert-relay-check"
CHECK_VERSION = "1.0"
CHECK_SCHEMA = Schema("linksim", "check")

#: How the statistics are made (the document's ``statistics``, less its per-check numbers).
STATISTICS = {
    "probabilities": "two-sided Clopper-Pearson; DEP = P_FA + P_MD with each at half the "
                     "slot's error (Bonferroni split)",
    "means": "two-sided empirical Bernstein (Maurer & Pontil 2009, Thm 4) on the rate's "
             "known range [0, B log2(1 + P_S|h_SR|²/σ²)]",
    "rate_R2": "deterministic at every draw and at the searched worst position; "
               "zero-failure upper bound on the violation probability",
    "per_check": "each check holds at the stated confidence jointly over its slots "
                 "(Bonferroni over slots)",
}
RARE_EVENTS = ("covert outage of the instantaneous warden also by importance sampling "
               "(exponential tilt), reported with its relative error")


def check_document_errors(doc) -> list[str]:
    """Schema violations of a check document, one line each (empty: valid)."""
    return CHECK_SCHEMA.violations(doc)


def worst_case_section(prepared: PreparedCheck) -> dict:
    """The document's ``worst_case``: both searches, per slot, with the analytic references."""
    inputs, w, e = prepared.inputs, prepared.warden, prepared.eavesdropper
    bound = 1.0 - inputs.eps
    exact_cap = model.covert_power_cap(w.mean_gain_SW, w.gain_RW, inputs.eps, inputs.radio.P_J_max)
    warden_slots = [{
        "slot": s + 1, "position": xy(w.position[s]), "relay_position": xy(w.relay[s]), "lambda": float(w.lam[s]),
        "dep_star": float(w.dep_star[s]), "dep_claimed": float(inputs.dep_claim[s]),
        "exact_margin": float(w.dep_star[s] - bound), "robust_margin": float(inputs.dep_claim[s] - bound),
        "robust_slack": float(w.dep_star[s] - inputs.dep_claim[s]),
        "P_S": float(inputs.P_S[s]), "exact_cap": float(exact_cap[s]),
    } for s in range(inputs.N1)]
    eav_slots = [{
        "slot": inputs.N1 + s + 1, "position": xy(e.position[s]), "relay_position": xy(e.relay[s]),
        "rate_min": float(e.rate[s]),
        "claim": float(inputs.R2_claim[s]), "margin": float(e.rate[s] - inputs.R2_claim[s]),
    } for s in range(inputs.N2)]
    violated = [d["slot"] for d in warden_slots if d["exact_margin"] < 0]
    invalid = [d["slot"] for d in warden_slots if d["robust_slack"] < -ROBUST_TOL]
    return {
        "method": "polar grid of the disk interior, dense boundary ring, then local refinement of "
                  "every slot at once (compass search inside, golden section along the boundary)",
        "relay": {"radius": inputs.radio.r_R, "method": RELAY_SEARCH},
        "warden": {"objective": "maximize λ = P_S|h̄_SW|²/(P̂|h_RW|²), i.e. minimize the paper's DEP*",
                   "covert_violations": violated, "robust_bound_invalid": invalid,
                   "evaluations": w.evaluations, "slots": warden_slots},
        "eavesdropper": {"objective": "maximize |h_RE|² per slot; minimize the phase-2 average",
                         "evaluations": e.evaluations, "slots": eav_slots,
                         "phase2_average": {"position": xy(e.average_position), "value": e.average,
                                            "relay_positions": [xy(p) for p in e.average_relay]}},
    }


def _plan_section(plan_doc: dict, prepared: PreparedCheck) -> dict:
    inputs = prepared.inputs
    sc = inputs.plan.scenario
    return {"hash": plan_hash(plan_doc), "integrity": inputs.integrity, "source": inputs.source,
            "scheme": inputs.plan.scheme, "N1": inputs.N1, "N2": inputs.N2, "eps": inputs.eps,
            "r_R": inputs.radio.r_R, "covert_criterion": sc.covert_criterion, "outage_max": inputs.outage_max,
            "jam_in_rate": sc.jam_in_rate, "rate_avg": inputs.rate_avg_claim}


def _statistics_section(prepared: PreparedCheck, looks: list[TrialPlan], last: Look,
                        checks: list[CheckEntry]) -> dict:
    settings, delta_check = prepared.inputs.settings, prepared.inputs.delta_check
    n_statistical = sum(1 for c in checks if c.requirement != "rate_R2")
    return {**STATISTICS,
            "statistical_checks": n_statistical,
            "overall_confidence": max(0.0, 1.0 - n_statistical * delta_check),
            "sequential": {"looks": [lk.warden for lk in looks], "stopped_at": last.trials.warden,
                           "error_per_look": last.delta} if settings.sequential else None,
            "rare_events": RARE_EVENTS}


def check_document(plan_doc: dict, prepared: PreparedCheck, looks: list[TrialPlan], last: Look, jobs: list,
                   checks: list[CheckEntry]) -> dict:
    """The check document of ``plan_doc`` after the look ``last`` (of ``looks``) at the data of
    ``jobs`` gave ``checks``; raises RuntimeError if it would violate its own schema (a bug here,
    never the user's input: an invalid document is never handed out)."""
    settings = prepared.inputs.settings
    doc = {
        "format": CHECK_FORMAT,
        "version": CHECK_VERSION,
        "plan": _plan_section(plan_doc, prepared),
        "seed": settings.seed,
        "confidence": settings.confidence,
        "settings": settings.statistical(),
        "trials": last.trials.as_dict(),
        "samples": sum(job.trials * job.slots for job in jobs),
        "wardens": [m.as_dict() for m in prepared.models if m.name != "paper" or "paper" in settings.wardens],
        "statistics": _statistics_section(prepared, looks, last, checks),
        "software": software_versions(),
        "worst_case": worst_case_section(prepared),
        "checks": check_dicts(checks),
        "overall": combine(c.verdict for c in checks),
    }
    CHECK_SCHEMA.validate(doc, "check document", RuntimeError)
    return doc
