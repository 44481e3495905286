"""``check_plan``: verify a plan's covertness and rate claims by simulation.

Pipeline: deterministic worst-case search over the error disks -> campaigns (simulated
physics) -> estimates with confidence intervals -> one verdict per check and per plan.

The empirical side never calls the planner's robust or bound functions (``robust_*``,
``covert_power_cap``, ``detection_error_probability``, ``phase*_rate_lower_bound``); the
*analytic* references reported next to the estimates (the paper's DEP* at the searched worst
position, the closed forms of docs/model.md §10) do, and are labelled as such.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from scipy.special import ndtri

from planner import model
from foundation.io import finite_or_none
from foundation.schemas import Schema
from planner.plan import check_integrity, plan_from_dict, plan_hash, software_versions
from foundation import stats
from linksim.montecarlo.kernels import (
    OutageImportanceCampaign, RelayRateCampaign, SecrecyRateCampaign, WardenCampaign,
)
from linksim.montecarlo.executor import run_campaigns, total_samples
from linksim.montecarlo.geometry import farthest_in_disk, maximize_over_disk, maximize_over_disks, nearest_in_disk
from linksim.montecarlo.physics import (
    Radio, link_capacity, phase1_instantaneous_rate, relay_ground_gain, relay_positions,
    secrecy_rate, source_warden_mean_gain,
)
from linksim.montecarlo.settings import DEFAULT_TRIALS, CheckSettings, SettingsError
from linksim.montecarlo.streams import STREAM_BLOCK, Tally
from linksim.montecarlo.wardens import (
    WardenModel, finite_sample_optimum, infinite_sample_threshold, instantaneous_mean_dep,
    instantaneous_outage, noise_uncertainty_optimum,
)
from foundation.verdicts import FAIL, INCONCLUSIVE, PASS, CheckEntry, check_dicts, combine

CHECK_FORMAT = "covert-relay-check"
CHECK_VERSION = "1.0"
CHECK_SCHEMA = Schema("linksim", "check")

#: Below this many naive outage events the importance-sampling estimate is the one reported.
RARE_EVENT_COUNT = 100

#: dep_claim: DEP* at the searched worst position below the claimed bound by more than this
#: proves the claim wrong; and what decided each slot.
ROBUST_TOL = 1e-12
#: ... and the exact DEP* decides a straddling slot only where the simulation could have told it
#: apart: its interval no wider than this fraction of the claimed miss budget 1 - dep_lower, i.e.
#: the simulated miss probability known to within about a factor of two (a budget of a few trials
#: gives [0, 1], which corroborates nothing).
DEP_RESOLUTION = 0.5
BY_SIMULATION, BY_SEARCH, UNDECIDED = "simulation", "worst-case search", "undecided"


def check_document_errors(doc) -> list[str]:
    """Schema violations of a check document, one line each (empty: valid)."""
    return CHECK_SCHEMA.violations(doc)


# ================================================================================ trial planning
@dataclass(frozen=True)
class TrialPlan:
    """Trials per slot of each kind of campaign, and how they were chosen."""

    warden: int
    rate_R1: int
    rate_R2: int
    rule: str

    def as_dict(self) -> dict:
        return {"warden": self.warden, "outage_is": self.warden, "rate_R1": self.rate_R1,
                "rate_R2": self.rate_R2, "rule": self.rule}

    def of_kind(self, kind: str) -> int:
        return {"warden": self.warden, "rate_R1": self.rate_R1, "rate_R2": self.rate_R2}[kind]


def look_schedule(trials: TrialPlan, sequential: bool) -> list[TrialPlan]:
    """The trial counts at which a check looks at its data.

    Fixed: one look at the planned counts. Sequential: looks at STREAM_BLOCK x 2^k trials
    (capped at the planned counts, which are the budget) so that each look extends the previous
    one by whole seeding blocks; the check stops at the first look where nothing is
    INCONCLUSIVE. The error of each check is split evenly over the looks (Bonferroni), so the
    verdicts hold at the stated confidence whenever the test stops.
    """
    if not sequential:
        return [trials]
    top = max(trials.warden, trials.rate_R1, trials.rate_R2)
    counts, n = [], STREAM_BLOCK
    while n < top:
        counts.append(n)
        n *= 2
    counts.append(top)
    return [TrialPlan(warden=min(n, trials.warden), rate_R1=min(n, trials.rate_R1),
                      rate_R2=min(n, trials.rate_R2), rule=f"{trials.rule}, sequential look {k + 1} of {len(counts)}")
            for k, n in enumerate(counts)]


def plan_trials(settings: CheckSettings, N1: int, N2: int) -> TrialPlan:
    """Fixed ``trials``, or the counts a ``halfwidth`` needs at the check's confidence.

    With a halfwidth h: each slot's P_FA and P_MD within ±h/2 (so DEP within ±h) by the
    Okamoto bound at the Bonferroni level (1 - confidence)/(2 N1); rates use the same count;
    R2 uses the zero-failure count that shows P(violation) <= h per slot at (1 - confidence)/N2.
    """
    delta = 1.0 - settings.confidence
    if settings.halfwidth is None:
        n = settings.trials or DEFAULT_TRIALS
        return TrialPlan(warden=n, rate_R1=n, rate_R2=n, rule="fixed")
    h = settings.halfwidth
    n_w = stats.okamoto_trials(h / 2.0, delta / (2.0 * N1))
    n_e = stats.zero_failure_trials(h, delta / N2)
    worst = max(n_w, n_e)
    if worst > settings.max_trials:
        raise SettingsError(f"setting 'halfwidth': ±{h:g} needs {worst:,} trials per slot, more than "
                            f"max_trials = {settings.max_trials:,}; widen the halfwidth or raise max_trials")
    return TrialPlan(warden=n_w, rate_R1=n_w, rate_R2=n_e, rule=f"halfwidth {h:g} (Okamoto / zero-failure)")


# ================================================================================ worst cases
@dataclass(frozen=True)
class WardenWorstCase:
    """Per phase-1 slot: the warden position in its disk and the relay position in its own disk
    jointly maximizing λ = P_S|h̄_SW|²/(P̂|h_RW|²) (minimizing DEP*), and the gains there."""

    position: np.ndarray  # (N1, 2) m, the warden
    relay: np.ndarray  # (N1, 2) m, the relay (the waypoint when r_R = 0)
    gain_RW: np.ndarray  # a
    mean_gain_SW: np.ndarray  # |h̄_SW|²
    lam: np.ndarray
    dep_star: np.ndarray  # the paper's DEP* at that position (analytic)
    evaluations: int


def jamming_relay(radio: Radio, q1: np.ndarray, warden_xy):
    """The relay position(s) in the disk of radius r_R around ``q1`` that jam a warden at
    ``warden_xy`` least: the disk point farthest from it (the LoS gain falls with distance)."""
    return farthest_in_disk(q1, radio.r_R, warden_xy)


def search_warden(radio: Radio, q1: np.ndarray, P_S: np.ndarray, settings: CheckSettings) -> WardenWorstCase:
    """Deterministic search of the warden's disk (interior grid, boundary, local refinement),
    jointly with the relay's: for each candidate warden point the relay stands where it jams
    that point least, so the maximum over the warden disk is the joint maximum over both."""

    def ratio(points):  # |h̄_SW|² / |h_RW|², independent of P_S so P_S = 0 slots stay defined
        mean_gain = source_warden_mean_gain(radio, points)
        relay = jamming_relay(radio, q1[:, None, :], points[None, :, :])
        gain = relay_ground_gain(radio, relay, points[None, :, :])
        return mean_gain[None, :] / gain

    opt = maximize_over_disk(ratio, radio.q_W, radio.r_W, settings.search_rings,
                             settings.search_angles, settings.search_boundary)
    relay = jamming_relay(radio, q1, opt.position)
    a = relay_ground_gain(radio, relay, opt.position)
    g = source_warden_mean_gain(radio, opt.position)
    return WardenWorstCase(position=opt.position, relay=relay, gain_RW=a, mean_gain_SW=g,
                           lam=model.detection_ratio(P_S, g, a, radio.P_J_max),
                           dep_star=model.detection_error_probability(P_S, g, a, radio.P_J_max),
                           evaluations=opt.evaluations)


def source_relay_worst(radio: Radio, q1: np.ndarray):
    """The relay position in each phase-1 slot's disk farthest from the source (weakest S->R link), m."""
    return farthest_in_disk(q1, radio.r_R, np.asarray(radio.q_S))


@dataclass(frozen=True)
class EavesdropperWorstCase:
    position: np.ndarray  # (N2, 2) m: the eavesdropper at the smallest secrecy rate found
    relay: np.ndarray  # (N2, 2) m: the relay there (the waypoint when r_R = 0)
    rate: np.ndarray  # (N2,) secrecy rate there, bit/s
    average_position: np.ndarray  # (2,) minimizer of the phase-2 average ((1-α)/N2)Σ[R2]^+
    average: float  # bit/s
    average_rates: np.ndarray  # (N2,) each slot's secrecy rate there, bit/s
    average_relay: np.ndarray  # (N2, 2) m: each slot's relay there
    evaluations: int


#: Relay candidates per slot on the arc of its disk between the point nearest the eavesdropper
#: and the point farthest from D (where the smallest secrecy rate for a given eavesdropper lies).
SECRECY_ARC_POINTS = 9


def eavesdropped_relay(radio: Radio, q2: np.ndarray, eavesdropper_xy):
    """The relay position(s) in the disk of radius r_R around ``q2`` nearest the eavesdropper at
    ``eavesdropper_xy`` (largest R->E gain)."""
    return nearest_in_disk(q2, radio.r_R, eavesdropper_xy)


def nearest_eavesdropper(radio: Radio, relay_xy):
    """The eavesdropper position(s) in its disk nearest the relay at ``relay_xy`` (largest R->E gain)."""
    return nearest_in_disk(np.asarray(radio.q_E), radio.r_E, relay_xy)


def secrecy_relay_candidates(radio: Radio, q2: np.ndarray, eavesdropper_xy) -> np.ndarray:
    """Relay positions (..., K, 2) to minimize the secrecy rate over, for an eavesdropper at
    ``eavesdropper_xy`` (q2 and it broadcast to (...)): the disk point nearest E, then K - 1
    points of the disk boundary on the shorter arc from the direction of E to the direction away
    from D (a relay both farther from D and nearer E has a smaller secrecy rate, so the minimum
    lies there; a heuristic search, every candidate a physical position). One candidate, the
    waypoint, when r_R = 0."""
    q2 = np.asarray(q2, dtype=float)
    nearest = eavesdropped_relay(radio, q2, eavesdropper_xy)
    if radio.r_R <= 0:
        return nearest[..., None, :]
    to_e = np.asarray(eavesdropper_xy, dtype=float) - q2
    away_d = q2 - np.asarray(radio.q_D)
    a0 = np.arctan2(to_e[..., 1], to_e[..., 0])
    turn = np.angle(np.exp(1j * (np.arctan2(away_d[..., 1], away_d[..., 0]) - a0)))  # in (-π, π]
    phi = a0[..., None] + turn[..., None] * np.linspace(0.0, 1.0, SECRECY_ARC_POINTS - 1)
    arc = q2[..., None, :] + radio.r_R * np.stack([np.cos(phi), np.sin(phi)], axis=-1)
    return np.concatenate([np.broadcast_to(nearest[..., None, :], arc.shape[:-2] + (1, 2)), arc], axis=-2)


def worst_secrecy_rate(radio: Radio, P_R, q2: np.ndarray, eavesdropper_xy):
    """(rates (...), relay positions (..., 2)): the smallest secrecy rate over the relay
    candidates of :func:`secrecy_relay_candidates` for an eavesdropper at ``eavesdropper_xy``."""
    relay = secrecy_relay_candidates(radio, q2, eavesdropper_xy)
    e = np.asarray(eavesdropper_xy, dtype=float)[..., None, :]
    rates = secrecy_rate(radio, np.asarray(P_R, dtype=float)[..., None], relay, e)
    k = np.argmin(rates, axis=-1)
    return (np.take_along_axis(rates, k[..., None], axis=-1)[..., 0],
            np.take_along_axis(relay, k[..., None, None], axis=-2)[..., 0, :])


def search_eavesdropper(radio: Radio, q2: np.ndarray, P_R: np.ndarray, alpha: float,
                        settings: CheckSettings) -> EavesdropperWorstCase:
    """Deterministic search of the eavesdropper's disk jointly with the relay's, per slot and for
    the phase-2 average (one eavesdropper position for the whole flight: E does not move; the
    relay's error is its own in every slot).

    Per slot: the eavesdropper disk searched for the largest R->E gain with the relay at its
    disk point nearest each candidate; with r_R > 0 also the relay's disk (as an offset from the
    waypoint) for the smallest secrecy rate, with E at its disk point nearest each candidate
    relay position (all slots at once, :func:`maximize_over_disks`); the smaller secrecy rate of
    the two is the worst case."""
    grid = (settings.search_rings, settings.search_angles, settings.search_boundary)

    def gain(points):
        relay = eavesdropped_relay(radio, q2[:, None, :], points[None, :, :])
        return relay_ground_gain(radio, relay, points[None, :, :])

    per_slot = maximize_over_disk(gain, radio.q_E, radio.r_E, *grid)
    position = per_slot.position
    relay = eavesdropped_relay(radio, q2, position)
    rate = secrecy_rate(radio, P_R, relay, position)
    evaluations = per_slot.evaluations
    if radio.r_R > 0:
        def neg_secrecy(relay_xy):  # E at its point nearest each relay position
            return -secrecy_rate(radio, P_R[:, None], relay_xy, nearest_eavesdropper(radio, relay_xy))

        joint = maximize_over_disks(neg_secrecy, q2, radio.r_R, *grid)
        evaluations += joint.evaluations
        r_j = joint.position
        e_j = nearest_eavesdropper(radio, r_j)
        rate_j = secrecy_rate(radio, P_R, r_j, e_j)
        better = rate_j < rate
        position = np.where(better[:, None], e_j, position)
        relay = np.where(better[:, None], r_j, relay)
        rate = np.where(better, rate_j, rate)

    def neg_average(points):  # the phase-2 term of R̄ for E at each point, each slot's relay at its worst
        rates, _ = worst_secrecy_rate(radio, P_R[:, None], q2[:, None, :], points[None, :, :])
        return -model.phase2_average_rate(alpha, rates.T)[None, :]

    avg = maximize_over_disk(neg_average, radio.q_E, radio.r_E, *grid)
    evaluations += avg.evaluations
    e_avg, average = avg.position[0], float(-avg.value[0])
    avg_rates, avg_relay = worst_secrecy_rate(radio, P_R, q2, np.broadcast_to(e_avg, q2.shape))
    if radio.r_R > 0:  # at that eavesdropper position, each slot's relay disk searched in full
        def neg_secrecy_at(relay_xy):
            return -secrecy_rate(radio, P_R[:, None], relay_xy, e_avg)

        refined = maximize_over_disks(neg_secrecy_at, q2, radio.r_R, *grid)
        evaluations += refined.evaluations
        r_ref = refined.position
        better = -refined.value < avg_rates
        avg_rates = np.where(better, -refined.value, avg_rates)
        avg_relay = np.where(better[:, None], r_ref, avg_relay)
        average = min(average, float(model.phase2_average_rate(alpha, avg_rates)))
    return EavesdropperWorstCase(
        position=position, relay=relay, rate=rate, average_position=e_avg, average=average,
        average_rates=avg_rates, average_relay=avg_relay, evaluations=evaluations)


#: How the worst cases place the relay in its disk (the document's worst_case/relay).
RELAY_SEARCH = ("jointly with each other disk: against the warden at its disk point farthest from each "
                "candidate warden position (exact: the jamming gain falls with distance); for the R->E gain at "
                "its point nearest each candidate eavesdropper position (exact); for the per-slot secrecy rate "
                "also the relay disk searched as an offset from the waypoint with E at its point nearest the "
                "relay; for the phase-2 average the smallest secrecy rate over the relay's point nearest E and "
                f"{SECRECY_ARC_POINTS - 1} points of its boundary arc from the direction of E to the direction "
                "away from D, then at the eavesdropper position found each slot's relay disk searched in full; for R1 at its point farthest from S; the waypoint itself when r_R = 0")


# ================================================================================ helpers
def _xy(p):
    return [float(p[0]), float(p[1])]


#: What a bound adds when the relay has a position error (r_R > 0).
_RELAY_DISK_CLAUSE = " and every relay position within r_R of its waypoint"


def _drawn_relay(witness):
    """The relay's (x, y) in a drawn minimum's witness (ground node, then relay), or None when
    the relay was not drawn (r_R = 0: it stood at its waypoint)."""
    return _xy(witness[2:4]) if len(witness) >= 4 and np.all(np.isfinite(witness[2:4])) else None


def _summarize(verdicts, estimate, lower, upper, bound):
    """(check verdict, index of the worst slot, its margin estimate - bound)."""
    verdicts = np.asarray(verdicts, dtype=object)
    estimate, lower, upper = (np.asarray(v, dtype=float) for v in (estimate, lower, upper))
    bound = np.broadcast_to(np.asarray(bound, dtype=float), estimate.shape)
    if np.any(verdicts == FAIL):
        idx = np.flatnonzero(verdicts == FAIL)
        worst = idx[np.argmin((upper - bound)[idx])]
    elif np.any(verdicts == INCONCLUSIVE):
        idx = np.flatnonzero(verdicts == INCONCLUSIVE)
        worst = idx[np.argmin((estimate - bound)[idx])]
    else:
        worst = int(np.argmin(lower - bound))
    return combine(verdicts), int(worst), float(estimate[worst] - bound[worst])


def _dep_interval(false_alarms, misses, trials, alpha):
    lo, hi = stats.sum_of_probabilities_interval(false_alarms, misses, trials, alpha)
    return (false_alarms + misses) / trials, lo, hi


# ================================================================================ the check
class _Context:
    """Everything derived from the plan that the checks share."""

    def __init__(self, plan_doc: dict, settings: CheckSettings, source: str, *, allow_edited: bool = False,
                 sign_key: bytes | None = None):
        self.doc = plan_doc
        self.plan = plan_from_dict(plan_doc, source, allow_edited=allow_edited, sign_key=sign_key)
        self.integrity = check_integrity(plan_doc, source, allow_edited=allow_edited, sign_key=sign_key)
        self.settings = settings
        sc = self.plan.scenario
        self.radio = Radio.of(self.plan)
        self.q1, self.q2 = relay_positions(self.plan)
        self.P_S = np.asarray(self.plan.design.P_S, dtype=float)
        self.P_R = np.asarray(self.plan.design.P_R, dtype=float)
        self.alpha = float(self.plan.design.alpha)
        self.N1, self.N2 = sc.N1, sc.N2
        claims = plan_doc["metrics"]["claims"]
        self.R1_claim = np.asarray(claims["R1_sec"], dtype=float)
        self.R2_claim = np.asarray(claims["R2_sec"], dtype=float)
        self.dep_claim = np.asarray(claims["dep_lower"], dtype=float)
        self.rate_avg_claim = float(plan_doc["metrics"]["rate_avg"])
        self.delta_check = 1.0 - settings.confidence  # error allowed to each check
        self.trials = plan_trials(settings, self.N1, self.N2)  # the budget; then the current look
        self.delta = self.delta_check  # error per look (split over the looks if sequential)
        self.eps = sc.eps
        # the per-block covert outage requirement δ of the instantaneous warden: the check's
        # own setting, else what the plan claims (outage criterion), else none
        self.outage_max = settings.outage_max if settings.outage_max is not None else (
            sc.outage_max if sc.covert_criterion == "outage" else None)
        self.semantics = "worst" if sc.jam_in_rate == "peak" else "joint"


def warden_models(settings: CheckSettings) -> list[WardenModel]:
    """The warden models a check simulates (finite: one per sample count)."""
    out = []
    for name in settings.wardens:
        if name == "finite":
            out.extend(WardenModel("finite", samples=n) for n in settings.finite_samples)
        elif name == "noise-uncertainty":
            out.append(WardenModel("noise-uncertainty", rho_dB=settings.rho_dB))
        else:
            out.append(WardenModel(name))
    return out


def _thresholds(ctx: _Context, wm: WardenModel, worst: WardenWorstCase):
    """The simulated warden's threshold per slot (W) and the model's exact DEP there."""
    r = ctx.radio
    a, b = worst.gain_RW, ctx.P_S * worst.mean_gain_SW
    if wm.name in ("paper", "instantaneous"):
        tau = infinite_sample_threshold(a, r.P_J_max, r.sigma2)
        exact = worst.dep_star if wm.name == "paper" else instantaneous_mean_dep(worst.lam)
        return tau, np.asarray(exact, dtype=float)
    opt = finite_sample_optimum if wm.name == "finite" else noise_uncertainty_optimum
    param = wm.samples if wm.name == "finite" else wm.rho_dB
    pairs = [opt(param, float(a[s]), float(b[s]), r.P_J_max, r.sigma2) for s in range(ctx.N1)]
    return np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])


@dataclass(frozen=True)
class CampaignSet:
    """The campaigns of one check, keyed like ("worst", model label), ("rate1",), ..."""

    campaigns: list
    index: dict
    kinds: list  # per campaign: which trial count of a TrialPlan it runs ("warden", "rate_R1", "rate_R2")
    exact: dict  # model label -> exact DEP of that model at the worst position, per slot
    relay_SR: np.ndarray  # (N1, 2) the relay at its disk point farthest from S, m
    gain_SR: np.ndarray
    tol2: np.ndarray
    tol_avg: float


def build_campaigns(ctx: "_Context", models: list[WardenModel], worst_w: WardenWorstCase) -> CampaignSet:
    """Every campaign a check runs: per warden model the worst-position campaign (plus the
    disk campaign for paper and instantaneous, and importance sampling of the outage), the
    relay-rate and the secrecy-rate campaigns."""
    r, settings = ctx.radio, ctx.settings
    exact, campaigns, index, kinds = {}, [], {}, []

    def add(key, campaign):
        index[key] = len(campaigns)
        campaigns.append(campaign)
        kinds.append({"rate1": "rate_R1", "rate2": "rate_R2"}.get(key[0], "warden"))

    n_w = ctx.trials.warden
    for wm in models:
        tau, exact[wm.label] = _thresholds(ctx, wm, worst_w)
        add(("worst", wm.label), WardenCampaign(model=wm, placement="worst", trials=n_w, relay=worst_w.relay,
                                                P_S=ctx.P_S, radio=r, position=worst_w.position,
                                                threshold=tau))
        if wm.name in ("paper", "instantaneous"):
            add(("disk", wm.label), WardenCampaign(model=wm, placement="disk", trials=n_w, relay=ctx.q1,
                                                   P_S=ctx.P_S, radio=r))
        if wm.name == "instantaneous" and settings.importance_sampling:
            add(("outage-is", wm.label), OutageImportanceCampaign(trials=n_w, relay=worst_w.relay, P_S=ctx.P_S,
                                                                  radio=r, position=worst_w.position))
    relay_SR = source_relay_worst(r, ctx.q1)
    gain_SR = relay_ground_gain(r, relay_SR, np.asarray(r.q_S))
    add(("rate1",), RelayRateCampaign(trials=ctx.trials.rate_R1, P_S=ctx.P_S, gain_SR=gain_SR,
                                      reference=ctx.R1_claim, average_weight=ctx.alpha / ctx.N1,
                                      claimed=ctx.semantics, radio=r))
    capacity_D = link_capacity(ctx.P_R, relay_ground_gain(r, ctx.q2, np.asarray(r.q_D)), r.sigma2, r.B)
    tol2 = settings.rate_rtol * np.maximum(np.maximum(np.abs(ctx.R2_claim), capacity_D), 1.0)
    tol_avg = settings.rate_rtol * max(abs(ctx.rate_avg_claim), 1.0)
    add(("rate2",), SecrecyRateCampaign(trials=ctx.trials.rate_R2, relay=ctx.q2, P_R=ctx.P_R,
                                        capacity_D=capacity_D, claim=ctx.R2_claim, tolerance=tol2,
                                        average_weight=(1.0 - ctx.alpha) / ctx.N2,
                                        average_claim=ctx.rate_avg_claim, average_tolerance=tol_avg,
                                        radio=r))
    return CampaignSet(campaigns=campaigns, index=index, kinds=kinds, exact=exact, relay_SR=relay_SR, gain_SR=gain_SR,
                       tol2=tol2, tol_avg=tol_avg)


def prepare(plan_doc: dict, settings: CheckSettings, source: str = "plan", **integrity):
    """The shared context, the warden models and both worst-case searches of a check
    (what :func:`check_plan` does before simulating; also used by the benchmark).
    ``integrity``: ``allow_edited`` and ``sign_key`` as :func:`planner.plan.check_integrity` takes them."""
    ctx = _Context(plan_doc, settings, source, **integrity)
    worst_w = search_warden(ctx.radio, ctx.q1, ctx.P_S, settings)
    worst_e = search_eavesdropper(ctx.radio, ctx.q2, ctx.P_R, ctx.alpha, settings)
    return ctx, worst_w, worst_e


def check_plan(plan_doc: dict, settings: CheckSettings | None = None, source: str = "plan", *,
               allow_edited: bool = False, sign_key: bytes | None = None) -> dict:
    """Verify a plan document by Monte Carlo; returns the ``covert-relay-check`` 1.0 document.

    Raises :class:`planner.plan.PlanError` for an invalid or edited plan (unless
    ``allow_edited``; the document's ``plan/integrity`` then says so) and
    :class:`linksim.montecarlo.settings.SettingsError` for impossible settings.
    """
    settings = settings or CheckSettings()
    ctx, worst_w, worst_e = prepare(plan_doc, settings, source, allow_edited=allow_edited, sign_key=sign_key)

    models = warden_models(settings)
    if not any(m.name == "paper" for m in models):
        models = [WardenModel("paper")] + models  # the dep_claim check needs the paper warden
    if ctx.outage_max is not None and not any(m.name == "instantaneous" for m in models):
        models = models + [WardenModel("instantaneous")]  # the outage requirement is about it
    cset = build_campaigns(ctx, models, worst_w)
    campaigns = cset.campaigns

    looks = look_schedule(ctx.trials, settings.sequential)
    ctx.delta = ctx.delta_check / len(looks)
    tallies = [Tally(c.rows) for c in campaigns]
    done = [0] * len(campaigns)
    for look in looks:
        stage = [replace(c, trials=look.of_kind(kind)) for c, kind in zip(campaigns, cset.kinds)]
        parts = run_campaigns(stage, settings.seed, settings.chunk_size, settings.workers,
                              settings.progress, first_trials=done)
        for i, part in enumerate(parts):
            tallies[i].merge(part)
        done = [c.trials for c in stage]
        ctx.trials = look
        checks = _checks(ctx, settings, models, worst_w, worst_e, cset, tallies)
        if all(c.verdict != INCONCLUSIVE for c in checks):
            break
    campaigns = stage

    n_statistical = sum(1 for c in checks if c.requirement != "rate_R2")
    doc = {
        "format": CHECK_FORMAT,
        "version": CHECK_VERSION,
        "plan": {"hash": plan_hash(plan_doc), "integrity": ctx.integrity, "source": source,
                 "scheme": ctx.plan.scheme,
                 "N1": ctx.N1, "N2": ctx.N2, "eps": ctx.eps, "r_R": ctx.radio.r_R,
                 "covert_criterion": ctx.plan.scenario.covert_criterion, "outage_max": ctx.outage_max,
                 "jam_in_rate": ctx.plan.scenario.jam_in_rate, "rate_avg": ctx.rate_avg_claim},
        "seed": settings.seed,
        "confidence": settings.confidence,
        "settings": settings.statistical(),
        "trials": ctx.trials.as_dict(),
        "samples": total_samples(campaigns),
        "wardens": [m.as_dict() for m in models if m.name != "paper" or "paper" in settings.wardens],
        "statistics": {
            "probabilities": "two-sided Clopper-Pearson; DEP = P_FA + P_MD with each at half the "
                             "slot's error (Bonferroni split)",
            "means": "two-sided empirical Bernstein (Maurer & Pontil 2009, Thm 4) on the rate's "
                     "known range [0, B log2(1 + P_S|h_SR|²/σ²)]",
            "rate_R2": "deterministic at every draw and at the searched worst position; "
                       "zero-failure upper bound on the violation probability",
            "per_check": "each check holds at the stated confidence jointly over its slots "
                         "(Bonferroni over slots)",
            "statistical_checks": n_statistical,
            "overall_confidence": max(0.0, 1.0 - n_statistical * ctx.delta_check),
            "sequential": {"looks": [lk.warden for lk in looks], "stopped_at": ctx.trials.warden,
                           "error_per_look": ctx.delta} if settings.sequential else None,
            "rare_events": "covert outage of the instantaneous warden also by importance sampling "
                           "(exponential tilt), reported with its relative error",
        },
        "software": software_versions(),
        "worst_case": _worst_case_section(ctx, worst_w, worst_e),
        "checks": check_dicts(checks),
        "overall": combine(c.verdict for c in checks),
    }
    # a violation is a bug here, never the user's input: refuse to hand out an invalid document
    CHECK_SCHEMA.validate(doc, "check document", RuntimeError)
    return doc


def _checks(ctx, settings, models, worst_w, worst_e, cset, tallies) -> list[CheckEntry]:
    """Every check's verdict from the tallies collected so far."""

    def tally(*key):
        return tallies[cset.index[key]]

    checks = []
    for wm in models:
        if wm.name == "paper" and "paper" not in settings.wardens:
            continue
        checks.append(_covertness_check(ctx, wm, worst_w, cset.exact[wm.label], tally, cset.index))
        if wm.name == "instantaneous" and ctx.outage_max is not None:
            checks.append(_outage_check(ctx, wm, worst_w, tally, cset.index))
    checks.append(_dep_claim_check(ctx, worst_w, tally("worst", "paper")))
    r1_check, phase1_avg = _rate_R1_check(ctx, cset.relay_SR, cset.gain_SR, tally("rate1"))
    checks.append(r1_check)
    checks.append(_rate_R2_check(ctx, worst_e, tally("rate2"), cset.tol2))
    checks.append(_rate_avg_check(ctx, worst_e, phase1_avg, tally("rate2"), cset.tol_avg))
    return checks


# ================================================================================ worst-case section
def _worst_case_section(ctx: _Context, w: WardenWorstCase, e: EavesdropperWorstCase) -> dict:
    bound = 1.0 - ctx.eps
    exact_cap = model.covert_power_cap(w.mean_gain_SW, w.gain_RW, ctx.eps, ctx.radio.P_J_max)
    warden_slots = [{
        "slot": s + 1, "position": _xy(w.position[s]), "relay_position": _xy(w.relay[s]), "lambda": float(w.lam[s]),
        "dep_star": float(w.dep_star[s]), "dep_claimed": float(ctx.dep_claim[s]),
        "exact_margin": float(w.dep_star[s] - bound), "robust_margin": float(ctx.dep_claim[s] - bound),
        "robust_slack": float(w.dep_star[s] - ctx.dep_claim[s]),
        "P_S": float(ctx.P_S[s]), "exact_cap": float(exact_cap[s]),
    } for s in range(ctx.N1)]
    eav_slots = [{
        "slot": ctx.N1 + s + 1, "position": _xy(e.position[s]), "relay_position": _xy(e.relay[s]),
        "rate_min": float(e.rate[s]),
        "claim": float(ctx.R2_claim[s]), "margin": float(e.rate[s] - ctx.R2_claim[s]),
    } for s in range(ctx.N2)]
    violated = [d["slot"] for d in warden_slots if d["exact_margin"] < 0]
    invalid = [d["slot"] for d in warden_slots if d["robust_slack"] < -ROBUST_TOL]
    return {
        "method": "polar grid of the disk interior, dense boundary ring, then bounded local "
                  "refinement (L-BFGS-B in polar coordinates, Brent along the boundary)",
        "relay": {"radius": ctx.radio.r_R, "method": RELAY_SEARCH},
        "warden": {"objective": "maximize λ = P_S|h̄_SW|²/(P̂|h_RW|²), i.e. minimize the paper's DEP*",
                   "covert_violations": violated, "robust_bound_invalid": invalid,
                   "evaluations": w.evaluations, "slots": warden_slots},
        "eavesdropper": {"objective": "maximize |h_RE|² per slot; minimize the phase-2 average",
                         "evaluations": e.evaluations, "slots": eav_slots,
                         "phase2_average": {"position": _xy(e.average_position), "value": e.average,
                                            "relay_positions": [_xy(p) for p in e.average_relay]}},
    }


# ================================================================================ covertness
def _covertness_check(ctx, wm: WardenModel, worst: WardenWorstCase, exact, tally, index) -> CheckEntry:
    S, n, bound = ctx.N1, ctx.trials.warden, 1.0 - ctx.eps
    alpha_slot = ctx.delta / S
    t = tally("worst", wm.label)
    fa, md = t.get_count("false_alarms"), t.get_count("misses")
    est, lo, hi = _dep_interval(fa, md, n, alpha_slot)
    verdicts = stats.verdict(lo, hi, bound)
    disk = tally("disk", wm.label) if ("disk", wm.label) in index else None
    outage = _outage_estimates(ctx, wm, worst, tally, index) if wm.name == "instantaneous" else None
    slots = []
    for s in range(S):
        entry = {
            "slot": s + 1, "verdict": verdicts[s], "estimate": float(est[s]), "lower": float(lo[s]),
            "upper": float(hi[s]), "bound": bound, "margin": float(est[s] - bound),
            "false_alarms": int(fa[s]), "misses": int(md[s]), "trials": n,
            "position": _xy(worst.position[s]), "reference": float(exact[s]),
        }
        if disk is not None:
            d_fa, d_md = disk.get_count("false_alarms"), disk.get_count("misses")
            d_est, d_lo, d_hi = _dep_interval(d_fa[s], d_md[s], n, alpha_slot)
            m = disk.minima["neg_lambda"]
            entry["disk"] = {"estimate": float(d_est), "lower": float(d_lo), "upper": float(d_hi),
                             "false_alarms": int(d_fa[s]), "misses": int(d_md[s]), "trials": n,
                             "worst_drawn": {"position": _xy(m["witness"][s]), "lambda": float(-m["value"][s]),
                                             "relay_position": _drawn_relay(m["witness"][s])}}
        if outage is not None:
            entry["outage"] = outage[s]
        slots.append(entry)
    verdict, worst_slot, margin = _summarize(verdicts, est, lo, hi, bound)
    reference_kind = {"paper": "the paper's DEP* at the worst position",
                      "instantaneous": "1 - λ(1 - e^{-1/λ}) (docs/model.md §10)",
                      "finite": f"exact {wm.samples}-sample error curve at its optimal threshold",
                      "noise-uncertainty": "exact noise-averaged error at the warden's optimal threshold"}[wm.name]
    msg = _covert_message(ctx, wm, verdict, slots, worst_slot, worst)
    if outage is not None:
        k = max(range(S), key=lambda i: outage[i]["estimate"])
        msg += (f"; per-block covert outage P(DEP < 1 - ε) up to {outage[k]['estimate']:.3g} "
                f"(slot {k + 1}; closed form e^(-ε/λ) = {outage[k]['closed_form']:.3g})")
    return CheckEntry(
        f"covertness.{wm.name}" + (f".n{wm.samples}" if wm.samples else ""), "covertness", verdict,
        worst_slot + 1, margin, msg,
        {"warden": wm.name, "warden_model": wm.as_dict(),
         "bound": f"DEP >= 1 - eps = {bound:g} at the worst warden position of every phase-1 slot"
                  + _RELAY_DISK_CLAUSE * (ctx.radio.r_R > 0),
         "confidence": ctx.settings.confidence, "reference": reference_kind, "slots": slots})


def _covert_message(ctx, wm, verdict, slots, worst_slot, worst: WardenWorstCase) -> str:
    e = slots[worst_slot]
    where = f"slot {e['slot']}, warden at ({e['position'][0]:.2f}, {e['position'][1]:.2f}) m"
    if ctx.radio.r_R > 0:
        relay = worst.relay[worst_slot]
        where += f" and relay at ({relay[0]:.2f}, {relay[1]:.2f}) m"
    if verdict == FAIL:
        n_fail = sum(1 for x in slots if x["verdict"] == FAIL)
        return (f"{wm.label}: DEP < 1 - ε in {n_fail} slot(s); worst {where}: DEP = {e['estimate']:.6f} "
                f"(interval [{e['lower']:.6f}, {e['upper']:.6f}]) < {e['bound']:g}")
    extra = ""
    drawn = [x for x in slots if "disk" in x and x["disk"]["worst_drawn"]["lambda"]
             > worst.lam[x["slot"] - 1] * (1 + 1e-9)]
    if drawn:
        extra = f"; WARNING: a drawn position beat the searched worst in slot(s) {[x['slot'] for x in drawn][:5]}"
    if verdict == INCONCLUSIVE:
        n_inc = sum(1 for x in slots if x["verdict"] == INCONCLUSIVE)
        need = stats.trials_to_decide(1.0 - e["estimate"], e["estimate"] - e["bound"], ctx.delta / ctx.N1)
        more = f"; about {need:.2g} trials per slot would decide it" if need else ""
        return (f"{wm.label}: {n_inc} slot(s) straddle 1 - ε; closest {where}: DEP = {e['estimate']:.6f} "
                f"in [{e['lower']:.6f}, {e['upper']:.6f}]{more}{extra}")
    return (f"{wm.label}: DEP >= {e['bound']:g} in all {len(slots)} slots at {ctx.settings.confidence:g} "
            f"confidence; smallest lower bound {e['lower']:.6f} at {where}{extra}")


def _outage_estimates(ctx, wm, worst: WardenWorstCase, tally, index) -> list[dict]:
    """Per-block covert outage P(DEP_block < 1 - ε) of the instantaneous warden, per slot."""
    S, n = ctx.N1, ctx.trials.warden
    alpha_slot = ctx.delta / S
    t = tally("worst", wm.label)
    k = t.get_count("outages")
    lo, hi = stats.clopper_pearson(k, n, alpha_slot)
    closed = instantaneous_outage(worst.lam, ctx.eps)
    block_mean = t.total("block_dep") / n
    disk = tally("disk", wm.label)
    kd = disk.get_count("outages")
    lo_d, hi_d = stats.clopper_pearson(kd, n, alpha_slot)
    is_est = None
    if ("outage-is", wm.label) in index:
        ti = tally("outage-is", wm.label)
        camp_c = OutageImportanceCampaign(trials=n, relay=worst.relay, P_S=ctx.P_S, radio=ctx.radio,
                                          position=worst.position).log_scale()
        w1, w2 = ti.total("weight") / n, ti.total("weight_sq") / n
        is_est = (camp_c, w1, w2, ti.get_count("events"))
    out = []
    z = float(-ndtri(alpha_slot / 2))
    for s in range(S):
        entry = {"count": int(k[s]), "trials": n, "estimate": float(k[s] / n), "lower": float(lo[s]),
                 "upper": float(hi[s]), "closed_form": float(closed[s]),
                 "block_dep_mean": float(block_mean[s]),
                 "disk": {"count": int(kd[s]), "estimate": float(kd[s] / n), "lower": float(lo_d[s]),
                          "upper": float(hi_d[s]), "block_dep_mean": float(disk.total("block_dep")[s] / n)}}
        if is_est is not None:
            c, w1, w2, ev = is_est[0][s], is_est[1][s], is_est[2][s], is_est[3][s]
            if not np.isfinite(c) or w1 == 0:
                entry["importance_sampling"] = {"estimate": 0.0, "log10_estimate": None, "relative_error": None,
                                                "events": int(ev), "trials": n,
                                                "note": "no outage possible (no source power at W)" if not np.isfinite(c)
                                                else "no outage event drawn"}
            else:
                rel = math.sqrt(max(w2 - w1 * w1, 0.0) / n) / w1
                log10 = -c / math.log(10.0) + math.log10(w1)
                # the scaled weights lie in [0, e^{θc}/θ] (largest at the outage edge X = c), so the
                # empirical-Bernstein interval of their mean is exact, not a normal approximation
                theta = min(1.0, 1.0 / c)
                hw = float(stats.empirical_bernstein_halfwidth(
                    max(w2 - w1 * w1, 0.0) * n / max(n - 1, 1), n, math.exp(theta * c) / theta, alpha_slot)) \
                    if n > 1 else math.inf
                scale = math.exp(-c)
                entry["importance_sampling"] = {
                    "estimate": finite_or_none(10.0 ** log10) if log10 > -300 else 0.0, "log10_estimate": log10,
                    "relative_error": rel, "events": int(ev), "trials": n,
                    "interval_approx": [max(0.0, 10.0 ** log10 * (1 - z * rel)), 10.0 ** log10 * (1 + z * rel)],
                    "interval": [scale * max(w1 - hw, 0.0), min(1.0, scale * (w1 + hw))],
                }
            entry["reported"] = "importance_sampling" if k[s] < RARE_EVENT_COUNT else "naive"
        out.append(entry)
    return out


# ================================================================================ covert outage
def outage_method(settings: CheckSettings, trials: int, outage_max: float) -> str:
    """How the outage requirement is decided: counting (exact Clopper–Pearson interval) unless
    fewer than RARE_EVENT_COUNT outages are expected at the bound, then importance sampling.

    Chosen from the settings and the requirement, never from the data, so the interval keeps its
    coverage."""
    if settings.importance_sampling and trials * outage_max < RARE_EVENT_COUNT:
        return "importance_sampling"
    return "counting"


def _outage_check(ctx, wm, worst: WardenWorstCase, tally, index) -> CheckEntry:
    """The instantaneous warden's per-block covert outage P(DEP_block < 1 - ε) <= δ in every
    phase-1 slot at its worst position (the outage e^{-ε/λ} rises with λ, so the position
    maximizing λ is the worst for it too)."""
    S, n, delta = ctx.N1, ctx.trials.warden, ctx.outage_max
    method = outage_method(ctx.settings, n, delta)
    outage = _outage_estimates(ctx, wm, worst, tally, index)
    est, lo, hi = (np.empty(S) for _ in range(3))
    for s, entry in enumerate(outage):
        if method == "importance_sampling" and "interval" in entry.get("importance_sampling", {}):
            est[s] = entry["importance_sampling"]["estimate"]
            lo[s], hi[s] = entry["importance_sampling"]["interval"]
        elif method == "importance_sampling":  # no outage possible (P_S = 0), or none drawn:
            est[s] = lo[s] = 0.0                # then the counting interval still bounds it
            impossible = entry["importance_sampling"].get("note", "").startswith("no outage possible")
            hi[s] = 0.0 if impossible else entry["upper"]
        else:
            est[s], lo[s], hi[s] = entry["estimate"], entry["lower"], entry["upper"]
    # verdict() asks lower >= bound: negate to ask upper <= δ (PASS) and lower > δ (FAIL)
    verdicts = stats.verdict(-hi, -lo, -delta)
    slots = [{"slot": s + 1, "verdict": verdicts[s], "estimate": float(est[s]), "lower": float(lo[s]),
              "upper": float(hi[s]), "bound": float(delta), "margin": float(delta - est[s]),
              "method": method, "count": outage[s]["count"], "trials": n,
              "closed_form": outage[s]["closed_form"], "position": _xy(worst.position[s])}
             for s in range(S)]
    verdict, w, margin = _summarize(verdicts, -est, -hi, -lo, -delta)
    e = slots[w]
    how = {"counting": "Clopper-Pearson on the outage count",
           "importance_sampling": "importance sampling, empirical-Bernstein interval"}[method]
    where = f"slot {e['slot']}, warden at ({e['position'][0]:.2f}, {e['position'][1]:.2f}) m"
    if verdict == FAIL:
        n_fail = sum(1 for x in slots if x["verdict"] == FAIL)
        msg = (f"per-block covert outage above δ = {delta:g} in {n_fail} slot(s); worst {where}: "
               f"{e['estimate']:.4g} in [{e['lower']:.4g}, {e['upper']:.4g}] (closed form e^(-ε/λ) = "
               f"{e['closed_form']:.4g})")
    elif verdict == INCONCLUSIVE:
        msg = (f"per-block covert outage straddles δ = {delta:g}; closest {where}: {e['estimate']:.4g} "
               f"in [{e['lower']:.4g}, {e['upper']:.4g}]")
    else:
        msg = (f"per-block covert outage <= δ = {delta:g} in all {S} slots at {ctx.settings.confidence:g} "
               f"confidence; largest upper bound {e['upper']:.4g} at {where}")
    return CheckEntry("covert_outage.instantaneous", "covert_outage", verdict, w + 1, margin, f"{msg} [{how}]",
                      {"warden": "instantaneous",
                       "bound": f"P(DEP_block < 1 - eps) <= outage_max = {delta:g} at the worst warden "
                                f"position of every phase-1 slot",
                       "method": method, "confidence": ctx.settings.confidence, "slots": slots})


# ================================================================================ DEP claim
def dep_claim_verdicts(lower, upper, bound, dep_star):
    """Per-slot (verdict, decided_by) of the claim DEP >= ``bound`` at the worst warden position.

    The claim has two parts: the DEP formula at that position, tested by the simulation's
    interval [lower, upper], and the position itself, found deterministically by the worst-case
    search together with its exact DEP*. The interval alone decides when it clears the bound
    (PASS) or lies below it (FAIL). When it straddles the bound: DEP* < bound - ROBUST_TOL
    proves the claim wrong (FAIL); else if DEP* <= upper and the interval resolves the claim
    (width <= DEP_RESOLUTION (1 - bound)) the simulation agrees with the exact worst case, which
    decides (PASS); else the simulation contradicts the model's DEP* or is too coarse to say
    (INCONCLUSIVE, ``UNDECIDED``)."""
    lower, upper, bound, dep_star = np.broadcast_arrays(
        *(np.asarray(v, dtype=float) for v in (lower, upper, bound, dep_star)))
    verdicts = stats.verdict(lower, upper, bound)
    decided_by = np.full(verdicts.shape, BY_SIMULATION, dtype=object)
    straddle = verdicts == INCONCLUSIVE
    disproved = straddle & (dep_star < bound - ROBUST_TOL)
    resolved = upper - lower <= DEP_RESOLUTION * (1.0 - bound)
    agrees = straddle & ~disproved & (dep_star <= upper) & resolved
    verdicts[disproved], verdicts[agrees] = FAIL, PASS
    decided_by[disproved | agrees] = BY_SEARCH
    decided_by[straddle & ~disproved & ~agrees] = UNDECIDED
    return verdicts, decided_by


def _dep_claim_check(ctx, worst: WardenWorstCase, t) -> CheckEntry:
    S, n = ctx.N1, ctx.trials.warden
    fa, md = t.get_count("false_alarms"), t.get_count("misses")
    est, lo, hi = _dep_interval(fa, md, n, ctx.delta / S)
    bound, dep_star = ctx.dep_claim, worst.dep_star
    verdicts, decided_by = dep_claim_verdicts(lo, hi, bound, dep_star)
    exact = decided_by == BY_SEARCH  # decided by the exact DEP*: that is the slot's value
    value, v_lo, v_hi = (np.where(exact, dep_star, x) for x in (est, lo, hi))
    slots = [{"slot": s + 1, "verdict": verdicts[s], "decided_by": decided_by[s], "estimate": float(est[s]),
              "lower": float(lo[s]), "upper": float(hi[s]), "bound": float(bound[s]),
              "margin": float(value[s] - bound[s]), "position": _xy(worst.position[s]),
              "dep_star": float(dep_star[s]), "robust_slack": float(dep_star[s] - bound[s])} for s in range(S)]
    verdict, w, margin = _summarize(verdicts, value, v_lo, v_hi, bound)
    return CheckEntry("dep_claim", "dep_claim", verdict, w + 1, margin, _dep_claim_message(verdict, slots, w),
                      {"warden": "paper", "bound": "claims.dep_lower per phase-1 slot",
                       "decision": "the simulated DEP interval at the searched worst position decides when it "
                                   "clears or misses dep_lower; where it straddles dep_lower the exact DEP* "
                                   "there decides, provided the interval does not lie below DEP*",
                       "confidence": ctx.settings.confidence, "slots": slots})


def _dep_claim_message(verdict, slots, w) -> str:
    e = slots[w]
    count = {by: sum(1 for x in slots if x["decided_by"] == by) for by in (BY_SIMULATION, UNDECIDED)}
    invalid = [x["slot"] for x in slots if x["robust_slack"] < -ROBUST_TOL]
    analytic = (f"; the worst-case search proves the claim wrong at slot(s) {invalid[:5]} "
                f"(DEP* = {slots[invalid[0] - 1]['dep_star']:.6f} < claimed {slots[invalid[0] - 1]['bound']:.6f})"
                if invalid else "; the worst-case search confirms dep_lower <= DEP* in every slot")
    by_search = [x["verdict"] for x in slots if x["decided_by"] == BY_SEARCH]
    exact = "".join(f"; {k} slot(s) {what} by the exact worst case ({why})" for k, what, why in (
        (by_search.count(PASS), "decided", "simulation interval contains DEP*"),
        (by_search.count(FAIL), "proved wrong", "DEP* < dep_lower inside the simulation interval")) if k)
    interval = f"DEP in [{e['lower']:.6f}, {e['upper']:.6f}]"
    if verdict == FAIL and e["decided_by"] == BY_SEARCH:
        head = (f"claimed dep_lower above the exact worst case at slot {e['slot']}: DEP* = {e['dep_star']:.6f} "
                f"< {e['bound']:.6f} ({interval} straddles it)")
    elif verdict == FAIL:
        head = (f"simulated paper-warden DEP below the claimed dep_lower at slot {e['slot']}: "
                f"{e['upper']:.6f} < {e['bound']:.6f}")
    elif verdict == INCONCLUSIVE and e["upper"] < e["dep_star"]:
        head = (f"{count[UNDECIDED]} slot(s) undecided: the simulation contradicts the model's DEP* at the worst "
                f"position; closest slot {e['slot']}: {interval} straddles dep_lower = {e['bound']:.6f} and lies "
                f"below DEP* = {e['dep_star']:.6f}")
    elif verdict == INCONCLUSIVE:
        head = (f"{count[UNDECIDED]} slot(s) undecided: the simulated interval is too wide to corroborate the exact "
                f"worst case (wider than {DEP_RESOLUTION:g} x (1 - dep_lower)); closest slot {e['slot']}: {interval} "
                f"straddles dep_lower = {e['bound']:.6f}")
    else:
        head = (f"DEP >= dep_lower in all {len(slots)} slots, {count[BY_SIMULATION]} decided by the simulation "
                f"alone; closest slot {e['slot']}: {interval}, DEP* = {e['dep_star']:.6f} >= {e['bound']:.6f}")
    return head + exact + analytic


# ================================================================================ rates
def _rate_R1_check(ctx, relay_SR, gain_SR, t):
    S, n, r = ctx.N1, ctx.trials.rate_R1, ctx.radio
    alpha_slot = ctx.delta / S
    rate_max = phase1_instantaneous_rate(ctx.P_S, gain_SR, 0.0, 0.0, r.sigma2, r.B)
    est = {}
    for label in ("worst", "joint"):
        d, d2 = t.total(f"{label}_sum")[:S] / n, t.total(f"{label}_sq")[:S] / n
        mean = ctx.R1_claim + d
        if n > 1:
            var = np.maximum(d2 - d * d, 0.0) * n / (n - 1)
            hw = stats.empirical_bernstein_halfwidth(var, n, rate_max, alpha_slot)
        else:  # one trial says nothing beyond the rate's range
            hw = np.full(S, np.inf)
        # the mean lies in the rate's range [0, R_max] whatever the samples
        est[label] = (mean, np.maximum(mean - hw, 0.0), np.minimum(mean + hw, rate_max))
    mean, lo, hi = est[ctx.semantics]
    bound = ctx.R1_claim
    verdicts = stats.verdict(lo, hi, bound)
    other = "joint" if ctx.semantics == "worst" else "worst"
    semantics_text = {"worst": "E over h_RR at the worst jamming draw P_J = P̂ (jam_in_rate = peak: the "
                               "bound must hold for every draw of P_J)",
                      "joint": "E over h_RR and P_J ~ U[0, P̂] (jam_in_rate = mean)"}
    slots = [{"slot": s + 1, "verdict": verdicts[s], "estimate": float(mean[s]), "lower": float(lo[s]),
              "upper": float(hi[s]), "bound": float(bound[s]), "margin": float(mean[s] - bound[s]),
              "range": float(rate_max[s]), "relay_position": _xy(relay_SR[s]),
              other: {"estimate": float(est[other][0][s]), "lower": float(est[other][1][s]),
                      "upper": float(est[other][2][s])}} for s in range(S)]
    verdict, w, margin = _summarize(verdicts, mean, lo, hi, bound)
    e = slots[w]
    msg = {FAIL: f"ergodic R1 below the claim at slot {e['slot']}: {e['estimate']:.1f} bit/s "
                 f"(upper {e['upper']:.1f}) < claimed {e['bound']:.1f}",
           INCONCLUSIVE: f"slot {e['slot']}: ergodic R1 {e['estimate']:.1f} bit/s in [{e['lower']:.1f}, "
                         f"{e['upper']:.1f}] straddles the claim {e['bound']:.1f}",
           PASS: f"ergodic R1 >= claim in all {S} slots; smallest margin {e['margin']:.1f} bit/s "
                 f"(lower bound {e['lower'] - e['bound']:+.1f}) at slot {e['slot']}"}[verdict]
    # the per-trial phase-1 average (α/N1)Σ R for the rate_avg check (its own interval, full δ)
    d, d2 = t.total("average_sum")[S] / n, t.total("average_sq")[S] / n
    avg_range = float(model.phase1_average_rate(ctx.alpha, rate_max))
    avg_mean = float(model.phase1_average_rate(ctx.alpha, ctx.R1_claim)) + d
    if n > 1:
        var = max(d2 - d * d, 0.0) * n / (n - 1)
        hw = float(stats.empirical_bernstein_halfwidth(var, n, avg_range, ctx.delta))
    else:
        hw = math.inf
    check = CheckEntry("rate_R1", "rate_R1", verdict, w + 1, margin, f"{msg} [{semantics_text[ctx.semantics]}]",
                       {"bound": "claims.R1_sec per phase-1 slot" + _RELAY_DISK_CLAUSE * (ctx.radio.r_R > 0),
                        "semantics": semantics_text[ctx.semantics],
                        "confidence": ctx.settings.confidence, "slots": slots})
    return check, (avg_mean, max(avg_mean - hw, 0.0), min(avg_mean + hw, avg_range))


def _rate_R2_check(ctx, worst: EavesdropperWorstCase, t, tol):
    S, n = ctx.N2, ctx.trials.rate_R2
    alpha_slot = ctx.delta / S
    viol = t.get_count("violations")[:S]
    m = t.minima["margin"]
    _, viol_hi = stats.clopper_pearson(viol, n, 2 * alpha_slot)  # one-sided upper at alpha_slot
    search_margin = worst.rate - ctx.R2_claim
    slots, verdicts, margins = [], [], []
    for s in range(S):
        bad = viol[s] > 0 or search_margin[s] < -tol[s]
        verdicts.append(FAIL if bad else PASS)
        margin = min(float(m["value"][s]), float(search_margin[s]))
        margins.append(margin)
        upper = stats.zero_failure_upper(n, alpha_slot) if viol[s] == 0 else float(viol_hi[s])
        slots.append({"slot": ctx.N1 + s + 1, "verdict": verdicts[-1], "claim": float(ctx.R2_claim[s]),
                      "violations": int(viol[s]), "trials": n, "margin": margin,
                      "min_drawn_margin": float(m["value"][s]), "min_drawn_position": _xy(m["witness"][s]),
                      "min_drawn_relay_position": _drawn_relay(m["witness"][s]),
                      "search_relay_position": _xy(worst.relay[s]),
                      "search_rate": float(worst.rate[s]), "search_margin": float(search_margin[s]),
                      "search_position": _xy(worst.position[s]),
                      "violation_probability_upper": float(upper), "tolerance": float(tol[s])})
    margins = np.array(margins)
    verdict = combine(verdicts)
    fails = [i for i in range(S) if verdicts[i] == FAIL]
    w = min(fails, key=lambda i: margins[i]) if fails else int(np.argmin(margins))
    e = slots[w]
    if verdict == FAIL:
        drawn = e["min_drawn_margin"] <= e["search_margin"]
        witness = e["min_drawn_position"] if drawn else e["search_position"]
        relay = e["min_drawn_relay_position"] if drawn else e["search_relay_position"]
        at_relay = f" and the relay at ({relay[0]:.2f}, {relay[1]:.2f}) m" if ctx.radio.r_R > 0 else ""
        msg = (f"secrecy rate below the claim in {len(fails)} slot(s); worst slot {e['slot']}: "
               f"{e['margin']:.1f} bit/s below R2_sec = {e['claim']:.1f} with the eavesdropper at "
               f"({witness[0]:.2f}, {witness[1]:.2f}) m{at_relay}; {e['violations']} of {n} drawn positions violate")
    else:
        rounding = f", float rounding within the {e['tolerance']:.2g} bit/s tolerance" if e["margin"] < 0 else ""
        msg = (f"R2 >= claim at all {n} drawn positions and at the searched worst position in all {S} "
               f"slots (smallest margin {e['margin']:.3g} bit/s at slot {e['slot']}{rounding}); violation "
               f"probability <= {e['violation_probability_upper']:.2g} per slot")
    return CheckEntry("rate_R2", "rate_R2", verdict, e["slot"], float(margins[w]), msg,
                      {"bound": "claims.R2_sec per phase-2 slot, at every eavesdropper position in its disk"
                                + _RELAY_DISK_CLAUSE * (ctx.radio.r_R > 0),
                       "confidence": ctx.settings.confidence, "slots": slots})


def _rate_avg_check(ctx, worst: EavesdropperWorstCase, phase1, t, tol):
    S, n = ctx.N2, ctx.trials.rate_R2
    claim = ctx.rate_avg_claim
    p1_mean, p1_lo, p1_hi = phase1
    m = t.minima["margin"]
    drawn_min = claim + float(m["value"][S])
    p2 = min(drawn_min, worst.average)
    p2_position = _xy(m["witness"][S]) if drawn_min <= worst.average else _xy(worst.average_position)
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
        {"bound": "metrics.rate_avg", "confidence": ctx.settings.confidence, "claim": claim,
         "estimate": estimate, "lower": lower, "upper": upper,
         "phase1": {"estimate": p1_mean, "lower": p1_lo, "upper": p1_hi, "verdict": v1},
         "phase2": {"worst": p2, "position": p2_position, "worst_drawn": drawn_min,
                    "search": worst.average, "search_position": _xy(worst.average_position),
                    "violations": int(t.get_count("violations")[S]), "trials": n, "verdict": v2}})
