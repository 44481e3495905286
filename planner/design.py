"""A design (α, trajectory, powers), its exact evaluation and its feasibility.

This is where the model functions meet a scenario: every solver and the plan file evaluate a
design through :func:`evaluate`, and every feasibility claim goes through :func:`violations`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from enum import Enum

import numpy as np

from planner import model
from planner.scenario import Scenario

#: Relative slack of the feasibility checks: solver output is accurate to ~1e-9, not to the ulp.
FEASIBILITY_RTOL = 1e-9
#: Absolute tolerance on the take-off and landing points, m.
ENDPOINT_ATOL = 1e-6


def _frozen(array) -> np.ndarray:
    out = np.array(array, dtype=float)
    out.setflags(write=False)
    return out


@dataclass(frozen=True)
class Design:
    """Decision variables of ``P1``: α, waypoints q[0..N] (m), P_S (N1, W), P_R (N2, W)."""

    alpha: float
    waypoints: np.ndarray
    P_S: np.ndarray
    P_R: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "alpha", float(self.alpha))
        for name in ("waypoints", "P_S", "P_R"):
            object.__setattr__(self, name, _frozen(getattr(self, name)))

    def with_(self, **changes) -> "Design":
        """A copy with ``changes`` applied (validated as a new design)."""
        return replace(self, **changes)


@dataclass(frozen=True)
class Gains:
    """Per-slot channel gains of a trajectory (docs/model.md §2); phase-1 arrays have N1 entries."""

    SR: np.ndarray  # |h_SR(n)|², n <= N1 (the relay at its farthest within r_R)
    RW_robust: np.ndarray  # |h_RW^sec(n)|², n <= N1
    RD: np.ndarray  # |h_RD(n)|², n > N1 (the relay at its farthest within r_R)
    RE_robust: np.ndarray  # |ĥ_RE(n)|², n > N1
    SW_robust: float  # |h̄_SW^sec|²


def slot_gains(scenario: Scenario, waypoints, altitudes=None, relay_error=None) -> Gains:
    """The robust gains the planner uses, at slot positions q[1..N] of ``waypoints`` q[0..N] (m).

    ``altitudes`` (N,) gives the relay's altitude per slot, m (a flown path); None: H everywhere.
    ``relay_error`` is the radius r_R of the relay's own position disk around each waypoint, m
    (docs/model.md §13); None: the scenario's r_R. Pass 0 for positions that are known, e.g.
    a flown path's measured positions.
    """
    q = np.asarray(waypoints, dtype=float)
    sc = scenario
    N1 = sc.N1
    r_R = sc.r_R if relay_error is None else float(relay_error)
    h = np.full(sc.N, sc.H) if altitudes is None else np.asarray(altitudes, dtype=float)
    q1, q2, h1, h2 = q[1:N1 + 1], q[N1 + 1:], h[:N1], h[N1:]
    return Gains(
        SR=model.robust_air_to_ground_gain(q1, sc.q_S, r_R, h1, sc.beta0),
        RW_robust=model.robust_relay_warden_gain(q1, sc.q_W, sc.r_W, h1, sc.beta0, r_R),
        RD=model.robust_air_to_ground_gain(q2, sc.q_D, r_R, h2, sc.beta0),
        RE_robust=model.robust_relay_eavesdropper_gain(q2, sc.q_E, sc.r_E, h2, sc.beta0, r_R),
        SW_robust=float(model.robust_source_warden_gain(sc.q_S, sc.q_W, sc.r_W, sc.beta0, sc.eta)),
    )


def robust_covert_cap(scenario: Scenario, gains: Gains) -> np.ndarray:
    """The largest P_S(n) the robust covert constraint ``P2b`` allows at ``gains``, W, against the
    scenario's design ratio λ_max (:func:`planner.model.scenario_covert_ratio`)."""
    return model.covert_power_cap(gains.SW_robust, gains.RW_robust, model.scenario_covert_ratio(scenario),
                                  scenario.P_J_max)


@dataclass(frozen=True)
class SlotBounds:
    """The planner's per-slot bounds of a design's powers at given gains."""

    R1: np.ndarray  # R1^sec(n), bit/s, N1 values
    R2: np.ndarray  # R2^sec(n), bit/s, N2 values (may be negative)
    detection_ratio: np.ndarray  # λ(n) = 1 - DEP lower bound, per phase-1 slot
    dep_lower: np.ndarray  # robust DEP lower bound per phase-1 slot
    covert_cap: np.ndarray  # robust covert power cap per phase-1 slot, W
    phase1_rate: float  # (α/N1) Σ R1^sec(n), bit/s
    phase2_rate: float  # ((1-α)/N2) Σ [R2^sec(n)]^+, bit/s

    @property
    def rate_avg(self) -> float:
        """R̄, the smaller phase term, bit/s (``Averatelowerbound``)."""
        return min(self.phase1_rate, self.phase2_rate)


def slot_bounds(scenario: Scenario, design: Design, gains: Gains) -> SlotBounds:
    """Rates, DEP and covert caps of ``design``'s powers and α at ``gains`` (docs/model.md §3, §4)."""
    sc = scenario
    P_J_bar = model.jamming_power_in_rate(sc.P_J_max, sc.jam_in_rate)
    R1 = model.phase1_rate_lower_bound(design.P_S, gains.SR, P_J_bar, sc.psi, sc.sigma2, sc.B)
    R2 = model.phase2_secrecy_rate_lower_bound(design.P_R, gains.RD, gains.RE_robust, sc.sigma2, sc.B)
    return SlotBounds(
        R1=R1, R2=R2,
        detection_ratio=model.detection_ratio(design.P_S, gains.SW_robust, gains.RW_robust, sc.P_J_max),
        dep_lower=model.detection_error_probability(design.P_S, gains.SW_robust, gains.RW_robust, sc.P_J_max),
        covert_cap=robust_covert_cap(sc, gains),
        phase1_rate=float(model.phase1_average_rate(design.alpha, R1)),
        phase2_rate=float(model.phase2_average_rate(design.alpha, R2)),
    )


def propulsion_constants(scenario: Scenario) -> dict[str, float]:
    """The rotary-wing constants of a scenario as keyword arguments for :mod:`planner.model.energy`."""
    return {k: getattr(scenario, k) for k in ("P0", "P1", "U_tip", "v0", "d0", "rho", "s", "A")}


def design_energy(scenario: Scenario, waypoints, alpha, energy_model: str) -> float:
    """E_sum of a trajectory flown with phase split α under ``energy_model``, J, with the power
    taken at each segment's air speed in the scenario's wind (docs/model.md §14)."""
    sc = scenario
    speeds = model.segment_air_speeds(waypoints, alpha, sc.T, sc.N1, sc.N2, sc.wind)
    durations = model.segment_durations(alpha, sc.T, sc.N1, sc.N2)
    return model.propulsion_energy(speeds, durations, energy_model, **propulsion_constants(sc))


@dataclass(frozen=True)
class Evaluation(SlotBounds):
    """Exact value of a design under the planner's (robust) model: its slot bounds at the
    planned positions, R̄ (``rate_avg``), both energies and φ."""

    energy: float  # E_sum under the planning energy model, J
    energy_paper: float
    energy_exact: float
    cse: float  # φ, bit/s/J
    bits_per_joule: float
    speeds: np.ndarray = field(repr=False)


def evaluate(scenario: Scenario, design: Design) -> Evaluation:
    """Evaluate φ and every per-slot bound of ``design`` exactly (docs/model.md §2–§6)."""
    sc = scenario
    bounds = slot_bounds(sc, design, slot_gains(sc, design.waypoints))
    energies = {m: design_energy(sc, design.waypoints, design.alpha, m) for m in ("paper", "exact")}
    energy = energies[sc.energy_model]
    return Evaluation(
        **vars(bounds), energy=energy, energy_paper=energies["paper"], energy_exact=energies["exact"],
        cse=float(model.covert_secure_energy_efficiency(bounds.rate_avg, energy)),
        bits_per_joule=float(model.bits_per_joule(bounds.rate_avg, sc.T, energy)),
        speeds=model.segment_speeds(design.waypoints, design.alpha, sc.T, sc.N1, sc.N2),
    )


def efficiency(scenario: Scenario, design: Design) -> float:
    """φ = R̄ / E_sum of ``design`` under the scenario's energy model, bit/s/J: what
    :func:`evaluate` gives as ``cse``, without the per-slot bounds and the other energy model
    (the AO compares candidates by this alone)."""
    sc = scenario
    bounds = slot_bounds(sc, design, slot_gains(sc, design.waypoints))
    energy = design_energy(sc, design.waypoints, design.alpha, sc.energy_model)
    return float(model.covert_secure_energy_efficiency(bounds.rate_avg, energy))


class Requirement(Enum):
    """What a violated constraint of ``P2`` is about (the vocabulary of docs/interfaces.md, plus
    ``acceleration``, ``power`` and ``design`` for a_max, the power bounds and a malformed design)."""

    DESIGN = "design"
    ENDPOINT = "endpoint"
    SPEED = "speed"
    ACCELERATION = "acceleration"
    POWER = "power"
    COVERTNESS = "covertness"
    ENERGY = "energy"


@dataclass(frozen=True)
class Violation:
    """One broken constraint: its :class:`Requirement` and a readable line (``str()`` of it)."""

    requirement: Requirement
    message: str

    def __str__(self) -> str:
        return self.message


#: The requirements of the flight limits (what the closest-flyable projection can restore).
FLIGHT_LIMITS = frozenset({Requirement.SPEED, Requirement.ACCELERATION})


def _malformed(scenario: Scenario, design: Design) -> list[Violation]:
    """Wrong shapes, then non-finite values and α outside (0, 1) (``P1h``)."""
    sc = scenario
    shapes = {"waypoints": (design.waypoints.shape, (sc.N + 1, 2)),
              "P_S": (design.P_S.shape, (sc.N1,)), "P_R": (design.P_R.shape, (sc.N2,))}
    out = [Violation(Requirement.DESIGN, f"{name}: shape {got}, expected {want}")
           for name, (got, want) in shapes.items() if got != want]
    if out:
        return out
    arrays = {"waypoints": design.waypoints, "P_S": design.P_S, "P_R": design.P_R}
    out = [Violation(Requirement.DESIGN, f"{name}: contains non-finite values")
           for name, arr in arrays.items() if not np.all(np.isfinite(arr))]
    if not np.isfinite(design.alpha) or not 0 < design.alpha < 1:
        out.append(Violation(Requirement.DESIGN, f"alpha: {design.alpha!r} not in (0, 1)"))
    return out


def _first_five(requirement: Requirement, bad, line, more: str) -> list[Violation]:
    """A violation for each of the first five indices in ``bad`` (``line(n)``), then one line
    ``more`` (formatted with the count of the rest) if there are more."""
    out = [Violation(requirement, line(n)) for n in bad[:5]]
    if len(bad) > 5:
        out.append(Violation(requirement, more.format(len(bad) - 5)))
    return out


def _flight_limit_violations(sc: Scenario, design: Design, rtol: float) -> list[Violation]:
    """Endpoints (``P1e``), speed per phase (``P1f``, ``P1g``) and ``a_max`` between segments."""
    out = []
    for label, idx, target in (("q[0] = q_I", 0, sc.q_I), ("q[N] = q_F", -1, sc.q_F)):
        err = float(np.linalg.norm(design.waypoints[idx] - np.asarray(target)))
        if err > ENDPOINT_ATOL:
            out.append(Violation(Requirement.ENDPOINT, f"endpoint {label} missed by {err:.3g} m"))
    speeds = model.segment_speeds(design.waypoints, design.alpha, sc.T, sc.N1, sc.N2)
    out += _first_five(Requirement.SPEED, np.flatnonzero(speeds > sc.V_max * (1 + rtol)),
                       lambda n: (f"speed: segment {n + 1} (phase {1 if n < sc.N1 else 2}) at "
                                  f"{speeds[n]:.6g} m/s > V_max = {sc.V_max:g}"),
                       "speed: {} more segments too fast")
    if sc.a_max is not None and sc.N > 1:
        acc = model.transition_accelerations(design.waypoints, design.alpha, sc.T, sc.N1, sc.N2)
        out += _first_five(Requirement.ACCELERATION, np.flatnonzero(acc > sc.a_max * (1 + rtol)),
                           lambda n: f"acceleration: waypoint {n + 1} needs {acc[n]:.6g} m/s² > a_max = {sc.a_max:g}",
                           "acceleration: {} more waypoints too sharp")
    return out


def _power_violations(sc: Scenario, design: Design, rtol: float) -> list[Violation]:
    """Power bounds (``P1c``, ``P1d``) and the robust covert constraint per slot (``P2b``)."""
    out = []
    for name, arr, cap in (("P_S", design.P_S, sc.P_S_max), ("P_R", design.P_R, sc.P_R_max)):
        low = np.flatnonzero(arr < 0)
        high = np.flatnonzero(arr > cap * (1 + rtol))
        if len(low):
            out.append(Violation(Requirement.POWER, f"{name}: negative in slot(s) {(low + 1).tolist()[:5]}"))
        if len(high):
            out.append(Violation(Requirement.POWER, f"{name}: above its maximum {cap:g} W in slot(s) "
                                                    f"{(high + 1).tolist()[:5]}"))
    cap = robust_covert_cap(sc, slot_gains(sc, design.waypoints))
    out += _first_five(Requirement.COVERTNESS, np.flatnonzero(design.P_S > cap * (1 + rtol)),
                       lambda n: f"covert (P2b): slot {n + 1} P_S = {design.P_S[n]:.6g} W > robust cap {cap[n]:.6g} W",
                       "covert (P2b): {} more slots over the cap")
    return out


def violations(scenario: Scenario, design: Design, rtol: float = FEASIBILITY_RTOL) -> list[Violation]:
    """Every constraint of ``P2`` the design breaks, one :class:`Violation` each (empty = feasible).

    Checks shapes, 0 < α < 1 (``P1h``), endpoints (``P1e``), speed per phase (``P1f``, ``P1g``),
    the acceleration limit ``a_max`` between segments (when set; not in the paper), power bounds
    (``P1c``, ``P1d``), the robust covert constraint per slot (``P2b``) and a finite energy under
    the planning model.
    """
    out = _malformed(scenario, design)
    if out:
        return out
    out = _flight_limit_violations(scenario, design, rtol) + _power_violations(scenario, design, rtol)
    energy = design_energy(scenario, design.waypoints, design.alpha, scenario.energy_model)
    if not np.isfinite(energy):
        out.append(Violation(Requirement.ENERGY,
                             f"energy: infinite under the '{scenario.energy_model}' model (a hovering segment)"))
    return out
