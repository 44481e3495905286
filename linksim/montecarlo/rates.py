"""The rate requirements: the ergodic relay rate R1 per phase-1 slot, the secrecy rate R2 at
every eavesdropper position per phase-2 slot, and the flight's average rate R̄."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner import model
from foundation import stats
from foundation.verdicts import FAIL, INCONCLUSIVE, PASS, CheckEntry, combine
from linksim.montecarlo.inputs import CheckInputs
from linksim.montecarlo.slot_rows import RELAY_DISK_CLAUSE, drawn_relay, summarize, xy
from linksim.montecarlo.trials import Look
from linksim.montecarlo.worst_case import EavesdropperWorstCase

#: What the R1 claim means under each jamming semantics of the plan.
R1_SEMANTICS = {"worst": "E over h_RR at the worst jamming draw P_J = P̂ (jam_in_rate = peak: the "
                         "bound must hold for every draw of P_J)",
                "joint": "E over h_RR and P_J ~ U[0, P̂] (jam_in_rate = mean)"}


@dataclass(frozen=True)
class Interval:
    """An estimate and its two-sided confidence interval, bit/s (floats, or arrays per slot)."""

    estimate: float | np.ndarray
    lower: float | np.ndarray
    upper: float | np.ndarray


def _rate_interval(t, label: str, claim, rate_max, trials: int, alpha: float) -> Interval:
    """The ergodic rate of semantics ``label`` per slot: the claim plus the simulated mean
    offset from it, within its empirical-Bernstein interval clipped to the range [0, R_max]."""
    S = len(rate_max)
    d, d2 = t.total(f"{label}_sum")[:S] / trials, t.total(f"{label}_sq")[:S] / trials
    mean = claim + d
    hw = stats.bernstein_halfwidth_from_moments(d, d2, trials, rate_max, alpha)
    return Interval(mean, np.maximum(mean - hw, 0.0), np.minimum(mean + hw, rate_max))


def rate_R1_check(inputs: CheckInputs, look: Look, relay_SR, rate_max, tallies: dict) -> CheckEntry:
    """Ergodic R1 >= claims.R1_sec in every phase-1 slot with the relay at its disk point
    farthest from S (``relay_SR``, where the rate lies in [0, ``rate_max``]), at the plan's
    semantics."""
    S, n, r, t = inputs.N1, look.trials.rate_R1, inputs.radio, tallies[("rate1",)]
    est = {label: _rate_interval(t, label, inputs.R1_claim, rate_max, n, look.delta / S) for label in R1_SEMANTICS}
    claimed = est[inputs.semantics]
    mean, lo, hi, bound = claimed.estimate, claimed.lower, claimed.upper, inputs.R1_claim
    verdicts = stats.verdict(lo, hi, bound)
    other = "joint" if inputs.semantics == "worst" else "worst"
    slots = [{"slot": s + 1, "verdict": verdicts[s], "estimate": float(mean[s]), "lower": float(lo[s]),
              "upper": float(hi[s]), "bound": float(bound[s]), "margin": float(mean[s] - bound[s]),
              "range": float(rate_max[s]), "relay_position": xy(relay_SR[s]),
              other: {"estimate": float(est[other].estimate[s]), "lower": float(est[other].lower[s]),
                      "upper": float(est[other].upper[s])}} for s in range(S)]
    verdict, w, margin = summarize(verdicts, mean, lo, hi, bound)
    e = slots[w]
    msg = {FAIL: f"ergodic R1 below the claim at slot {e['slot']}: {e['estimate']:.1f} bit/s "
                 f"(upper {e['upper']:.1f}) < claimed {e['bound']:.1f}",
           INCONCLUSIVE: f"slot {e['slot']}: ergodic R1 {e['estimate']:.1f} bit/s in [{e['lower']:.1f}, "
                         f"{e['upper']:.1f}] straddles the claim {e['bound']:.1f}",
           PASS: f"ergodic R1 >= claim in all {S} slots; smallest margin {e['margin']:.1f} bit/s "
                 f"(lower bound {e['lower'] - e['bound']:+.1f}) at slot {e['slot']}"}[verdict]
    semantics = R1_SEMANTICS[inputs.semantics]
    return CheckEntry("rate_R1", "rate_R1", verdict, w + 1, margin, f"{msg} [{semantics}]",
                      {"bound": "claims.R1_sec per phase-1 slot" + RELAY_DISK_CLAUSE * (r.r_R > 0),
                       "semantics": semantics, "confidence": inputs.settings.confidence, "slots": slots})


def phase1_average(inputs: CheckInputs, look: Look, rate_max, tallies: dict) -> Interval:
    """The phase-1 term (α/N1)Σ R of R̄ per trial, at the plan's semantics, within its own
    empirical-Bernstein interval at the check's full error (the rate_avg check's phase 1;
    ``rate_max`` as for :func:`rate_R1_check`)."""
    S, n, t = inputs.N1, look.trials.rate_R1, tallies[("rate1",)]
    d, d2 = t.total("average_sum")[S] / n, t.total("average_sq")[S] / n
    avg_range = float(model.phase1_average_rate(inputs.alpha, rate_max))
    avg_mean = float(model.phase1_average_rate(inputs.alpha, inputs.R1_claim)) + d
    hw = float(stats.bernstein_halfwidth_from_moments(d, d2, n, avg_range, look.delta))
    return Interval(avg_mean, max(avg_mean - hw, 0.0), min(avg_mean + hw, avg_range))


def _rate_R2_slot(inputs: CheckInputs, worst: EavesdropperWorstCase, s: int, viol, viol_hi, minimum,
                  search_margin, tol, n: int, alpha_slot: float) -> dict:
    """One phase-2 slot's row: violations among the drawn positions, the smallest drawn and
    searched margins, and the bound on the violation probability."""
    bad = viol[s] > 0 or search_margin[s] < -tol[s]
    upper = stats.zero_failure_upper(n, alpha_slot) if viol[s] == 0 else float(viol_hi[s])
    return {"slot": inputs.N1 + s + 1, "verdict": FAIL if bad else PASS, "claim": float(inputs.R2_claim[s]),
            "violations": int(viol[s]), "trials": n,
            "margin": min(float(minimum["value"][s]), float(search_margin[s])),
            "min_drawn_margin": float(minimum["value"][s]), "min_drawn_position": xy(minimum["witness"][s]),
            "min_drawn_relay_position": drawn_relay(minimum["witness"][s]),
            "search_relay_position": xy(worst.relay[s]),
            "search_rate": float(worst.rate[s]), "search_margin": float(search_margin[s]),
            "search_position": xy(worst.position[s]),
            "violation_probability_upper": float(upper), "tolerance": float(tol[s])}


def rate_R2_check(inputs: CheckInputs, look: Look, worst: EavesdropperWorstCase, tallies: dict, tol) -> CheckEntry:
    """R2 >= claims.R2_sec in every phase-2 slot at every drawn eavesdropper (and relay) position
    and at the searched worst one; deterministic comparisons within ``tol`` (bit/s)."""
    S, n, t = inputs.N2, look.trials.rate_R2, tallies[("rate2",)]
    alpha_slot = look.delta / S
    viol = t.get_count("violations")[:S]
    _, viol_hi = stats.clopper_pearson(viol, n, 2 * alpha_slot)  # one-sided upper at alpha_slot
    search_margin = worst.rate - inputs.R2_claim
    slots = [_rate_R2_slot(inputs, worst, s, viol, viol_hi, t.minima["margin"], search_margin, tol, n, alpha_slot)
             for s in range(S)]
    margins = np.array([x["margin"] for x in slots])
    verdict = combine(x["verdict"] for x in slots)
    fails = [i for i in range(S) if slots[i]["verdict"] == FAIL]
    w = min(fails, key=lambda i: margins[i]) if fails else int(np.argmin(margins))
    return CheckEntry("rate_R2", "rate_R2", verdict, slots[w]["slot"], float(margins[w]),
                      _rate_R2_message(inputs, verdict, slots[w], len(fails), n, S),
                      {"bound": "claims.R2_sec per phase-2 slot, at every eavesdropper position in its disk"
                                + RELAY_DISK_CLAUSE * (inputs.radio.r_R > 0),
                       "confidence": inputs.settings.confidence, "slots": slots})


def _rate_R2_message(inputs: CheckInputs, verdict, e: dict, n_fail: int, n: int, S: int) -> str:
    if verdict == FAIL:
        drawn = e["min_drawn_margin"] <= e["search_margin"]
        witness = e["min_drawn_position"] if drawn else e["search_position"]
        relay = e["min_drawn_relay_position"] if drawn else e["search_relay_position"]
        at_relay = f" and the relay at ({relay[0]:.2f}, {relay[1]:.2f}) m" if inputs.radio.r_R > 0 else ""
        return (f"secrecy rate below the claim in {n_fail} slot(s); worst slot {e['slot']}: "
                f"{e['margin']:.1f} bit/s below R2_sec = {e['claim']:.1f} with the eavesdropper at "
                f"({witness[0]:.2f}, {witness[1]:.2f}) m{at_relay}; {e['violations']} of {n} drawn positions violate")
    rounding = f", float rounding within the {e['tolerance']:.2g} bit/s tolerance" if e["margin"] < 0 else ""
    return (f"R2 >= claim at all {n} drawn positions and at the searched worst position in all {S} "
            f"slots (smallest margin {e['margin']:.3g} bit/s at slot {e['slot']}{rounding}); violation "
            f"probability <= {e['violation_probability_upper']:.2g} per slot")


def rate_avg_check(inputs: CheckInputs, look: Look, worst: EavesdropperWorstCase, phase1: Interval,
                   tallies: dict, tol: float) -> CheckEntry:
    """R̄ >= metrics.rate_avg: the phase-1 term's interval (:func:`phase1_average`) and the
    phase-2 term's smallest value over the drawn and the searched eavesdropper positions
    (deterministic within ``tol``, bit/s)."""
    n, t, claim = look.trials.rate_R2, tallies[("rate2",)], inputs.rate_avg_claim
    p1_mean, p1_lo, p1_hi = phase1.estimate, phase1.lower, phase1.upper
    m = t.minima["margin"]
    drawn_min = claim + float(m["value"][inputs.N2])
    p2 = min(drawn_min, worst.average)
    p2_position = xy(m["witness"][inputs.N2]) if drawn_min <= worst.average else xy(worst.average_position)
    v1 = stats.verdict(p1_lo, p1_hi, claim).item()
    v2 = FAIL if p2 < claim - tol else PASS
    verdict = combine([v1, v2])
    estimate = min(p1_mean, p2)
    lower, upper = min(p1_lo, p2), min(p1_hi, p2)
    if verdict == FAIL:
        part = "phase 2" if v2 == FAIL else "phase 1"
        msg = (f"R̄ below the claim {claim:.1f} bit/s ({part}): phase 1 in [{p1_lo:.1f}, {p1_hi:.1f}], "
               f"phase 2 worst {p2:.1f} with the eavesdropper at ({p2_position[0]:.2f}, {p2_position[1]:.2f}) m")
    elif verdict == INCONCLUSIVE:
        msg = f"phase-1 average in [{p1_lo:.1f}, {p1_hi:.1f}] bit/s straddles the claimed R̄ = {claim:.1f}"
    else:
        msg = (f"R̄ >= claim {claim:.1f} bit/s: phase 1 >= {p1_lo:.1f}, phase 2 worst {p2:.1f} over "
               f"{n} drawn and the searched eavesdropper positions")
    return CheckEntry(
        "rate_avg", "rate_avg", verdict, None, float(estimate - claim), msg,
        {"bound": "metrics.rate_avg", "confidence": inputs.settings.confidence, "claim": claim,
         "estimate": estimate, "lower": lower, "upper": upper,
         "phase1": {"estimate": p1_mean, "lower": p1_lo, "upper": p1_hi, "verdict": v1},
         "phase2": {"worst": p2, "position": p2_position, "worst_drawn": drawn_min,
                    "search": worst.average, "search_position": xy(worst.average_position),
                    "violations": int(t.get_count("violations")[inputs.N2]), "trials": n, "verdict": v2}})
