"""The phase-switching sub-problem ``P2.1.2``: PDSA (Algorithm 1) and the α step of the AO.

With the trajectory and powers fixed, f(α) = min(α ρ1, (1-α) ρ2) - φ E_sum(α) is concave on
[β1, 1-β2] (docs/model.md §8.4).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.optimize import brentq, minimize_scalar

from planner import model
from planner.design import Design, evaluate, propulsion_constants
from planner.scenario import Scenario

_EDGE = 1e-12
#: Grid points of the bracketing pass before each PDSA root search.
ROOT_GRID = 33


@dataclass(frozen=True)
class AlphaProblem:
    """Data of ``P2.1.2`` for one trajectory: ρ1, ρ2 (bit/s), φ (bit/s/J), segment lengths (m)."""

    rho1: float
    rho2: float
    phi: float
    lengths: np.ndarray
    N1: int
    N2: int
    T: float
    V_max: float
    energy_model: str
    propulsion: dict
    segments: np.ndarray | None = None  # (N, 2) segment vectors q[n] - q[n-1], m
    a_max: float | None = None  # acceleration limit, m/s² (None: unlimited, the paper)
    wind: tuple[float, float] = (0.0, 0.0)  # mean wind, plan frame, m/s (needs ``segments``)

    @property
    def beta1(self) -> float:
        """β1 = N1 max_{n<=N1} |q[n]-q[n-1]| / (T V_max): the smallest α phase 1 can fly."""
        return self.N1 * float(self.lengths[:self.N1].max()) / (self.T * self.V_max)

    @property
    def beta2(self) -> float:
        """β2 = N2 max_{n>N1} |q[n]-q[n-1]| / (T V_max)."""
        return self.N2 * float(self.lengths[self.N1:].max()) / (self.T * self.V_max)

    def _phase_speeds(self, alpha):
        """Air speeds (..., Nk), the slot duration (...) and the air velocities v_R(n) - w
        (..., Nk, 2; None in still air) of each phase's segments at ``alpha``."""
        d1, d2 = model.slot_durations(alpha, self.T, self.N1, self.N2)
        d1, d2 = np.asarray(d1)[..., None], np.asarray(d2)[..., None]
        if not np.any(self.wind):
            return ((self.lengths[:self.N1] / d1, d1[..., 0], None),
                    (self.lengths[self.N1:] / d2, d2[..., 0], None))
        wind = np.asarray(self.wind, dtype=float)
        air1 = self.segments[:self.N1] / d1[..., None] - wind
        air2 = self.segments[self.N1:] / d2[..., None] - wind
        return ((np.linalg.norm(air1, axis=-1), d1[..., 0], air1),
                (np.linalg.norm(air2, axis=-1), d2[..., 0], air2))

    def energy(self, alpha):
        """E_sum(α), J (``energyconsumption``, power at air speed); vectorized over an array of α."""
        (v1, d1, _), (v2, d2, _) = self._phase_speeds(alpha)
        power = model.propulsion_power
        out = (d1 * power(v1, self.energy_model, **self.propulsion).sum(axis=-1)
               + d2 * power(v2, self.energy_model, **self.propulsion).sum(axis=-1))
        return float(out) if np.ndim(out) == 0 else out

    def energy_slope(self, alpha):
        """dE_sum/dα, J: Σ (T/Nk)(±)[P(v_a) - P'(v_a) (v_a · v)/|v_a|] over the two phases, with
        v the ground and v_a = v - w the air velocity (in still air P(v) - v P'(v));
        vectorized over α."""
        (v1, _, air1), (v2, _, air2) = self._phase_speeds(alpha)
        if air1 is not None:
            # d/dδ [δ P(|q/δ - w|)] = P(v_a) - P'(v_a) (v_a · q/δ) / |v_a|
            wind = np.asarray(self.wind, dtype=float)
            lever1 = np.sum(air1 * (air1 + wind), axis=-1) / v1
            lever2 = np.sum(air2 * (air2 + wind), axis=-1) / v2
        else:
            lever1, lever2 = v1, v2

        def per_length(v, lever):
            p = model.propulsion_power(v, self.energy_model, **self.propulsion)
            dp = model.propulsion_power_slope(v, self.energy_model, **self.propulsion)
            return (p - lever * dp).sum(axis=-1)

        out = self.T / self.N1 * per_length(v1, lever1) - self.T / self.N2 * per_length(v2, lever2)
        return float(out) if np.ndim(out) == 0 else out

    @cached_property
    def _turns(self) -> tuple[float, float, np.ndarray, np.ndarray]:
        """Largest |Δ(q[n]-q[n-1])| inside each phase and the two segments at the switch, m."""
        seg = self.segments
        turn = np.linalg.norm(np.diff(seg, axis=0), axis=1)
        inner1 = float(turn[:self.N1 - 1].max()) if self.N1 > 1 else 0.0
        inner2 = float(turn[self.N1:].max()) if self.N2 > 1 else 0.0
        return inner1, inner2, seg[self.N1 - 1], seg[self.N1]

    def acceleration_ok(self, alpha):
        """Whether α keeps every waypoint's transition acceleration <= a_max (True if unlimited);
        vectorized over an array of α.

        The same quantity as :func:`planner.model.transition_accelerations`, in O(1) per α:
        |Δq|/δk² inside phase k and |q_seg/δ2 - q_seg/δ1| / ((δ1+δ2)/2) at the switch.
        """
        if self.a_max is None or self.segments is None:
            return True if np.ndim(alpha) == 0 else np.ones(np.shape(alpha), dtype=bool)
        d1, d2 = model.slot_durations(alpha, self.T, self.N1, self.N2)
        d1, d2 = np.asarray(d1)[..., None], np.asarray(d2)[..., None]
        inner1, inner2, last1, first2 = self._turns
        limit = self.a_max * (1 + 1e-9)
        switch = np.linalg.norm(first2 / d2 - last1 / d1, axis=-1) / (0.5 * (d1 + d2))[..., 0]
        ok = (inner1 / d1[..., 0]**2 <= limit) & (inner2 / d2[..., 0]**2 <= limit) & (switch <= limit)
        return bool(ok) if np.ndim(ok) == 0 else ok

    def objective(self, alpha):
        """f(α) = min(α ρ1, (1-α) ρ2) - φ E_sum(α), bit/s (``P3.1.2a`` at its optimal ω1);
        vectorized over an array of α."""
        out = np.minimum(alpha * self.rho1, (1 - np.asarray(alpha)) * self.rho2) - self.phi * self.energy(alpha)
        return float(out) if np.ndim(out) == 0 else out

    def _root(self, offset: float) -> float:
        """α solving -φ E'(α) + offset = 0 on (0, 1), clamped to the ends when none exists."""
        g = lambda a: offset - self.phi * self.energy_slope(a)  # noqa: E731 (decreasing in α)
        lo, hi = _EDGE, 1 - _EDGE
        if g(lo) <= 0:
            return 0.0
        if g(hi) >= 0:
            return 1.0
        # one vectorized pass over a grid narrows the bracket, so that the root finder needs
        # about half the evaluations; only where g falls on the whole grid (one root), else the
        # full bracket (the exact energy model's slope need not be monotone)
        grid = np.linspace(lo, hi, ROOT_GRID)
        values = offset - self.phi * self.energy_slope(grid)
        past = np.flatnonzero(values <= 0)
        if (np.all(np.diff(values) < 0) and past.size and past[0] > 0
                and g(grid[past[0] - 1]) > 0 > g(grid[past[0]])):
            lo, hi = grid[past[0] - 1], grid[past[0]]
        return brentq(g, lo, hi, xtol=1e-12, rtol=1e-12, maxiter=200)


def alpha_problem(scenario: Scenario, design: Design, phi: float) -> AlphaProblem:
    """Build ``P2.1.2`` at a design; ρ2 averages [R2^sec]^+ so f is the exact objective."""
    ev = evaluate(scenario, design)
    return AlphaProblem(
        rho1=float(model.phase1_average_rate(1.0, ev.R1)), rho2=float(model.phase2_average_rate(0.0, ev.R2)), phi=float(phi),
        lengths=model.segment_lengths(design.waypoints), N1=scenario.N1, N2=scenario.N2,
        T=scenario.T, V_max=scenario.V_max, energy_model=scenario.energy_model,
        propulsion=propulsion_constants(scenario), segments=np.diff(design.waypoints, axis=0),
        a_max=scenario.a_max, wind=tuple(scenario.wind))


def pdsa(problem: AlphaProblem) -> float:
    """Algorithm 1 (PDSA): the maximizer of f(α) on [β1, 1-β2].

    α̂1 solves -φE'(α) + ρ1 = 0, α̂2 = ρ2/(ρ1+ρ2) (α ρ1 = (1-α) ρ2), α̂3 solves -φE'(α) - ρ2 = 0,
    by bisection-type root finding. The branches follow the paper's Algorithm 1; the "similar way"
    branch where α̂1 >= 1-β2, α̂2 in [β1, 1-β2) and α̂3 > α̂2 must also cap α̂3 at 1-β2, which the
    paper omits (docs/model.md §8.4 asks PDSA to match an exact 1-D maximization on every instance).
    """
    b1, b2 = problem.beta1, problem.beta2
    upper = 1 - b2
    if problem.rho1 + problem.rho2 <= 0:
        # no rate in either phase: f = -φ E(α); minimize energy alone
        a3 = problem._root(0.0)
        return float(min(max(a3, b1), upper))
    a1 = problem._root(problem.rho1)
    a2 = problem.rho2 / (problem.rho1 + problem.rho2)
    a3 = problem._root(-problem.rho2)
    if b1 < a1 < upper:
        if a1 * problem.rho1 <= (1 - a1) * problem.rho2:
            alpha = a1
        elif b1 < a2 < a1:
            alpha = a2 if a2 >= a3 else a3
        else:
            alpha = b1 if b1 >= a3 else a3
    elif a1 <= b1:
        alpha = b1
    elif upper * problem.rho1 <= b2 * problem.rho2:
        alpha = upper
    elif b1 <= a2 < upper:
        alpha = a2 if a2 >= a3 else min(a3, upper)
    elif b1 >= a3:
        alpha = b1
    else:
        alpha = a3 if a3 <= upper else upper
    return float(alpha)


#: Grid points of the constrained α search used when PDSA's α breaks the acceleration limit.
CONSTRAINED_GRID = 200


def best_alpha(problem: AlphaProblem, current: float | None = None,
               unconstrained: float | None = None) -> float | None:
    """The α step of the AO: PDSA, unless its α breaks the acceleration limit ``a_max``
    (``unconstrained``: PDSA's α when the caller has it already).

    The limit (not in the paper) makes the feasible α a union of intervals inside [β1, 1-β2];
    then f is maximized over a grid of the feasible α and refined inside the feasible interval
    around the best grid point; the ``current`` α (feasible) is a candidate too, so the step never
    loses. Returns None when no candidate is feasible (keep the current α).
    """
    alpha = pdsa(problem) if unconstrained is None else unconstrained
    if problem.acceleration_ok(alpha):
        return alpha
    lo, hi = problem.beta1, 1 - problem.beta2
    grid = np.linspace(lo, hi, CONSTRAINED_GRID)
    if current is not None:
        grid = np.sort(np.append(grid, current))
    ok = problem.acceleration_ok(grid)
    if not ok.any():
        return None
    values = np.where(ok, problem.objective(grid), -np.inf)
    k = int(np.argmax(values))
    # refined between the best point's neighbours, where they are feasible
    a = grid[k - 1] if k > 0 and ok[k - 1] else grid[k]
    b = grid[k + 1] if k + 1 < len(grid) and ok[k + 1] else grid[k]
    best = float(grid[k])
    if b > a:
        res = minimize_scalar(lambda x: -problem.objective(x), bounds=(a, b), method="bounded",
                              options={"xatol": 1e-10})
        if problem.acceleration_ok(res.x) and problem.objective(res.x) > problem.objective(best):
            best = float(res.x)
    return best
