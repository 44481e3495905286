"""The transmit-power sub-problem ``P2.2.1``: its closed form and the paper's SCA ``P2.2.2``.

R1^sec rises with every P_S(n) and R2^sec(n) rises with P_R(n) iff |h_RD(n)|² > |ĥ_RE(n)|², while
E_sum does not depend on the powers; so P_S(n) = min(P_S,max, covert cap) and P_R(n) is P_R,max
or 0 (docs/model.md §8.5). The SCA is kept to show it reaches the same point.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from planner import model
from planner.design import Design, robust_covert_cap, slot_gains
from planner.scenario import Scenario

#: Weight of the mean per-slot rates added to ω2 in the SCA objective. Every rate rises with its
#: own power, so the maximal powers maximize ω2 and the sum together: the added term changes no
#: optimum, it only makes the non-binding phase's powers determined (else any are optimal).
SCA_SUM_RATE_WEIGHT = 1.0


def closed_form_powers(scenario: Scenario, waypoints) -> tuple[np.ndarray, np.ndarray]:
    """Optimal (P_S, P_R) of ``P2.2.1`` for a trajectory, W (docs/model.md §8.5)."""
    sc = scenario
    g = slot_gains(sc, waypoints)
    cap = robust_covert_cap(sc, g)
    P_S = np.minimum(sc.P_S_max, cap)
    P_R = np.where(g.RD > g.RE_robust, sc.P_R_max, 0.0)
    return P_S, P_R


@dataclass(frozen=True)
class PowerSCAResult:
    P_S: np.ndarray
    P_R: np.ndarray
    iterations: int
    statuses: tuple[str, ...]
    solver_time: float


#: An interior-point answer within this fraction of a bound is taken to sit on it.
POLISH_RTOL = 1e-5


def _polish(values, upper):
    """Clip to [0, upper] and snap values within :data:`POLISH_RTOL` of a bound onto it.

    Clarabel returns points strictly inside the feasible set, about 1e-8 from an active bound;
    snapping recovers the vertex the SCA converges to without moving off the feasible set.
    """
    values = np.clip(np.asarray(values, dtype=float), 0.0, upper)
    values = np.where(values >= upper * (1 - POLISH_RTOL), upper, values)
    return np.where(values <= upper * POLISH_RTOL, 0.0, values)


def sca_powers(scenario: Scenario, design: Design, max_iterations: int = 30,
               tol: float = 1e-9) -> PowerSCAResult:
    """Solve ``P2.2.1`` by repeated ``P2.2.2``: the eavesdropper term linearized (``TPSCA``).

    Works in bit/s/Hz with every gain divided by σ² (docs/model.md §9). E_sum is constant in the
    powers, so the objective is ω2 (plus :data:`SCA_SUM_RATE_WEIGHT` times the mean rates).
    """
    sc = scenario
    g = slot_gains(sc, design.waypoints)
    P_J_bar = model.jamming_power_in_rate(sc.P_J_max, sc.jam_in_rate)
    snr1 = g.SR / (P_J_bar * sc.psi + sc.sigma2)
    snr_d, snr_e = g.RD / sc.sigma2, g.RE_robust / sc.sigma2
    cap = np.minimum(sc.P_S_max, robust_covert_cap(sc, g))
    phi1, phi2 = design.alpha / sc.N1, (1 - design.alpha) / sc.N2

    P_S = cp.Variable(sc.N1, nonneg=True)
    P_R = cp.Variable(sc.N2, nonneg=True)
    omega = cp.Variable()
    e_const = cp.Parameter(sc.N2)
    e_slope = cp.Parameter(sc.N2, nonneg=True)
    inv_ln2 = 1.0 / np.log(2.0)
    rate1 = inv_ln2 * cp.sum(cp.log1p(cp.multiply(snr1, P_S)))
    # R_D^sec(n) - K(n): log(1 + P snr_D) minus the tangent of log(1 + P snr_E) at P_R^(l)
    rate2 = inv_ln2 * cp.sum(cp.log1p(cp.multiply(snr_d, P_R)) - e_const - cp.multiply(e_slope, P_R))
    problem = cp.Problem(
        cp.Maximize(omega + SCA_SUM_RATE_WEIGHT * (rate1 / sc.N1 + rate2 / sc.N2)),
        [omega <= phi1 * rate1, omega <= phi2 * rate2, P_S <= cap, P_R <= sc.P_R_max])
    p_r = np.asarray(design.P_R, dtype=float).copy()
    statuses: list[str] = []
    solver_time = 0.0
    p_s = np.asarray(design.P_S, dtype=float).copy()
    it = 0
    for it in range(1, max_iterations + 1):
        e_slope.value = snr_e / (1 + p_r * snr_e)
        e_const.value = np.log1p(p_r * snr_e) - p_r * snr_e / (1 + p_r * snr_e)
        try:
            with warnings.catch_warnings():  # an inaccurate answer ends the SCA below; no need to warn
                warnings.simplefilter("ignore", UserWarning)
                problem.solve(solver=cp.CLARABEL, warm_start=False)  # see trajectory.py: no stale solver
        except cp.error.SolverError:  # Clarabel's InsufficientProgress and the like: keep the last powers
            statuses.append("solver_error (CLARABEL)")
            break
        statuses.append(problem.status)
        solver_time += problem.solver_stats.solve_time or 0.0
        if problem.status != cp.OPTIMAL:
            break
        new_s, new_r = _polish(P_S.value, cap), _polish(P_R.value, np.full(sc.N2, sc.P_R_max))
        change = max(np.max(np.abs(new_s - p_s)), np.max(np.abs(new_r - p_r)))
        p_s, p_r = new_s, new_r
        if change <= tol * max(sc.P_S_max, sc.P_R_max):
            break
    return PowerSCAResult(P_S=p_s, P_R=p_r, iterations=it, statuses=tuple(statuses),
                          solver_time=solver_time)
