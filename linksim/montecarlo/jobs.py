"""The simulation jobs of a check: building them from the plan and its worst cases, and
running them look by look.

Each job (:mod:`linksim.montecarlo.kernels`) simulates one kind of trial in every slot of a
phase; it is keyed like ("worst", warden label), ("disk", label), ("outage-is", label),
("rate1",) or ("rate2",), and the requirement checks read its tally by that key.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Iterator

import numpy as np

from linksim.montecarlo.check_settings import CheckSettings
from linksim.montecarlo.inputs import CheckInputs, check_inputs
from linksim.montecarlo.kernels import OutageImportanceJob, RelayRateJob, SecrecyRateJob, WardenJob, outage_log_scale
from linksim.montecarlo.physics import link_capacity, phase1_instantaneous_rate, relay_ground_gain
from linksim.montecarlo.streams import Tally
from linksim.montecarlo.trial_workers import run_jobs
from linksim.montecarlo.trials import TrialPlan, plan_trials
from linksim.montecarlo.wardens import (
    WardenModel, finite_sample_optimum, infinite_sample_threshold, instantaneous_mean_dep, noise_uncertainty_optimum,
)
from linksim.montecarlo.worst_case import (
    EavesdropperWorstCase, WardenWorstCase, search_eavesdropper, search_warden, source_relay_worst,
)


def simulated_models(settings: CheckSettings, outage_max: float | None) -> list[WardenModel]:
    """The warden models a check simulates (finite: one per sample count): the settings' ones and
    those the checks need besides, the paper warden first (the dep_claim check) and, with an
    outage requirement, the instantaneous warden last."""
    names = list(settings.wardens)
    if "paper" not in names:
        names.insert(0, "paper")
    if outage_max is not None and "instantaneous" not in names:
        names.append("instantaneous")
    models = []
    for name in names:
        if name == "finite":
            models.extend(WardenModel("finite", samples=n) for n in settings.finite_samples)
        elif name == "noise-uncertainty":
            models.append(WardenModel("noise-uncertainty", rho_dB=settings.rho_dB))
        else:
            models.append(WardenModel(name))
    return models


def warden_thresholds(inputs: CheckInputs, wm: WardenModel, worst: WardenWorstCase):
    """The simulated warden's threshold per slot (W) and the model's exact DEP there."""
    r = inputs.radio
    a, b = worst.gain_RW, inputs.P_S * worst.mean_gain_SW
    if wm.name in ("paper", "instantaneous"):
        tau = infinite_sample_threshold(a, r.P_J_max, r.sigma2)
        exact = worst.dep_star if wm.name == "paper" else instantaneous_mean_dep(worst.lam)
        return tau, np.asarray(exact, dtype=float)
    opt = finite_sample_optimum if wm.name == "finite" else noise_uncertainty_optimum
    param = wm.samples if wm.name == "finite" else wm.rho_dB
    pairs = [opt(param, float(a[s]), float(b[s]), r.P_J_max, r.sigma2) for s in range(inputs.N1)]
    return np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])


@dataclass(frozen=True)
class SimulationJobs:
    """The simulation jobs of one check, in the order they run, and what the checks need of them."""

    jobs: tuple
    keys: tuple  # per job: its key, ("worst", model label), ("rate1",), ...
    kinds: tuple  # per job: the TrialPlan field of its trial count ("warden", "rate_R1", "rate_R2")
    exact: dict  # model label -> exact DEP of that model at the worst position, per slot
    relay_SR: np.ndarray  # (N1, 2) the relay at its disk point farthest from S, m
    rate_max_R1: np.ndarray  # (N1,) the relay's phase-1 rate there without jamming or self-interference, bit/s
    tol2: np.ndarray  # (N2,) tolerance of the R2 comparisons, bit/s
    tol_avg: float  # tolerance of the R̄ comparison, bit/s

    def at(self, look: TrialPlan) -> list:
        """The jobs with the trial counts of ``look``."""
        return [replace(job, trials=getattr(look, kind)) for job, kind in zip(self.jobs, self.kinds)]


def _warden_jobs(inputs: CheckInputs, wm: WardenModel, worst: WardenWorstCase, tau, n_w: int) -> dict:
    """Per warden model: the worst-position job, the disk job for paper and instantaneous, and
    the importance sampling of the instantaneous warden's outage."""
    r, jobs = inputs.radio, {}
    jobs[("worst", wm.label)] = WardenJob(model=wm, placement="worst", trials=n_w, relay=worst.relay,
                                          P_S=inputs.P_S, radio=r, position=worst.position, threshold=tau)
    if wm.name in ("paper", "instantaneous"):
        jobs[("disk", wm.label)] = WardenJob(model=wm, placement="disk", trials=n_w, relay=inputs.q1,
                                             P_S=inputs.P_S, radio=r)
    if wm.name == "instantaneous" and inputs.settings.importance_sampling:
        jobs[("outage-is", wm.label)] = OutageImportanceJob(trials=n_w, relay=worst.relay, P_S=inputs.P_S,
                                                            radio=r, position=worst.position,
                                                            log_scale=outage_log_scale(worst.lam, inputs.eps))
    return jobs


def build_jobs(inputs: CheckInputs, models: list[WardenModel], worst_w: WardenWorstCase,
               trials: TrialPlan) -> SimulationJobs:
    """Every simulation job a check runs: the warden jobs of each model, the relay-rate and the
    secrecy-rate jobs, at the trial counts of ``trials``."""
    r, rtol = inputs.radio, inputs.settings.rate_rtol
    exact, jobs = {}, {}
    for wm in models:
        tau, exact[wm.label] = warden_thresholds(inputs, wm, worst_w)
        jobs.update(_warden_jobs(inputs, wm, worst_w, tau, trials.warden))
    relay_SR = source_relay_worst(r, inputs.q1)
    gain_SR = relay_ground_gain(r, relay_SR, np.asarray(r.q_S))
    jobs[("rate1",)] = RelayRateJob(trials=trials.rate_R1, P_S=inputs.P_S, gain_SR=gain_SR,
                                    reference=inputs.R1_claim, average_weight=inputs.alpha / inputs.N1,
                                    claimed=inputs.semantics, radio=r)
    capacity_D = link_capacity(inputs.P_R, relay_ground_gain(r, inputs.q2, np.asarray(r.q_D)), r.sigma2, r.B)
    tol2 = rtol * np.maximum(np.maximum(np.abs(inputs.R2_claim), capacity_D), 1.0)
    tol_avg = rtol * max(abs(inputs.rate_avg_claim), 1.0)
    jobs[("rate2",)] = SecrecyRateJob(trials=trials.rate_R2, relay=inputs.q2, P_R=inputs.P_R,
                                      capacity_D=capacity_D, claim=inputs.R2_claim, tolerance=tol2,
                                      average_weight=(1.0 - inputs.alpha) / inputs.N2,
                                      average_claim=inputs.rate_avg_claim, average_tolerance=tol_avg, radio=r)
    kinds = tuple({"rate1": "rate_R1", "rate2": "rate_R2"}.get(key[0], "warden") for key in jobs)
    return SimulationJobs(jobs=tuple(jobs.values()), keys=tuple(jobs), kinds=kinds, exact=exact, relay_SR=relay_SR,
                          rate_max_R1=phase1_instantaneous_rate(inputs.P_S, gain_SR, 0.0, 0.0, r.sigma2, r.B),
                          tol2=tol2, tol_avg=tol_avg)


def simulate_looks(jobs: SimulationJobs, looks: list[TrialPlan],
                   settings: CheckSettings) -> Iterator[tuple[TrialPlan, list, dict]]:
    """Simulate the jobs look by look; yields (look, the jobs at its trial counts, their tallies
    so far keyed like the jobs). Each look only simulates the seeding blocks the previous one
    did not (:func:`linksim.montecarlo.trial_workers.run_jobs`), so a caller that stops at a
    look has spent exactly its trials."""
    tallies = [Tally(job.rows) for job in jobs.jobs]
    done = [0] * len(jobs.jobs)
    for look in looks:
        stage = jobs.at(look)
        parts = run_jobs(stage, settings.seed, settings.chunk_size, settings.workers, settings.progress,
                         first_trials=done)
        for tally, part in zip(tallies, parts):
            tally.merge(part)
        done = [job.trials for job in stage]
        yield look, stage, dict(zip(jobs.keys, tallies))


@dataclass(frozen=True)
class PreparedCheck:
    """What a check knows before it simulates: the plan's inputs, the warden models, both worst
    cases and the simulation jobs at the planned trial counts."""

    inputs: CheckInputs
    models: list[WardenModel]
    warden: WardenWorstCase
    eavesdropper: EavesdropperWorstCase
    trials: TrialPlan  # the budget (the last look of a sequential check)
    jobs: SimulationJobs


def prepare_check(plan_doc: dict, settings: CheckSettings, source: str = "plan", *, allow_edited: bool = False,
                  sign_key: bytes | None = None) -> PreparedCheck:
    """The first step of :func:`linksim.montecarlo.check.check_plan`: read the plan, plan the
    trials, search both worst cases and build the simulation jobs (public, so that a check's jobs
    can be run and timed alone). ``allow_edited`` and ``sign_key`` as
    :func:`planner.plan.check_integrity` takes them."""
    inputs = check_inputs(plan_doc, settings, source, allow_edited=allow_edited, sign_key=sign_key)
    trials = plan_trials(settings, inputs.N1, inputs.N2)
    # both searches are vectorized over their slots: a small part of a check's time
    warden = search_warden(inputs.radio, inputs.q1, inputs.P_S, settings)
    eavesdropper = search_eavesdropper(inputs.radio, inputs.q2, inputs.P_R, inputs.alpha, settings)
    models = simulated_models(settings, inputs.outage_max)
    return PreparedCheck(inputs=inputs, models=models, warden=warden, eavesdropper=eavesdropper, trials=trials,
                         jobs=build_jobs(inputs, models, warden, trials))
