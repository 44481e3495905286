"""The covertness requirements: DEP >= 1 - ε for every simulated warden model at its worst
position, and the instantaneous warden's per-block covert outage P(DEP_block < 1 - ε) <= δ
(docs/model.md §10)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum, StrEnum

import numpy as np
from scipy.special import ndtri

from foundation import stats
from foundation.io import finite_or_none
from foundation.verdicts import FAIL, INCONCLUSIVE, CheckEntry
from linksim.montecarlo.check_settings import CheckSettings
from linksim.montecarlo.inputs import CheckInputs
from linksim.montecarlo.kernels import outage_log_scale
from linksim.montecarlo.slot_rows import RELAY_DISK_CLAUSE, drawn_relay, summarize, xy
from linksim.montecarlo.trials import Look
from linksim.montecarlo.wardens import WardenModel, instantaneous_outage
from linksim.montecarlo.worst_case import WardenWorstCase

#: Below this many naive outage events the importance-sampling estimate is the one reported.
RARE_EVENT_COUNT = 100


class OutageMethod(StrEnum):
    """How the outage requirement is decided (the document's ``method``)."""

    COUNTING = "counting"
    IMPORTANCE_SAMPLING = "importance_sampling"


#: How each method's interval is made, as the check's message says.
METHOD_TEXT = {OutageMethod.COUNTING: "Clopper-Pearson on the outage count",
               OutageMethod.IMPORTANCE_SAMPLING: "importance sampling, empirical-Bernstein interval"}


class ImportanceOutcome(Enum):
    """What importance sampling gave in one slot; the value is the note the document shows
    when there is no estimate."""

    ESTIMATED = None
    NO_OUTAGE_POSSIBLE = "no outage possible (no source power at W)"
    NO_EVENT_DRAWN = "no outage event drawn"


@dataclass(frozen=True)
class SlotOutage:
    """One slot's outage estimates: the document's row, and how importance sampling fared
    (None: it was not run)."""

    row: dict
    importance: ImportanceOutcome | None


def _where(e: dict, relay=None) -> str:
    """A slot row's slot and warden position (and ``relay``'s), as the messages name them."""
    where = f"slot {e['slot']}, warden at ({e['position'][0]:.2f}, {e['position'][1]:.2f}) m"
    return where if relay is None else where + f" and relay at ({relay[0]:.2f}, {relay[1]:.2f}) m"


def _disk_row(disk, s: int, n: int, alpha_slot: float) -> dict:
    """A slot's DEP with the warden drawn uniformly in its disk, and the worst drawn position."""
    d_fa, d_md = disk.get_count("false_alarms"), disk.get_count("misses")
    d_est, d_lo, d_hi = stats.sum_of_probabilities_estimate(d_fa[s], d_md[s], n, alpha_slot)
    m = disk.minima["neg_lambda"]
    return {"estimate": float(d_est), "lower": float(d_lo), "upper": float(d_hi),
            "false_alarms": int(d_fa[s]), "misses": int(d_md[s]), "trials": n,
            "worst_drawn": {"position": xy(m["witness"][s]), "lambda": float(-m["value"][s]),
                            "relay_position": drawn_relay(m["witness"][s])}}


def covertness_check(inputs: CheckInputs, look: Look, wm: WardenModel, worst: WardenWorstCase, exact,
                     tallies: dict) -> CheckEntry:
    """DEP >= 1 - ε of warden model ``wm`` in every phase-1 slot at its worst position (``exact``:
    the model's exact DEP there, reported next to the estimate)."""
    S, n, bound = inputs.N1, look.trials.warden, 1.0 - inputs.eps
    alpha_slot = look.delta / S
    t = tallies[("worst", wm.label)]
    fa, md = t.get_count("false_alarms"), t.get_count("misses")
    est, lo, hi = stats.sum_of_probabilities_estimate(fa, md, n, alpha_slot)
    verdicts = stats.verdict(lo, hi, bound)
    disk = tallies.get(("disk", wm.label))
    outage = outage_estimates(inputs, look, wm, worst, tallies) if wm.name == "instantaneous" else None
    slots = []
    for s in range(S):
        entry = {
            "slot": s + 1, "verdict": verdicts[s], "estimate": float(est[s]), "lower": float(lo[s]),
            "upper": float(hi[s]), "bound": bound, "margin": float(est[s] - bound),
            "false_alarms": int(fa[s]), "misses": int(md[s]), "trials": n,
            "position": xy(worst.position[s]), "reference": float(exact[s]),
        }
        if disk is not None:
            entry["disk"] = _disk_row(disk, s, n, alpha_slot)
        if outage is not None:
            entry["outage"] = outage[s].row
        slots.append(entry)
    verdict, worst_slot, margin = summarize(verdicts, est, lo, hi, bound)
    reference = {"paper": "the paper's DEP* at the worst position",
                 "instantaneous": "1 - λ(1 - e^{-1/λ}) (docs/model.md §10)",
                 "finite": f"exact {wm.samples}-sample error curve at its optimal threshold",
                 "noise-uncertainty": "exact noise-averaged error at the warden's optimal threshold"}[wm.name]
    msg = _covert_message(inputs, look, wm, verdict, slots, worst_slot, worst)
    if outage is not None:
        k = max(range(S), key=lambda i: outage[i].row["estimate"])
        msg += (f"; per-block covert outage P(DEP < 1 - ε) up to {outage[k].row['estimate']:.3g} "
                f"(slot {k + 1}; closed form e^(-ε/λ) = {outage[k].row['closed_form']:.3g})")
    return CheckEntry(
        f"covertness.{wm.name}" + (f".n{wm.samples}" if wm.samples else ""), "covertness", verdict,
        worst_slot + 1, margin, msg,
        {"warden": wm.name, "warden_model": wm.as_dict(),
         "bound": f"DEP >= 1 - eps = {bound:g} at the worst warden position of every phase-1 slot"
                  + RELAY_DISK_CLAUSE * (inputs.radio.r_R > 0),
         "confidence": inputs.settings.confidence, "reference": reference,
         "slots": slots})


def _covert_message(inputs: CheckInputs, look: Look, wm, verdict, slots, worst_slot, worst: WardenWorstCase) -> str:
    e = slots[worst_slot]
    where = _where(e, worst.relay[worst_slot] if inputs.radio.r_R > 0 else None)
    if verdict == FAIL:
        n_fail = sum(1 for x in slots if x["verdict"] == FAIL)
        return (f"{wm.label}: DEP < 1 - ε in {n_fail} slot(s); worst {where}: DEP = {e['estimate']:.6f} "
                f"(interval [{e['lower']:.6f}, {e['upper']:.6f}]) < {e['bound']:g}")
    drawn = [x["slot"] for x in slots if "disk" in x and x["disk"]["worst_drawn"]["lambda"]
             > worst.lam[x["slot"] - 1] * (1 + 1e-9)]
    extra = f"; WARNING: a drawn position beat the searched worst in slot(s) {drawn[:5]}" if drawn else ""
    if verdict == INCONCLUSIVE:
        n_inc = sum(1 for x in slots if x["verdict"] == INCONCLUSIVE)
        need = stats.trials_to_decide(1.0 - e["estimate"], e["estimate"] - e["bound"], look.delta / inputs.N1)
        more = f"; about {need:.2g} trials per slot would decide it" if need else ""
        return (f"{wm.label}: {n_inc} slot(s) straddle 1 - ε; closest {where}: DEP = {e['estimate']:.6f} "
                f"in [{e['lower']:.6f}, {e['upper']:.6f}]{more}{extra}")
    return (f"{wm.label}: DEP >= {e['bound']:g} in all {len(slots)} slots at {inputs.settings.confidence:g} "
            f"confidence; smallest lower bound {e['lower']:.6f} at {where}{extra}")


def _importance_row(c: float, w1: float, w2: float, events: int, n: int, alpha_slot: float):
    """(document row, outcome) of one slot's importance-sampling outage estimate e^{-c} x mean
    weight, from the first two moments w1, w2 of the scaled weights."""
    if not np.isfinite(c) or w1 == 0:
        outcome = ImportanceOutcome.NO_OUTAGE_POSSIBLE if not np.isfinite(c) else ImportanceOutcome.NO_EVENT_DRAWN
        return ({"estimate": 0.0, "log10_estimate": None, "relative_error": None, "events": int(events),
                 "trials": n, "note": outcome.value}, outcome)
    z = float(-ndtri(alpha_slot / 2))
    rel = math.sqrt(max(w2 - w1 * w1, 0.0) / n) / w1
    log10 = -c / math.log(10.0) + math.log10(w1)
    # the scaled weights lie in [0, e^{θc}/θ] (largest at the outage edge X = c), so the
    # empirical-Bernstein interval of their mean is exact, not a normal approximation
    theta = min(1.0, 1.0 / c)
    hw = float(stats.bernstein_halfwidth_from_moments(w1, w2, n, math.exp(theta * c) / theta, alpha_slot))
    scale = math.exp(-c)
    return ({"estimate": finite_or_none(10.0 ** log10) if log10 > -300 else 0.0, "log10_estimate": log10,
             "relative_error": rel, "events": int(events), "trials": n,
             "interval_approx": [max(0.0, 10.0 ** log10 * (1 - z * rel)), 10.0 ** log10 * (1 + z * rel)],
             "interval": [scale * max(w1 - hw, 0.0), min(1.0, scale * (w1 + hw))]},
            ImportanceOutcome.ESTIMATED)


def outage_estimates(inputs: CheckInputs, look: Look, wm: WardenModel, worst: WardenWorstCase,
                     tallies: dict) -> list[SlotOutage]:
    """Per-block covert outage P(DEP_block < 1 - ε) of the instantaneous warden, per slot: by
    counting at the worst position and in the disk, and by importance sampling when it ran."""
    S, n = inputs.N1, look.trials.warden
    alpha_slot = look.delta / S
    t, disk = tallies[("worst", wm.label)], tallies[("disk", wm.label)]
    k, kd = t.get_count("outages"), disk.get_count("outages")
    lo, hi = stats.clopper_pearson(k, n, alpha_slot)
    lo_d, hi_d = stats.clopper_pearson(kd, n, alpha_slot)
    closed = instantaneous_outage(worst.lam, inputs.eps)
    block_mean = t.total("block_dep") / n
    importance = tallies.get(("outage-is", wm.label))
    if importance is not None:
        c = outage_log_scale(worst.lam, inputs.eps)
        w1, w2 = importance.total("weight") / n, importance.total("weight_sq") / n
        events = importance.get_count("events")
    out = []
    for s in range(S):
        row = {"count": int(k[s]), "trials": n, "estimate": float(k[s] / n), "lower": float(lo[s]),
               "upper": float(hi[s]), "closed_form": float(closed[s]), "block_dep_mean": float(block_mean[s]),
               "disk": {"count": int(kd[s]), "estimate": float(kd[s] / n), "lower": float(lo_d[s]),
                        "upper": float(hi_d[s]), "block_dep_mean": float(disk.total("block_dep")[s] / n)}}
        outcome = None
        if importance is not None:
            row["importance_sampling"], outcome = _importance_row(c[s], w1[s], w2[s], events[s], n, alpha_slot)
            row["reported"] = "importance_sampling" if k[s] < RARE_EVENT_COUNT else "naive"
        out.append(SlotOutage(row, outcome))
    return out


def outage_method(settings: CheckSettings, trials: int, outage_max: float) -> OutageMethod:
    """How the outage requirement is decided: counting (exact Clopper–Pearson interval) unless
    fewer than RARE_EVENT_COUNT outages are expected at the bound, then importance sampling.

    Chosen from the settings and the requirement, never from the data, so the interval keeps its
    coverage."""
    if settings.importance_sampling and trials * outage_max < RARE_EVENT_COUNT:
        return OutageMethod.IMPORTANCE_SAMPLING
    return OutageMethod.COUNTING


def _decided_interval(method: OutageMethod, outage: SlotOutage) -> tuple[float, float, float]:
    """(estimate, lower, upper) of one slot's outage by ``method``."""
    row = outage.row
    if method is OutageMethod.COUNTING:
        return row["estimate"], row["lower"], row["upper"]
    if outage.importance is ImportanceOutcome.ESTIMATED:
        lower, upper = row["importance_sampling"]["interval"]
        return row["importance_sampling"]["estimate"], lower, upper
    # no outage possible (P_S = 0): none; none drawn: the counting interval still bounds it
    return 0.0, 0.0, 0.0 if outage.importance is ImportanceOutcome.NO_OUTAGE_POSSIBLE else row["upper"]


def outage_check(inputs: CheckInputs, look: Look, wm: WardenModel, worst: WardenWorstCase,
                 tallies: dict) -> CheckEntry:
    """The instantaneous warden's per-block covert outage P(DEP_block < 1 - ε) <= δ in every
    phase-1 slot at its worst position (the outage e^{-ε/λ} rises with λ, so the position
    maximizing λ is the worst for it too)."""
    S, n, delta = inputs.N1, look.trials.warden, inputs.outage_max
    method = outage_method(inputs.settings, n, delta)
    outage = outage_estimates(inputs, look, wm, worst, tallies)
    est, lo, hi = (np.array(v) for v in zip(*(_decided_interval(method, o) for o in outage)))
    # verdict() asks lower >= bound: negate to ask upper <= δ (PASS) and lower > δ (FAIL)
    verdicts = stats.verdict(-hi, -lo, -delta)
    slots = [{"slot": s + 1, "verdict": verdicts[s], "estimate": float(est[s]), "lower": float(lo[s]),
              "upper": float(hi[s]), "bound": float(delta), "margin": float(delta - est[s]),
              "method": method, "count": outage[s].row["count"], "trials": n,
              "closed_form": outage[s].row["closed_form"], "position": xy(worst.position[s])}
             for s in range(S)]
    verdict, w, margin = summarize(verdicts, -est, -hi, -lo, -delta)
    return CheckEntry("covert_outage.instantaneous", "covert_outage", verdict, w + 1, margin,
                      f"{_outage_message(inputs, verdict, slots, w)} [{METHOD_TEXT[method]}]",
                      {"warden": "instantaneous",
                       "bound": f"P(DEP_block < 1 - eps) <= outage_max = {delta:g} at the worst warden "
                                f"position of every phase-1 slot",
                       "method": method, "confidence": inputs.settings.confidence, "slots": slots})


def _outage_message(inputs: CheckInputs, verdict, slots, w) -> str:
    e, delta = slots[w], inputs.outage_max
    where = _where(e)
    if verdict == FAIL:
        n_fail = sum(1 for x in slots if x["verdict"] == FAIL)
        return (f"per-block covert outage above δ = {delta:g} in {n_fail} slot(s); worst {where}: "
                f"{e['estimate']:.4g} in [{e['lower']:.4g}, {e['upper']:.4g}] (closed form e^(-ε/λ) = "
                f"{e['closed_form']:.4g})")
    if verdict == INCONCLUSIVE:
        return (f"per-block covert outage straddles δ = {delta:g}; closest {where}: {e['estimate']:.4g} "
                f"in [{e['lower']:.4g}, {e['upper']:.4g}]")
    return (f"per-block covert outage <= δ = {delta:g} in all {len(slots)} slots at {inputs.settings.confidence:g} "
            f"confidence; largest upper bound {e['upper']:.4g} at {where}")
