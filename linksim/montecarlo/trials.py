"""How many trials a check simulates: per kind of simulation job, per look at the data."""

from __future__ import annotations

from dataclasses import dataclass

from foundation import stats
from linksim.montecarlo.check_settings import DEFAULT_TRIALS, CheckSettings, SettingsError
from linksim.montecarlo.streams import STREAM_BLOCK


@dataclass(frozen=True)
class TrialPlan:
    """Trials per slot of each kind of simulation job, and how they were chosen."""

    warden: int
    rate_R1: int
    rate_R2: int
    rule: str

    def as_dict(self) -> dict:
        return {"warden": self.warden, "outage_is": self.warden, "rate_R1": self.rate_R1,
                "rate_R2": self.rate_R2, "rule": self.rule}


@dataclass(frozen=True)
class Look:
    """One look at the data: the trials simulated so far and the error each check may spend."""

    trials: TrialPlan
    delta: float  # error per check at this look: 1 - confidence, split evenly over the looks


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
