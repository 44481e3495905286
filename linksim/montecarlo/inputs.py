"""What a check reads from the plan document: the verified plan, the radio, the design and the
claims it tests."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.plan import Plan, check_integrity, plan_from_dict
from linksim.montecarlo.check_settings import CheckSettings
from linksim.montecarlo.physics import Radio, relay_positions


@dataclass(frozen=True)
class CheckInputs:
    """Everything derived from the plan that the checks share (W, m, bit/s)."""

    plan: Plan
    integrity: str  # planner.plan.check_integrity's verdict on the document
    source: str  # where the plan document came from (a path), as the check document names it
    settings: CheckSettings
    radio: Radio
    N1: int
    N2: int
    eps: float
    q1: np.ndarray  # (N1, 2) phase-1 waypoints, m
    q2: np.ndarray  # (N2, 2) phase-2 waypoints, m
    P_S: np.ndarray  # (N1,) W
    P_R: np.ndarray  # (N2,) W
    alpha: float
    R1_claim: np.ndarray  # (N1,) claims.R1_sec, bit/s
    R2_claim: np.ndarray  # (N2,) claims.R2_sec, bit/s
    dep_claim: np.ndarray  # (N1,) claims.dep_lower
    rate_avg_claim: float  # metrics.rate_avg, bit/s
    # the per-block covert outage requirement δ of the instantaneous warden: the check's own
    # setting, else what the plan claims (outage criterion), else none
    outage_max: float | None
    semantics: str  # R1 claimed at the worst jamming draw ("worst", jam_in_rate = peak) or on average ("joint")

    @property
    def delta_check(self) -> float:
        """The error allowed to each check, 1 - confidence (split over the looks if sequential)."""
        return 1.0 - self.settings.confidence


def check_inputs(plan_doc: dict, settings: CheckSettings, source: str, *, allow_edited: bool = False,
                 sign_key: bytes | None = None) -> CheckInputs:
    """Read and verify the plan document (:func:`planner.plan.plan_from_dict` raises
    :class:`planner.plan.PlanError`) and take what the checks need from it."""
    plan = plan_from_dict(plan_doc, source, allow_edited=allow_edited, sign_key=sign_key)
    integrity = check_integrity(plan_doc, source, allow_edited=allow_edited, sign_key=sign_key)
    sc, claims = plan.scenario, plan_doc["metrics"]["claims"]
    q1, q2 = relay_positions(plan)
    return CheckInputs(
        plan=plan, integrity=integrity, source=source, settings=settings, radio=Radio.of(plan), N1=sc.N1, N2=sc.N2,
        eps=sc.eps, q1=q1, q2=q2,
        P_S=np.asarray(plan.design.P_S, dtype=float), P_R=np.asarray(plan.design.P_R, dtype=float),
        alpha=float(plan.design.alpha), R1_claim=np.asarray(claims["R1_sec"], dtype=float),
        R2_claim=np.asarray(claims["R2_sec"], dtype=float), dep_claim=np.asarray(claims["dep_lower"], dtype=float),
        rate_avg_claim=float(plan_doc["metrics"]["rate_avg"]),
        outage_max=settings.outage_max if settings.outage_max is not None else (
            sc.outage_max if sc.covert_criterion == "outage" else None),
        semantics="worst" if sc.jam_in_rate == "peak" else "joint")
