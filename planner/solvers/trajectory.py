"""The trajectory sub-problem: the paper's SCA problem ``P2.3.3`` in cvxpy + Clarabel.

Given α, P_S, P_R and the Dinkelbach value φ, one call maximizes the convex surrogate of
R̄ - φ E_sum around the current trajectory q^(l). The surrogate is the paper's, with its slack
variables ν (``P3.3.2f``), κ (``P3.3.2g``), ϖ (``P3.3.3e``), λ (``P3.3.3b``) and the linearizations
B(n)..F(n) of ``SCApart``, including the errata of docs/model.md §8.1–8.3 (the factor B on log2(ϖσ²),
max(·,0) inside F(n), all N segments in E_sum). The covert constraint ``P3.3.2e``/``P3.3.2i`` is
kept exactly, as the second-order cone |q[n] - q̂_W| + r_W <= sqrt(ε β0 P̂ / (P_S |h̄_SW^sec|²) - H²)
(ϑ eliminated). Under the ``exact`` energy model λ is replaced by Zeng's slack y.

Numerics (docs/model.md §9): distances in 100 m, every gain divided by the noise (or interference
plus noise) before it reaches a log, rates in nat/s/Hz and energy in kJ so the objective is O(1).
The problem is built once per scenario with cvxpy Parameters (DPP) and re-solved by handing
Clarabel the new numbers directly (:mod:`planner.solvers.direct_clarabel`); Clarabel cannot be
warm-started.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from planner import model
from planner.design import Design
from planner.scenario import Scenario
from planner.solvers.direct_clarabel import DirectClarabel, assign_values
from planner.solvers.flight_limits import acceleration_constraints, set_flight_limits, speed_constraints

LENGTH_UNIT = 100.0  # m per scaled length unit
ENERGY_UNIT = 1e3  # J per scaled energy unit
#: Relative margin kept from the speed and covert limits, and an absolute one (scaled units,
#: 1e-6 = 0.1 mm) on the covert radius, so that the solver's ~1e-8 inaccuracy never produces an
#: infeasible trajectory.
MARGIN = 1e-6
COVERT_ABS_MARGIN = 1e-6
#: cvxpy's canonicalization backend: "COO" compiles this many-parameter DPP problem ~3-4x
#: faster than the default (benchmarks/results/planner.md measures it).
CANON_BACKEND = "COO"
#: Radius used for the covert cone of a slot with P_S = 0 (no constraint), scaled units.
NO_COVERT_LIMIT = 1e4

#: Clarabel settings tried in turn when a solve fails or is not ``optimal``. A key "solver" would
#: name another cvxpy solver; SCS was tried as a last resort and cost seconds for answers that
#: were still inaccurate, so the AO instead keeps its iterate and tries again next iteration.
RETRY_SETTINGS: tuple[dict, ...] = (
    # first: gap 1e-6 (Clarabel's default 1e-8 costs ~2 more interior-point iterations for
    # steps equal to 1e-3 bit/s/J; the AO checks every step exactly anyway)
    {"tol_gap_abs": 1e-6, "tol_gap_rel": 1e-6, "tol_feas": 1e-7, "iterative_refinement_enable": False},
    {},
    {"equilibrate_enable": False},
    {"tol_gap_abs": 1e-7, "tol_gap_rel": 1e-7, "tol_feas": 1e-7, "max_iter": 400},
    {"equilibrate_enable": False, "tol_gap_abs": 1e-6, "tol_gap_rel": 1e-6, "tol_feas": 1e-6,
     "max_iter": 500, "static_regularization_constant": 1e-7},
)
#: Above this N the first attempt keeps iterative refinement: without it most steps at N = 1000
#: come back "almost solved" and fail the AO's exact check, ending starts early (φ 113.3, against
#: 114.4 with it in less time); at N = 200 and 400 it gave the same plans in ~50 % more time.
REFINED_ABOVE_SLOTS = 500


def attempt_settings(slots: int) -> tuple[dict, ...]:
    """The Clarabel settings a trajectory step tries in turn at N = ``slots``: :data:`RETRY_SETTINGS`,
    with iterative refinement kept in the first above :data:`REFINED_ABOVE_SLOTS`."""
    if slots <= REFINED_ABOVE_SLOTS:
        return RETRY_SETTINGS
    return ({**RETRY_SETTINGS[0], "iterative_refinement_enable": True},) + RETRY_SETTINGS[1:]


@dataclass
class TrajectoryStep:
    """Outcome of one ``P2.3.3`` solve."""

    waypoints: np.ndarray | None  # None when every attempt failed
    status: str
    statuses: list[str]
    solver_time: float
    retries: int


def _squared_norm_at_most(rows, bound):
    """|rows[n]|² <= bound[n] for an (n, k) or (n,) expression, as one second-order cone per row:
    |(2 x, b - 1)| <= b + 1. cvxpy's own canonicalization spends a cone and an auxiliary variable
    on every squared coordinate."""
    n = rows.shape[0]
    if len(rows.shape) == 1:
        rows = cp.reshape(rows, (n, 1), order="C")
    return cp.SOC(bound + 1, cp.hstack([2 * rows, cp.reshape(bound - 1, (n, 1), order="C")]), axis=1)


class TrajectorySCA:
    """``P2.3.3`` for one scenario, compiled once and re-solved with new parameters."""

    def __init__(self, scenario: Scenario, compile_mode: str = "dpp", joint_power: bool = True):
        if compile_mode not in ("dpp", "rebuild"):
            raise ValueError(f"compile_mode must be dpp or rebuild, got {compile_mode!r}")
        # joint_power: P_S(n) follows the trajectory at its closed-form optimum
        # min(P_S,max, covert cap(q[n])) inside the step (see _joint_phase1); otherwise P_S is
        # held and the covert constraint is the paper's cone around q̂_W.
        self.joint_power = joint_power
        # the paper's step (held P_S) keeps P3.3.3d's exact logs; ours uses their minorant
        self.log_minorant = joint_power
        # DPP compiles once and re-solves cheaply (both ~N); "rebuild" canonicalizes the problem
        # afresh through cvxpy's solve each time: the reference path the tests compare against
        self.compile_mode = compile_mode
        self.scenario = sc = scenario
        L = LENGTH_UNIT
        self.q_I = sc.point("q_I") / L
        self.q_F = sc.point("q_F") / L
        self.q_S, self.q_D = sc.point("q_S") / L, sc.point("q_D") / L
        self.q_W, self.q_E = sc.point("q_W") / L, sc.point("q_E") / L
        self.H2 = (sc.H / L) ** 2
        # the relay's own error disk r_R widens the warden's and the eavesdropper's (docs/model.md §13)
        self.r_W, self.r_E = (sc.r_W + sc.r_R) / L, (sc.r_E + sc.r_R) / L
        self.r_R = sc.r_R / L
        self.windy = bool(np.any(sc.wind))
        self.values: dict[str, object] = {}  # the parameters' values of the next solve, by name
        self._build_problem()
        # compiled once, solved by Clarabel directly (the same data as cvxpy's solve would give it)
        self.direct = (DirectClarabel(self.problem, self.params, {"inner": self.variables["inner"]}, CANON_BACKEND)
                       if compile_mode == "dpp" else None)

    def _build_problem(self) -> None:
        """The parametrized ``P2.3.3``: :attr:`problem`, :attr:`params` and :attr:`variables`."""
        sc = self.scenario
        N, N1, N2 = sc.N, sc.N1, sc.N2
        inner = cp.Variable((N - 1, 2), name="q")
        q = cp.vstack([self.q_I[None, :], inner, self.q_F[None, :]])
        dq = q[1:] - q[:-1]
        q1, q2 = q[1:N1 + 1], q[N1 + 1:]
        nu = cp.Variable(N1, name="nu")
        kappa = cp.Variable(N2, name="kappa")
        varpi = cp.Variable(N2, name="varpi")
        t1, t2, omega = cp.Variable(name="t1"), cp.Variable(name="t2"), cp.Variable(name="omega")
        p = self.params = {
            "g2": cp.Parameter(N2, nonneg=True),  # P_R β0 / σ², scaled
            "w_kappa": cp.Parameter(N2, nonneg=True),  # 1/κ^(l)
            "w_varpi": cp.Parameter(N2, nonneg=True),  # 1/(ϖ^(l) + g2)
            "c2": cp.Parameter(),
            "F_slope": cp.Parameter((N2, 2)),  # gradient of F(n) at q^(l)
            "F_const": cp.Parameter(N2),
            "phi1": cp.Parameter(nonneg=True),  # α/N1
            "phi2": cp.Parameter(nonneg=True),  # (1-α)/N2
            # φ-weighted energy coefficients, one per phase (every segment of phase k lasts δk)
            **{f"{name}{k}": cp.Parameter(nonneg=True) for name in ("e_blade", "e_induced", "e_parasite")
               for k in (1, 2)},
            "dq_lin": cp.Parameter((N, 2)),  # air displacement q^(l)[n] - q^(l)[n-1] - w δ_n
            "dq_lin_sq": cp.Parameter(N),
        }
        if self.windy:
            p["wind_shift"] = cp.Parameter((N, 2))  # w δ_n: the air's displacement over segment n
        # segment lengths |dq[n]| <= length[n]: one cone shared by the speed limit, the blade and
        # the parasite power (all only push length down, so it equals |dq[n]| wherever it
        # matters); the blade term length² is then a plain quadratic, where |dq|² would cost cvxpy
        # an auxiliary copy of dq and its equality rows
        length = cp.Variable(N, name="length", nonneg=True)
        ratio_constraints: list = []  # the minorant's, filled by _phase2_rate
        rate2 = self._phase2_rate(kappa, varpi, ratio_constraints)
        cons = [cp.SOC(length, dq, axis=1)] + speed_constraints(sc, dq, p, length) + [  # P1f, P1g
            *self._farthest_distance_at_most(q1 - self.q_S[None, :], nu - self.H2),  # P3.3.2f
            *self._farthest_distance_at_most(q2 - self.q_D[None, :], kappa - self.H2),  # P3.3.2g
            varpi <= cp.sum(cp.multiply(p["F_slope"], q2), axis=1) + p["F_const"] + self.H2,  # P3.3.3e
            # P3.3.3d: R2^{sec,2} - D(n) - E(n)
            t2 <= rate2,
            omega <= p["phi1"] * t1,
            omega <= p["phi2"] * t2,
        ]
        cons += ratio_constraints
        cons += self._phase1_constraints(q1, nu, t1)
        cons += acceleration_constraints(sc, dq, p)
        energy = self._energy(dq, length, cons)
        self.problem = cp.Problem(cp.Maximize(omega - energy), cons)
        self.variables = {"inner": inner, "nu": nu, "kappa": kappa, "varpi": varpi}

    def _farthest_distance_at_most(self, rows, bound) -> list:
        """(|rows[n]| + r_R)² <= bound[n]: the squared distance to the farthest point of the
        relay's error disk (docs/model.md §13); |rows[n]|² <= bound[n] when r_R = 0."""
        if not self.r_R:
            return [_squared_norm_at_most(rows, bound)]
        reach = cp.Variable(rows.shape[0], nonneg=True)  # an upper bound on |rows[n]|
        return [cp.SOC(reach, rows, axis=1), _squared_norm_at_most(reach + self.r_R, bound)]

    def _phase2_rate(self, kappa, varpi, cons: list):
        """P3.3.3d's surrogate of Σ R2^sec (nat/s/Hz): the convex logs by their tangents; the
        concave logs exact (the paper's step) or by the minorant log z >= log z0 + 1 - z0/z.

        The minorant is tangent at z0 and below log everywhere (its difference has its minimum
        0 at z0), so the step still maximizes a lower bound that is exact at the current
        trajectory; it needs second-order cones only, which Clarabel solves in about half the
        interior-point iterations of the exponential cones of the exact logs.
        """
        p = self.params
        if self.log_minorant:
            p["z_kappa"] = cp.Parameter(self.scenario.N2, nonneg=True)  # κ^(l) + g2
            p["z_varpi"] = cp.Parameter(self.scenario.N2, nonneg=True)  # ϖ^(l)
            # in ratios z/z0 (about 1 near the current point: κ + g2 is dominated by the SNR
            # g2, ~1e5 here, and the reciprocal of raw values is ill-scaled for the solver),
            # which also keeps the step DPP (no parameter times a parameter-dependent atom)
            ratio_kappa = cp.Variable(self.scenario.N2, name="ratio_kappa")
            ratio_varpi = cp.Variable(self.scenario.N2, name="ratio_varpi")
            cons += [cp.multiply(p["z_kappa"], ratio_kappa) <= kappa + p["g2"],
                                       cp.multiply(p["z_varpi"], ratio_varpi) <= varpi]
            concave = -cp.sum(cp.inv_pos(ratio_kappa) + cp.inv_pos(ratio_varpi))
        else:
            concave = cp.sum(cp.log(kappa + p["g2"]) + cp.log(varpi))
        return concave - p["w_kappa"] @ kappa - p["w_varpi"] @ varpi + p["c2"]

    def _phase1_constraints(self, q1, nu, t1):
        """Phase 1: the joint power step (P_S follows q) or the paper's held P_S with its covert cone."""
        p, N1 = self.params, self.scenario.N1
        cons = []
        if self.joint_power:
            # u(n) >= (|q[n] - q̂_W| + r_W)² + H² = β0 / |h_RW^sec(n)|², and u(n) >= K / P_S,max, so
            # that P_S(n) = K / u(n) (K = covert cap × β0-normalized distance) meets both the robust
            # covert constraint P2b and P1c. R1 = log(1 + γ / (u ν)) is jointly convex in (u, ν),
            # so its tangent plane at (u^(l), ν^(l)) is a global lower bound: linear in u and ν.
            u = cp.Variable(N1, name="u")
            w_dist = cp.Variable(N1, name="w_dist")  # an upper bound on |q[n] - q̂_W|, scaled units
            p["u_min"] = cp.Parameter(nonneg=True)
            p["r1_u"] = cp.Parameter(N1, nonpos=True)  # ∂R1/∂u at (u^(l), ν^(l)), nat/s/Hz per unit
            p["r1_nu"] = cp.Parameter(N1, nonpos=True)  # ∂R1/∂ν
            p["c1"] = cp.Parameter()
            cons += [
                # w >= |q[n] - q̂_W| and (w + r_W)² + H² <= u: the same set, in cones without
                # cvxpy's auxiliary variables (the bound is increasing in w >= 0)
                cp.SOC(w_dist, q1 - self.q_W[None, :], axis=1),
                _squared_norm_at_most(w_dist + self.r_W, u - self.H2),
                u >= p["u_min"],
                t1 <= p["r1_u"] @ u + p["r1_nu"] @ nu + p["c1"],
            ]
        else:
            p["covert_radius"] = cp.Parameter(N1, nonneg=True)
            p["g1"] = cp.Parameter(N1, nonneg=True)  # P_S β0 / (P̄_J ψ + σ²), scaled
            p["w_nu"] = cp.Parameter(N1, nonneg=True)  # 1/ν^(l)
            p["c1"] = cp.Parameter()
            cons += [
                cp.norm(q1 - self.q_W[None, :], 2, axis=1) <= p["covert_radius"],  # P3.3.2e + P3.3.2i
                # P3.3.3c: R1^{sec,2} - C(n), nat/s/Hz, with the gains divided by P̄_J ψ + σ²
                t1 <= cp.sum(cp.log(nu + p["g1"]) - cp.multiply(p["w_nu"], nu)) + p["c1"],
            ]
        return cons

    def _energy(self, dq, length, cons):
        """φ-weighted E_sum in the step's units; appends the induced-power slack's constraint."""
        p = self.params
        N = self.scenario.N
        if self.windy:
            # power at air speed |dq - w δ| / δ; the ground length keeps the speed limit
            # (V_max bounds the ground speed), the air length carries the blade and parasite terms
            length = cp.Variable(N, name="air_length", nonneg=True)
            cons.append(cp.SOC(length, dq - p["wind_shift"], axis=1))
        energy = (self._per_phase("e_blade", cp.square(length))
                  + self._per_phase("e_parasite", cp.power(length, 3)))
        # B(n): the tangent of the air displacement's |a|² at a^(l), written in dq (the wind's
        # shift folded into dq_lin_sq)
        linear_sq = 2 * cp.sum(cp.multiply(p["dq_lin"], dq), axis=1) - p["dq_lin_sq"]
        if self.scenario.energy_model == "paper":
            lam = cp.Variable(N, name="lambda", nonneg=True)
            cons.append(_squared_norm_at_most(lam, linear_sq))  # P3.3.3b: λ² <= B(n)
            energy = energy + self._per_phase("e_induced", cp.inv_pos(lam))
        else:
            # Zeng's slack: induced power P1 y, y >= 0, 1/y² <= y² + |v|²/v0² (right side linearized)
            y = cp.Variable(N, name="y", nonneg=True)
            p["y_lin"] = cp.Parameter(N, nonneg=True)  # y^(l)
            p["y_dq"] = cp.Parameter((N, 2))  # 2 (L/(δ v0))² dq^(l)
            p["y_const"] = cp.Parameter(N)  # -y^(l)² - (L/(δ v0))² |dq^(l)|²
            cons.append(cp.power(y, -2) <= 2 * cp.multiply(p["y_lin"], y)
                        + cp.sum(cp.multiply(p["y_dq"], dq), axis=1) + p["y_const"])
            energy = energy + self._per_phase("e_induced", y)
        return energy

    def _per_phase(self, name: str, per_segment):
        """Σ_n c_k(n) x[n] with the coefficient ``name``1 on phase 1's segments, ``name``2 on phase 2's."""
        N1, p = self.scenario.N1, self.params
        return p[f"{name}1"] * cp.sum(per_segment[:N1]) + p[f"{name}2"] * cp.sum(per_segment[N1:])

    # ------------------------------------------------------------------ parameters
    def _set_parameters(self, design: Design, phi: float) -> None:
        """The parameters' values of the step from ``design`` at ``phi`` into :attr:`values`."""
        sc, v = self.scenario, self.values
        L = LENGTH_UNIT
        N1 = sc.N1
        q = np.asarray(design.waypoints, dtype=float) / L
        dq = np.diff(q, axis=0)
        set_flight_limits(sc, v, design.alpha, L, 1 - MARGIN)

        gain_sw = model.robust_source_warden_gain(sc.q_S, sc.q_W, sc.r_W, sc.beta0, sc.eta)
        P_J_bar = model.jamming_power_in_rate(sc.P_J_max, sc.jam_in_rate)
        nu_l = model.farthest_squared_distance(q[1:N1 + 1], self.q_S, self.r_R) + self.H2
        if self.joint_power:
            self._set_joint_phase1(q, nu_l, gain_sw, P_J_bar)
        else:
            self._set_held_phase1(design, nu_l, gain_sw, P_J_bar)

        self._set_phase2(design, q[N1 + 1:])
        self._set_energy(design, dq, phi)

    def _set_phase2(self, design: Design, q2) -> None:
        """Phase 2's rate surrogate (``P3.3.3d``, ``P3.3.3e``) at the current waypoints ``q2``
        (scaled): F(n), the squared nearest distance to the eavesdropper's disk, and its gradient."""
        sc, v, L = self.scenario, self.values, LENGTH_UNIT
        g2 = design.P_R * sc.beta0 / (sc.sigma2 * L**2)
        kappa_l = model.farthest_squared_distance(q2, self.q_D, self.r_R) + self.H2
        rel_e = q2 - self.q_E
        dist_e = np.linalg.norm(rel_e, axis=1)
        excess = model.nearest_distance(q2, self.q_E, self.r_E)  # self.r_E already holds r_R
        with np.errstate(invalid="ignore", divide="ignore"):
            slope = np.where((excess > 0)[:, None], 2 * excess[:, None] * rel_e / dist_e[:, None], 0.0)
        F_l = excess**2
        v["F_slope"] = slope
        v["F_const"] = F_l - np.sum(slope * q2, axis=1)
        varpi_l = F_l + self.H2
        v["g2"] = g2
        v["w_kappa"] = 1.0 / kappa_l
        v["w_varpi"] = 1.0 / (varpi_l + g2)
        constant = 1.0 - np.log(kappa_l) - np.log(varpi_l + g2) + varpi_l / (varpi_l + g2)
        if self.log_minorant:
            v["z_kappa"] = kappa_l + g2
            v["z_varpi"] = varpi_l
            constant = constant + np.log(kappa_l + g2) + np.log(varpi_l) + 2.0
        v["c2"] = float(np.sum(constant))
        v["phi1"] = design.alpha / sc.N1
        v["phi2"] = (1 - design.alpha) / sc.N2

    def _set_energy(self, design: Design, dq, phi: float) -> None:
        """The φ-weighted energy coefficients (nat/s/Hz per kJ) at the segments ``dq`` (scaled).

        Each coefficient is a term of the propulsion power (:func:`planner.model.propulsion_power_paper`
        and :func:`planner.model.propulsion_power_exact`) times the segment's duration, written in
        the convex program's variables (the segment length, its air displacement, the induced
        slack) rather than in the speed: cvxpy needs each term as a constant times an atom."""
        sc, v, L = self.scenario, self.values, LENGTH_UNIT
        weight = phi * np.log(2.0) / sc.B * ENERGY_UNIT
        drag = model.parasite_drag_coefficient(sc.d0, sc.rho, sc.s, sc.A)
        durations = model.slot_durations(design.alpha, sc.T, sc.N1, sc.N2)  # (δ1, δ2)
        delta = model.segment_durations(design.alpha, sc.T, sc.N1, sc.N2)
        air = dq  # air displacement over each segment at q^(l), scaled
        shift_sq = 0.0
        if self.windy:
            shift = np.asarray(sc.wind, dtype=float)[None, :] * delta[:, None] / L
            v["wind_shift"] = shift
            air = dq - shift
            shift_sq = 2 * np.sum(air * shift, axis=1)  # 2 a^(l)·(w δ): B(n) in dq
        v["dq_lin"] = air
        v["dq_lin_sq"] = np.sum(air**2, axis=1) + shift_sq
        for k, d in enumerate((float(d) for d in durations), 1):
            v[f"e_blade{k}"] = weight * 3 * sc.P0 * L**2 / (sc.U_tip**2 * d) / ENERGY_UNIT
            v[f"e_parasite{k}"] = weight * drag * L**3 / d**2 / ENERGY_UNIT
            v[f"e_induced{k}"] = weight * (d**2 * sc.P1 * sc.v0 / L if sc.energy_model == "paper"
                                           else d * sc.P1) / ENERGY_UNIT
        if sc.energy_model != "paper":
            speeds = np.linalg.norm(air, axis=1) * L / delta  # air speeds
            y_l = model.induced_power_exact(speeds, 1.0, sc.v0)
            scale = (L / (delta * sc.v0)) ** 2
            v["y_lin"] = y_l
            v["y_dq"] = 2 * scale[:, None] * air
            v["y_const"] = -y_l**2 - scale * (np.sum(air**2, axis=1) + shift_sq)

    def _set_joint_phase1(self, q, nu_l, gain_sw, P_J_bar) -> None:
        """Tangent plane of R1 = log(1 + γ/(u ν)) at the current trajectory (joint power step)."""
        sc, v, L = self.scenario, self.values, LENGTH_UNIT
        # P_S = K / u_m with u_m = β0 / |h_RW^sec|² in m²: K is the covert cap at unit gain ratio
        K = float(model.covert_power_cap(gain_sw, sc.beta0, model.scenario_covert_ratio(sc), sc.P_J_max))
        u_min = K / (sc.P_S_max * L**2)
        d_w = np.linalg.norm(q[1:sc.N1 + 1] - self.q_W, axis=1)
        u_l = np.maximum((d_w + self.r_W) ** 2 + self.H2, u_min)
        gamma = K * sc.beta0 / ((P_J_bar * sc.psi + sc.sigma2) * L**4)
        x = u_l * nu_l
        rate_l = np.log1p(gamma / x)
        v["u_min"] = u_min
        v["r1_u"] = -gamma / (u_l * (x + gamma))
        v["r1_nu"] = -gamma / (nu_l * (x + gamma))
        v["c1"] = float(np.sum(rate_l + gamma / (x + gamma) * 2.0))

    def _set_held_phase1(self, design: Design, nu_l, gain_sw, P_J_bar) -> None:
        """P_S held: the paper's covert cone and the linearization C(n) of ``P3.3.3c``."""
        sc, v, L = self.scenario, self.values, LENGTH_UNIT
        P_S = np.asarray(design.P_S, dtype=float)
        with np.errstate(divide="ignore"):
            budget = np.where(P_S > 0, model.scenario_covert_ratio(sc) * sc.beta0 * sc.P_J_max
                              / (gain_sw * np.where(P_S > 0, P_S, 1.0)), np.inf)
        # (|q - q̂_W| + r_W)² + H² <= budget (m²)  ->  |q - q̂_W| <= sqrt(budget - H²) - r_W
        radius = np.sqrt(np.maximum(budget - sc.H**2, 0.0)) / L - self.r_W
        radius = np.where(np.isfinite(radius), radius * (1 - MARGIN) - COVERT_ABS_MARGIN, NO_COVERT_LIMIT)
        v["covert_radius"] = np.maximum(radius, 0.0)
        g1 = P_S * sc.beta0 / ((P_J_bar * sc.psi + sc.sigma2) * L**2)
        v["g1"] = g1
        v["w_nu"] = 1.0 / nu_l
        v["c1"] = float(np.sum(1.0 - np.log(nu_l)))

    # ------------------------------------------------------------------ solve
    def step(self, design: Design, phi: float) -> TrajectoryStep:
        """One SCA step from ``design`` at Dinkelbach value ``phi``; retries other settings."""
        self._set_parameters(design, phi)
        statuses: list[str] = []
        solver_time = 0.0
        sc = self.scenario
        if self.direct is None:
            assign_values(self.params, self.values)
        attempts = attempt_settings(sc.N)
        for attempt, settings in enumerate(attempts):
            status, inner, seconds = (self._solve_direct(settings) if self.direct is not None
                                      else self._solve_cvxpy(settings))
            solver_time += seconds
            statuses.append(status)
            # Clarabel's reduced-accuracy answer ("almost solved") is a usable candidate: the AO
            # accepts a step only after checking its feasibility and φ exactly, and such answers
            # were measured equal to a stricter retry's to 1e-4 bit/s/J (retrying cost a solve)
            if status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
                waypoints = np.vstack([sc.point("q_I"), inner * LENGTH_UNIT, sc.point("q_F")])
                return TrajectoryStep(waypoints, status, statuses, solver_time, attempt)
        return TrajectoryStep(None, statuses[-1], statuses, solver_time, len(attempts) - 1)

    def _solve_direct(self, settings: dict) -> tuple[str, np.ndarray | None, float]:
        """One attempt through :class:`DirectClarabel`: status, inner waypoints (scaled), the
        time inside Clarabel (its setup and solve), s."""
        solution = self.direct.solve(self.values, settings)
        inner = solution.values["inner"] if solution.values is not None else None
        return solution.status, inner, solution.clarabel_time

    def _solve_cvxpy(self, settings: dict) -> tuple[str, np.ndarray | None, float]:
        """One attempt through cvxpy's ``solve``, re-canonicalized (the reference path)."""
        settings = dict(settings)
        solver = settings.pop("solver", cp.CLARABEL)
        try:
            with warnings.catch_warnings():
                # an inaccurate solution is still a candidate; no need to warn
                warnings.simplefilter("ignore", UserWarning)
                # warm_start=False: cvxpy otherwise re-uses the cached Clarabel object via
                # update(), which keeps the previous attempt's settings (a retry's looser
                # tolerances leak into later solves) and has failed where a fresh solver
                # succeeds on the same data; Clarabel cannot be warm-started anyway.
                self.problem.solve(solver=solver, ignore_dpp=self.compile_mode == "rebuild",
                                   warm_start=False, canon_backend=CANON_BACKEND, **settings)
            status = self.problem.status
        except cp.error.SolverError:  # Clarabel's InsufficientProgress and the like
            status = f"solver_error ({solver})"
        stats = self.problem.solver_stats
        seconds = float(stats.solve_time) if stats is not None and stats.solve_time else 0.0
        inner = self.variables["inner"].value
        return status, inner, seconds
