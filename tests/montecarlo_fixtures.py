"""Fixtures and plan-editing helpers for the Monte-Carlo verifier tests.

Test modules import the fixtures they use by name. Plans are
solved once per session on a small scenario (N1 = N2 = 10); edited plans are rebuilt through
the planner's own plan writer, so their claims are what the planner would claim for the edited
design unless a test tampers with the claims on purpose.
"""

from __future__ import annotations

import copy
import warnings

import numpy as np
import pytest

from planner import model
from planner.design import Design
from planner.plan import Plan, plan_from_dict, plan_to_dict, seal_plan_document
from planner.scenario import build_scenario
from planner.plan import solve_plan

warnings.filterwarnings("ignore", message="Solution may be inaccurate")

SMALL = ("N1=10", "N2=10")


@pytest.fixture(scope="session")
def small_plan_doc() -> dict:
    """The ben2 plan of the N1 = N2 = 10 scenario (covert power cap binding in every slot)."""
    return plan_to_dict(solve_plan(build_scenario(overrides=SMALL), "ben2"))


@pytest.fixture(scope="session")
def small_mean_plan_doc() -> dict:
    """The same scenario planned with jam_in_rate = mean (R1 claimed on average over P_J)."""
    return plan_to_dict(solve_plan(build_scenario(overrides=SMALL + ("jam_in_rate=mean",)), "ben2"))


def with_design(doc: dict, **changes) -> dict:
    """The plan document of ``doc``'s design with ``changes`` (alpha, waypoints, P_S, P_R),
    its metrics and claims re-evaluated by the planner."""
    plan = plan_from_dict(doc)
    design = Design(**{"alpha": plan.design.alpha, "waypoints": plan.design.waypoints,
                       "P_S": plan.design.P_S, "P_R": plan.design.P_R, **changes})
    edited = Plan(scheme=plan.scheme, scenario=plan.scenario, design=design, trace=plan.trace,
                  solver=plan.solver, starts=plan.starts, T_curve=plan.T_curve,
                  provenance=plan.provenance, certification=plan.certification)
    return plan_to_dict(edited)


def with_claims(doc: dict, **claims) -> dict:
    """A copy of ``doc`` whose ``metrics.claims`` entries (or ``rate_avg``) are replaced, sealed
    again: what a planner that claimed these numbers would have written."""
    out = copy.deepcopy(doc)
    for key, value in claims.items():
        if key == "rate_avg":
            out["metrics"]["rate_avg"] = float(value)
        else:
            out["metrics"]["claims"][key] = [float(v) for v in value]
    return seal_plan_document(out)


def r2_claims_without_triangle_correction(doc: dict) -> np.ndarray:
    """R2_sec computed with q̂_E taken as exact: |h_RE|² at distance |q - q̂_E| (no - r_E)."""
    plan = plan_from_dict(doc)
    sc = plan.scenario
    q2 = np.asarray(plan.waypoints)[sc.N1 + 1:]
    g_RD = model.air_to_ground_gain(q2, sc.q_D, sc.H, sc.beta0)
    g_RE_nominal = model.air_to_ground_gain(q2, sc.q_E, sc.H, sc.beta0)
    return model.phase2_secrecy_rate_lower_bound(plan.design.P_R, g_RD, g_RE_nominal, sc.sigma2, sc.B)


def moved_from_warden(doc: dict, distance: float) -> dict:
    """A copy of ``doc`` whose phase-1 waypoints are moved ``distance`` m farther from q̂_W
    (weaker jamming at the warden), nothing else changed: an edited plan."""
    out = copy.deepcopy(doc)
    n1 = out["scenario"]["N1"]
    q = np.asarray(out["waypoints"], dtype=float)
    away = q[1:n1 + 1] - np.asarray(out["scenario"]["q_W"], dtype=float)
    q[1:n1 + 1] += distance * away / np.hypot(away[:, 0], away[:, 1])[:, None]
    out["waypoints"] = q.tolist()
    return out
