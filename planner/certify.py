"""The certification margin: how much below ε to design so a Monte-Carlo check can decide.

A plan designed exactly at its covert bound has DEP = 1 - ε at the worst warden position of
some slot, and no finite Monte-Carlo check can then say PASS: its confidence interval straddles
the bound. Designing against ε(1 - m) moves the DEP there to 1 - ε(1 - m); the margin m is
chosen so that the check at a given trial budget and confidence is expected to decide PASS.

The prediction models the check of ``python -m linksim check`` (fixed trials, not sequential):
per slot the error allowed is (1 - confidence)/N1 (Bonferroni over slots), DEP is estimated from
the warden's misses and false alarms with the two-sided Clopper–Pearson intervals of
:func:`foundation.stats.sum_of_probabilities_interval`, and the per-block outage of the
instantaneous warden from its outage count with a Clopper–Pearson interval. The count is taken
:data:`SAFETY_SIGMAS` standard deviations on the unfavourable side of its expectation, which is
the stated safety factor: a slot exactly at the design point then comes out PASS with
probability about 99.9 %.

The DEP (outage) at the worst position is at least (at most) its robust bound, with equality
where the worst positions for the S->W and the relay->W gains coincide; the margin is computed
from the robust bound, so the prediction holds in every slot whatever the trajectory.

:func:`certified_solve` is the one way a plan is solved with a certification:
:func:`certified_problem`, then :meth:`CertifiedProblem.solve`. ``planner solve`` calls it; a
campaign run calls its two halves, to record the certified scenario (and a failure's step) first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from foundation import stats
from planner.design import Design
from planner.flight_ready import flight_ready_scenario
from planner.model.covertness import design_covert_ratio
from planner.plan import Plan, solve_plan
from planner.scenario import Scenario, ScenarioError
from planner.solvers.options import SolveOptions

#: Standard deviations of the count on the unfavourable side of its expectation (safety factor).
SAFETY_SIGMAS = 3.0
#: Most trials a check may be certified for (a check of more would run for days).
MAX_CERTIFY_TRIALS = 10**12


def predicted_dep_lower(dep, trials: int, alpha: float, safety: float = SAFETY_SIGMAS):
    """Lower end of the check's DEP interval when the error count falls ``safety`` standard
    deviations below its expectation n·DEP (the τ* detector has no false alarms)."""
    dep = np.asarray(dep, dtype=float)
    k = np.clip(trials * dep - safety * np.sqrt(trials * dep * (1.0 - dep)), 0.0, trials)
    lower, _ = stats.sum_of_probabilities_interval(0.0, k, trials, alpha)
    return lower


def predicted_outage_upper(outage, trials: int, alpha: float, safety: float = SAFETY_SIGMAS):
    """Upper end of the check's Clopper–Pearson interval on the per-block covert outage when the
    outage count rises ``safety`` standard deviations above its expectation n·p."""
    p = np.asarray(outage, dtype=float)
    k = np.clip(trials * p + safety * np.sqrt(trials * p * (1.0 - p)), 0.0, trials)
    _, upper = stats.clopper_pearson(k, trials, alpha)
    return upper


def _smallest_margin(decides, what: str) -> float:
    """The smallest m in [0, 1) with ``decides(m) >= 0`` (``decides`` rises with m)."""
    if decides(0.0) >= 0:
        return 0.0
    top = 1.0 - 1e-9
    if decides(top) < 0:
        raise ScenarioError(f"--certify: no margin below 1 lets the check decide {what}; "
                            f"raise the trial budget")
    from scipy import optimize  # here: only a certification searches, and scipy.optimize loads in tenths of a second

    return float(optimize.brentq(decides, 0.0, top, xtol=1e-12))


def certification_margin(scenario: Scenario, trials: int, confidence: float = stats.DEFAULT_CONFIDENCE,
                         safety: float = SAFETY_SIGMAS, looks: int = 1) -> tuple[float, dict]:
    """The smallest covert_margin for which a check of ``trials`` per slot at ``confidence`` is
    expected to decide PASS, and the record of how it was chosen (for the plan file).

    ``looks``: the number of looks of a sequential check (its error is split over them; the
    prediction is for its last look, at the full budget).

    The DEP 1 - λ_max at the design ratio must give a predicted lower end >= 1 - ε; for the
    outage criterion the outage e^{-ε/λ_max} must also give a predicted upper end <= δ.
    """
    if not 1 <= trials <= MAX_CERTIFY_TRIALS:
        raise ScenarioError(f"--certify: trials must lie in 1..{MAX_CERTIFY_TRIALS:,}, got {trials}")
    if not 0 < confidence < 1:
        raise ScenarioError(f"--certify: confidence must lie in (0, 1), got {confidence}")
    sc = scenario
    if looks < 1:
        raise ScenarioError(f"--certify: looks must be >= 1, got {looks}")
    alpha = (1.0 - confidence) / (sc.N1 * looks)
    eps, delta = sc.eps, sc.outage_max

    def ratio(m):
        return float(design_covert_ratio(eps, m, sc.covert_criterion, delta))

    def dep_gap(m):  # predicted lower end of the DEP interval above 1 - ε
        return float(predicted_dep_lower(1.0 - ratio(m), trials, alpha, safety)) - (1.0 - eps)

    def outage_gap(m):  # δ above the predicted upper end of the outage interval
        return delta - float(predicted_outage_upper(math.exp(-eps / ratio(m)), trials, alpha, safety))

    if sc.covert_criterion == "mean":
        margin = _smallest_margin(dep_gap, "DEP >= 1 - eps")
    else:  # both gaps rise with m, so does their minimum
        margin = _smallest_margin(lambda m: min(dep_gap(m), outage_gap(m)),
                                  "DEP >= 1 - eps and the outage <= outage_max")
    lam = ratio(margin)
    predicted = {"requirement": "DEP >= 1 - eps at the worst warden position", "ratio_max": lam,
                 "dep": 1.0 - lam, "bound": 1.0 - eps,
                 "predicted_lower": float(predicted_dep_lower(1.0 - lam, trials, alpha, safety))}
    if sc.covert_criterion == "outage":
        predicted["outage"] = {"requirement": "per-block covert outage <= outage_max at the worst warden position",
                               "outage": math.exp(-eps / lam), "bound": delta,
                               "predicted_upper": float(predicted_outage_upper(math.exp(-eps / lam), trials,
                                                                               alpha, safety))}
    record = {
        "trials": int(trials), "confidence": float(confidence), "safety_sigmas": float(safety),
        "looks": int(looks),
        "covert_margin": margin, "criterion": sc.covert_criterion,
        "rule": ("smallest covert_margin for which a linksim check (per-slot error "
                 "(1 - confidence)/(N1 looks), Clopper-Pearson) decides PASS at the robust bound with the "
                 f"count {safety:g} standard deviations on the unfavourable side"),
        "predicted": predicted,
    }
    return margin, record


def parse_certify(text: str) -> tuple[int, float]:
    """``TRIALS[,CONFIDENCE]`` of ``--certify`` (raises :class:`ScenarioError` naming the option)."""
    parts = [p.strip() for p in text.split(",")]
    if len(parts) > 2 or not parts[0]:
        raise ScenarioError(f"--certify: expected TRIALS[,CONFIDENCE], got {text!r}")
    if parts[0].isdigit() and len(parts[0]) > len(str(MAX_CERTIFY_TRIALS)):
        raise ScenarioError(f"--certify: trials must lie in 1..{MAX_CERTIFY_TRIALS:,}, got an integer of "
                            f"{len(parts[0])} digits")
    try:
        trials = int(parts[0])
    except ValueError:
        raise ScenarioError(f"--certify: trials must be an integer, got {parts[0][:40]!r}") from None
    if not 1 <= trials <= MAX_CERTIFY_TRIALS:
        raise ScenarioError(f"--certify: trials must lie in 1..{MAX_CERTIFY_TRIALS:,}, got {trials}")
    confidence = stats.DEFAULT_CONFIDENCE
    if len(parts) == 2:
        try:
            confidence = float(parts[1])
        except ValueError:
            raise ScenarioError(f"--certify: confidence must be a number, got {parts[1]!r}") from None
        if not 0 < confidence < 1:
            raise ScenarioError(f"--certify: confidence must lie in (0, 1), got {confidence}")
    return trials, confidence


# ------------------------------------------------------------------ certify, then solve
@dataclass(frozen=True)
class Certify:
    """A certification request: a Monte-Carlo check of ``trials`` per slot at ``confidence``,
    sequential with ``looks`` looks (:func:`planner.certify.certification_margin`)."""

    trials: int
    confidence: float
    looks: int = 1


@dataclass(frozen=True)
class CertifiedProblem:
    """A scenario made flight-ready and certified, and the record of how its covert_margin was
    chosen (None: not certified), ready to solve."""

    scenario: Scenario
    certification: dict | None = None

    def solve(self, scheme: str = "prop", options: SolveOptions = SolveOptions(),
              warm_start: Design | None = None, period=None) -> Plan:
        """The plan (:func:`solve_plan`), carrying the certification record."""
        plan = solve_plan(self.scenario, scheme, options, warm_start, period)
        return plan if self.certification is None else replace(plan, certification=self.certification)


def certified_problem(scenario: Scenario, certify: Certify | None = None, flight_ready_gust: float | None = None,
                      option: str = "--certify") -> CertifiedProblem:
    """``scenario`` made flight-ready for gusts of ``flight_ready_gust`` m/s (None: as it is),
    then given the margin certifying it for ``certify`` (None: not certified) with the record of
    how it was chosen (the plan's ``covertness.certify``); ``option`` names the setting in errors."""
    if flight_ready_gust is not None:
        scenario = flight_ready_scenario(scenario, flight_ready_gust)
    if certify is None:
        return CertifiedProblem(scenario)
    if scenario.covert_margin != 0:
        raise ScenarioError(f"{option}: chooses covert_margin itself; do not set covert_margin too")
    margin, record = certification_margin(scenario, certify.trials, certify.confidence, looks=certify.looks)
    return CertifiedProblem(scenario.replace(covert_margin=margin), record)


def certified_solve(scenario: Scenario, scheme: str = "prop", options: SolveOptions = SolveOptions(), *,
                    certify: Certify | None = None, flight_ready_gust: float | None = None,
                    warm_start: Design | None = None, period=None, option: str = "--certify") -> Plan:
    """Certify, then solve: :func:`certified_problem`, then its :meth:`CertifiedProblem.solve`."""
    problem = certified_problem(scenario, certify, flight_ready_gust, option)
    return problem.solve(scheme, options, warm_start, period)
