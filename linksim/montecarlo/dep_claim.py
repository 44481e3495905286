"""The plan's DEP claim: DEP >= claims.dep_lower of the paper warden at the searched worst
position of every phase-1 slot, decided by the simulation and the exact worst case together."""

from __future__ import annotations

from enum import StrEnum

import numpy as np

from foundation import stats
from foundation.verdicts import FAIL, INCONCLUSIVE, PASS, CheckEntry
from linksim.montecarlo.inputs import CheckInputs
from linksim.montecarlo.slot_rows import summarize, xy
from linksim.montecarlo.trials import Look
from linksim.montecarlo.worst_case import WardenWorstCase

#: DEP* at the searched worst position below the claimed bound by more than this proves the
#: claim wrong.
ROBUST_TOL = 1e-12
#: ... and the exact DEP* decides a straddling slot only where the simulation could have told it
#: apart: its interval no wider than this fraction of the claimed miss budget 1 - dep_lower, i.e.
#: the simulated miss probability known to within about a factor of two (a budget of a few trials
#: gives [0, 1], which corroborates nothing).
DEP_RESOLUTION = 0.5


class DecidedBy(StrEnum):
    """What decided a slot of the DEP claim (the document's ``decided_by``)."""

    SIMULATION = "simulation"
    SEARCH = "worst-case search"
    UNDECIDED = "undecided"


def dep_claim_verdicts(lower, upper, bound, dep_star):
    """Per-slot (verdict, decided_by) of the claim DEP >= ``bound`` at the worst warden position.

    The claim has two parts: the DEP formula at that position, tested by the simulation's
    interval [lower, upper], and the position itself, found deterministically by the worst-case
    search together with its exact DEP*. The interval alone decides when it clears the bound
    (PASS) or lies below it (FAIL). When it straddles the bound: DEP* < bound - ROBUST_TOL
    proves the claim wrong (FAIL); else if DEP* <= upper and the interval resolves the claim
    (width <= DEP_RESOLUTION (1 - bound)) the simulation agrees with the exact worst case, which
    decides (PASS); else the simulation contradicts the model's DEP* or is too coarse to say
    (INCONCLUSIVE, ``DecidedBy.UNDECIDED``)."""
    lower, upper, bound, dep_star = np.broadcast_arrays(
        *(np.asarray(v, dtype=float) for v in (lower, upper, bound, dep_star)))
    verdicts = stats.verdict(lower, upper, bound)
    decided_by = np.full(verdicts.shape, DecidedBy.SIMULATION, dtype=object)
    straddle = verdicts == INCONCLUSIVE
    disproved = straddle & (dep_star < bound - ROBUST_TOL)
    resolved = upper - lower <= DEP_RESOLUTION * (1.0 - bound)
    agrees = straddle & ~disproved & (dep_star <= upper) & resolved
    verdicts[disproved], verdicts[agrees] = FAIL, PASS
    decided_by[disproved | agrees] = DecidedBy.SEARCH
    decided_by[straddle & ~disproved & ~agrees] = DecidedBy.UNDECIDED
    return verdicts, decided_by


def dep_claim_check(inputs: CheckInputs, look: Look, worst: WardenWorstCase, tallies: dict) -> CheckEntry:
    """The plan's claim DEP >= dep_lower of the paper warden in every phase-1 slot at the
    searched worst position (:func:`dep_claim_verdicts`)."""
    S, n, t = inputs.N1, look.trials.warden, tallies[("worst", "paper")]
    fa, md = t.get_count("false_alarms"), t.get_count("misses")
    est, lo, hi = stats.sum_of_probabilities_estimate(fa, md, n, look.delta / S)
    bound, dep_star = inputs.dep_claim, worst.dep_star
    verdicts, decided_by = dep_claim_verdicts(lo, hi, bound, dep_star)
    exact = decided_by == DecidedBy.SEARCH  # decided by the exact DEP*: that is the slot's value
    value, v_lo, v_hi = (np.where(exact, dep_star, x) for x in (est, lo, hi))
    slots = [{"slot": s + 1, "verdict": verdicts[s], "decided_by": decided_by[s], "estimate": float(est[s]),
              "lower": float(lo[s]), "upper": float(hi[s]), "bound": float(bound[s]),
              "margin": float(value[s] - bound[s]), "position": xy(worst.position[s]),
              "dep_star": float(dep_star[s]), "robust_slack": float(dep_star[s] - bound[s])} for s in range(S)]
    verdict, w, margin = summarize(verdicts, value, v_lo, v_hi, bound)
    return CheckEntry("dep_claim", "dep_claim", verdict, w + 1, margin, _dep_claim_message(verdict, slots, w),
                      {"warden": "paper", "bound": "claims.dep_lower per phase-1 slot",
                       "decision": "the simulated DEP interval at the searched worst position decides when it "
                                   "clears or misses dep_lower; where it straddles dep_lower the exact DEP* "
                                   "there decides, provided the interval does not lie below DEP*",
                       "confidence": inputs.settings.confidence, "slots": slots})


def _dep_claim_message(verdict, slots, w) -> str:
    e = slots[w]
    count = {by: sum(1 for x in slots if x["decided_by"] == by) for by in (DecidedBy.SIMULATION, DecidedBy.UNDECIDED)}
    invalid = [x["slot"] for x in slots if x["robust_slack"] < -ROBUST_TOL]
    analytic = (f"; the worst-case search proves the claim wrong at slot(s) {invalid[:5]} "
                f"(DEP* = {slots[invalid[0] - 1]['dep_star']:.6f} < claimed {slots[invalid[0] - 1]['bound']:.6f})"
                if invalid else "; the worst-case search confirms dep_lower <= DEP* in every slot")
    by_search = [x["verdict"] for x in slots if x["decided_by"] == DecidedBy.SEARCH]
    exact = "".join(f"; {k} slot(s) {what} by the exact worst case ({why})" for k, what, why in (
        (by_search.count(PASS), "decided", "simulation interval contains DEP*"),
        (by_search.count(FAIL), "proved wrong", "DEP* < dep_lower inside the simulation interval")) if k)
    interval = f"DEP in [{e['lower']:.6f}, {e['upper']:.6f}]"
    if verdict == FAIL and e["decided_by"] == DecidedBy.SEARCH:
        head = (f"claimed dep_lower above the exact worst case at slot {e['slot']}: DEP* = {e['dep_star']:.6f} "
                f"< {e['bound']:.6f} ({interval} straddles it)")
    elif verdict == FAIL:
        head = (f"simulated paper-warden DEP below the claimed dep_lower at slot {e['slot']}: "
                f"{e['upper']:.6f} < {e['bound']:.6f}")
    elif verdict == INCONCLUSIVE and e["upper"] < e["dep_star"]:
        head = (f"{count[DecidedBy.UNDECIDED]} slot(s) undecided: the simulation contradicts the model's DEP* at the worst "
                f"position; closest slot {e['slot']}: {interval} straddles dep_lower = {e['bound']:.6f} and lies "
                f"below DEP* = {e['dep_star']:.6f}")
    elif verdict == INCONCLUSIVE:
        head = (f"{count[DecidedBy.UNDECIDED]} slot(s) undecided: the simulated interval is too wide to corroborate the exact "
                f"worst case (wider than {DEP_RESOLUTION:g} x (1 - dep_lower)); closest slot {e['slot']}: {interval} "
                f"straddles dep_lower = {e['bound']:.6f}")
    else:
        head = (f"DEP >= dep_lower in all {len(slots)} slots, {count[DecidedBy.SIMULATION]} decided by the simulation "
                f"alone; closest slot {e['slot']}: {interval}, DEP* = {e['dep_star']:.6f} >= {e['bound']:.6f}")
    return head + exact + analytic
