"""``check_plan``: verify a plan's covertness and rate claims by simulation.

Pipeline: the plan's inputs and the deterministic worst-case search over the error disks
(:func:`linksim.montecarlo.jobs.prepare_check`) -> simulation jobs, look by look
(:func:`linksim.montecarlo.jobs.simulate_looks`) -> one typed check entry per requirement
(:mod:`covertness`, :mod:`dep_claim`, :mod:`rates`) -> the document (:mod:`document`).

The empirical side never calls the planner's robust or bound functions (``robust_*``,
``covert_power_cap``, ``detection_error_probability``, ``phase*_rate_lower_bound``); the
*analytic* references reported next to the estimates (the paper's DEP* at the searched worst
position, the closed forms of docs/model.md §10) do, and are labelled as such.
"""

from __future__ import annotations

from foundation.verdicts import INCONCLUSIVE, CheckEntry
from linksim.montecarlo.check_settings import CheckSettings
from linksim.montecarlo.covertness import covertness_check, outage_check
from linksim.montecarlo.dep_claim import dep_claim_check
from linksim.montecarlo.document import check_document
from linksim.montecarlo.jobs import PreparedCheck, prepare_check, simulate_looks
from linksim.montecarlo.rates import phase1_average, rate_avg_check, rate_R1_check, rate_R2_check
from linksim.montecarlo.trials import Look, look_schedule


def evaluate_checks(prepared: PreparedCheck, look: Look, tallies: dict) -> list[CheckEntry]:
    """Every requirement's check entry from the tallies of the look so far (keyed like the jobs)."""
    inputs, worst_w, worst_e, jobs = prepared.inputs, prepared.warden, prepared.eavesdropper, prepared.jobs
    checks = []
    for wm in prepared.models:
        if wm.name == "paper" and "paper" not in inputs.settings.wardens:
            continue  # simulated for the dep_claim check only
        checks.append(covertness_check(inputs, look, wm, worst_w, jobs.exact[wm.label], tallies))
        if wm.name == "instantaneous" and inputs.outage_max is not None:
            checks.append(outage_check(inputs, look, wm, worst_w, tallies))
    checks.append(dep_claim_check(inputs, look, worst_w, tallies))
    checks.append(rate_R1_check(inputs, look, jobs.relay_SR, jobs.rate_max_R1, tallies))
    checks.append(rate_R2_check(inputs, look, worst_e, tallies, jobs.tol2))
    checks.append(rate_avg_check(inputs, look, worst_e, phase1_average(inputs, look, jobs.rate_max_R1, tallies),
                                 tallies, jobs.tol_avg))
    return checks


def check_plan(plan_doc: dict, settings: CheckSettings | None = None, source: str = "plan", *,
               allow_edited: bool = False, sign_key: bytes | None = None) -> dict:
    """Verify a plan document by Monte Carlo; returns the ``covert-relay-check`` 1.0 document.

    Raises :class:`planner.plan.PlanError` for an invalid or edited plan (unless
    ``allow_edited``; the document's ``plan/integrity`` then says so) and
    :class:`linksim.montecarlo.check_settings.SettingsError` for impossible settings.
    A sequential check stops at the first look where no check is INCONCLUSIVE.
    """
    settings = settings or CheckSettings()
    prepared = prepare_check(plan_doc, settings, source, allow_edited=allow_edited, sign_key=sign_key)
    looks = look_schedule(prepared.trials, settings.sequential)
    delta = prepared.inputs.delta_check / len(looks)
    for trials, stage, tallies in simulate_looks(prepared.jobs, looks, settings):
        look = Look(trials, delta)
        checks = evaluate_checks(prepared, look, tallies)
        if all(c.verdict != INCONCLUSIVE for c in checks):
            break
    return check_document(plan_doc, prepared, looks, look, stage, checks)
