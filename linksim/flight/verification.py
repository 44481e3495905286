"""Flight verification: did the flown path keep the plan's schedule and its guarantees?

Input: the plan, its :class:`~linksim.flight.mission_builder.FlightProfile`, the estimated
flown track (:mod:`linksim.flight.estimation`, plan coordinates, vehicle time in s), the
schedule start t0 on the vehicle's clock, and the battery's energy counter. Output: per-slot
rows and a list of checks, each PASS / FAIL / INCONCLUSIVE against a stated tolerance
(:class:`FlightTolerances`).

**Slot instants.** The planner evaluates slot n (1..N) with the relay at q[n], the end of
segment n, reached at t_n = Σ_{k<=n} δk. The flown position of slot n is the track at
t0 + t_n; its altitude is the flown altitude there (not the plan's H).

**Checks** (``requirement`` names follow docs/interfaces.md):

- ``tracking``: horizontal distance |p(t0+t_n) - q[n]| <= ``position_m`` and altitude error
  |z - H| <= ``altitude_m`` in every slot.
- ``timing``: how late the relay is at each slot instant, the along-track error
  -(p_n - q[n]) · u_n over the planned speed v_n (u_n = segment n's direction; a closest-approach
  time is ambiguous because optimized paths revisit points), |lag| <= ``timing_s`` in every
  slot. Cross-track errors are the tracking check's.
- ``schedule`` (requirement ``timing``): when each slot's USER_1 item took effect on the
  vehicle (mission mode: as the vehicle reports it; offboard: when the bridge sent it) minus
  the slot's planned start t0 + t_{n-1}, |error| <= ``timing_s``; slots never reported make
  the check INCONCLUSIVE (unless a reported one FAILs).
- ``speed``: flown segment speed |p_n - p_{n-1}| / δk <= V_max (1 + ``speed_rtol``)
  (``P1f``/``P1g`` on the flown slot positions).
- ``endpoint``: |p(t0) - q_I|, |p(t0+T) - q_F| and the landing point's distance to q_F are each
  <= ``endpoint_m``.
- ``energy``: battery energy drawn over [t0, t0+T] (BATTERY_STATUS ``energy_consumed``,
  hJ) against the plan's E_sum under ``energy_model`` (the model the vehicle's power draw
  follows), |relative error| <= ``energy_rtol``. INCONCLUSIVE when the battery reports no
  energy or does not cover the window.
- ``covertness``: the robust covert constraint ``P2b`` re-evaluated at the flown positions and
  altitudes with the planner's model: the effective tolerance
  ε_flown(n) = P_S(n) |h̄_SW^sec|² / (P̂ |h_RW^sec(p_n)|²) = 1 - DEP_lower(n) must stay
  <= ε (1 + ``covert_rtol``) in every phase-1 slot. Moving the relay away from the warden weakens
  the jamming it receives, so a plan with P_S at its covert cap has no slack: the tolerance is
  what a few metres of tracking error may cost (documented in README, default 5 % of ε).
- ``secrecy``: the phase-2 secrecy rate ((1-α)/N2) Σ [R2^sec(n)]^+ re-evaluated at the flown
  positions must be >= the planned value (1 - ``secrecy_rtol``).
- ``rate_avg``: R̄ re-evaluated at the flown positions (``Averatelowerbound``, both phases)
  must be >= the planned R̄ (1 - ``secrecy_rtol``).

The covertness, secrecy and rate checks use :mod:`planner.model` — the planner's own bound
functions — on purpose: the question is whether the flown path still satisfies the planner's
constraints, not whether the model is right (that is the Monte-Carlo verifier's question).
Margins are positive when a check passes, in ``margin_unit`` when the entry has one (relative
margins of energy and rates) and otherwise in ``unit``, the unit of ``value``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from planner import model
from planner.design import design_energy
from planner.io import finite_or_none

PASS, FAIL, INCONCLUSIVE = "PASS", "FAIL", "INCONCLUSIVE"


@dataclass(frozen=True)
class FlightTolerances:
    """What the flown path may deviate from the plan before a check fails (units in the name)."""

    position_m: float = 5.0
    altitude_m: float = 2.0
    timing_s: float = 0.5
    speed_rtol: float = 0.05
    endpoint_m: float = 5.0
    energy_rtol: float = 0.05
    energy_model: str = "exact"
    covert_rtol: float = 0.05
    secrecy_rtol: float = 0.02

    def __post_init__(self):
        for name, value in asdict(self).items():
            if name == "energy_model":
                if value not in ("paper", "exact"):
                    raise ValueError(f"tolerances: energy_model must be 'paper' or 'exact', got {value!r}")
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) or value < 0:
                raise ValueError(f"tolerances: {name} must be a finite number >= 0, got {value!r}")

    def as_dict(self) -> dict:
        return asdict(self)


def overall_verdict(checks) -> str:
    """FAIL if any check fails, else INCONCLUSIVE if any is, else PASS (docs/interfaces.md)."""
    verdicts = {c["verdict"] for c in checks}
    if FAIL in verdicts:
        return FAIL
    if INCONCLUSIVE in verdicts:
        return INCONCLUSIVE
    return PASS


def _check(id_, requirement, verdict, worst_slot, margin, message, **extra) -> dict:
    out = {"id": id_, "requirement": requirement, "verdict": verdict,
           "worst_slot": None if worst_slot is None else int(worst_slot),
           "margin": None if margin is None or not np.isfinite(margin) else float(margin),
           "message": message}
    out.update(extra)
    return out


def along_track_lag(positions_xy, waypoints, directions, speeds, min_speed: float = 0.5) -> np.ndarray:
    """How late (s, positive) the relay is at each slot instant: the along-track error
    -(p_n - q[n]) · u_n divided by the planned speed v_n; NaN where v_n < ``min_speed`` m/s
    (a near-hover segment has no meaningful along-track time)."""
    along = np.einsum("ij,ij->i", np.asarray(positions_xy) - np.asarray(waypoints), directions)
    speeds = np.asarray(speeds, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(speeds >= min_speed, -along / speeds, np.nan)


def energy_between(times, energy_J, t_start: float, t_end: float) -> float | None:
    """Energy drawn between two times from a cumulative counter (linear interpolation), J;
    None if the samples do not cover [t_start, t_end]."""
    times = np.asarray(times, dtype=float)
    energy = np.asarray(energy_J, dtype=float)
    if len(times) < 2 or times[0] > t_start or times[-1] < t_end:
        return None
    return float(np.interp(t_end, times, energy) - np.interp(t_start, times, energy))


@dataclass(frozen=True)
class FlownSlots:
    """The flown slot positions and what the planner's model says of them."""

    times: np.ndarray  # (N,) vehicle time of slot instants t0 + t_n, s
    positions: np.ndarray  # (N, 3) flown position at the slot instants, m
    start: np.ndarray  # (3,) flown position at t0, m
    end: np.ndarray  # (3,) flown position at t0 + T, m


def flown_slots(track, profile, t0: float) -> FlownSlots:
    """Sample the track at the slot instants t0 + t_n, n = 1..N."""
    times = t0 + profile.arrival_times[1:]
    pos, _ = track.at(times)
    start, _ = track.at(t0)
    end, _ = track.at(t0 + profile.T)
    return FlownSlots(times=times, positions=pos, start=start, end=end)


def model_along(scenario, design, positions) -> dict:
    """The planner's per-slot bounds at flown slot ``positions`` (N, 3) (altitudes included).

    Returns eps_flown, dep_lower, covert_cap (phase 1), R1, R2 and R̄ flown.
    """
    sc = scenario
    q1, h1 = positions[:sc.N1, :2], positions[:sc.N1, 2]
    q2, h2 = positions[sc.N1:, :2], positions[sc.N1:, 2]
    SW = float(model.robust_source_warden_gain(sc.q_S, sc.q_W, sc.r_W, sc.beta0, sc.eta))
    RW = model.robust_relay_warden_gain(q1, sc.q_W, sc.r_W, h1, sc.beta0)
    SR = model.air_to_ground_gain(q1, sc.q_S, h1, sc.beta0)
    RD = model.air_to_ground_gain(q2, sc.q_D, h2, sc.beta0)
    RE = model.robust_relay_eavesdropper_gain(q2, sc.q_E, sc.r_E, h2, sc.beta0)
    P_J_bar = model.jamming_power_in_rate(sc.P_J_max, sc.jam_in_rate)
    R1 = model.phase1_rate_lower_bound(design.P_S, SR, P_J_bar, sc.psi, sc.sigma2, sc.B)
    R2 = model.phase2_secrecy_rate_lower_bound(design.P_R, RD, RE, sc.sigma2, sc.B)
    dep = model.detection_error_probability(design.P_S, SW, RW, sc.P_J_max)
    eps_flown = np.asarray(design.P_S, dtype=float) * SW / (sc.P_J_max * RW)
    return {
        "eps_flown": eps_flown,
        "dep_lower": dep,
        "covert_cap": model.covert_power_cap(SW, RW, sc.eps, sc.P_J_max),
        "R1": R1, "R2": R2,
        "rate_avg": float(model.average_rate_lower_bound(design.alpha, R1, R2)),
        "phase2_rate": float((1.0 - design.alpha) * np.maximum(R2, 0.0).mean()),
    }


def verify_flight(plan, profile, track, t0: float, *, battery_times=None, battery_energy_J=None,
                  landing_position=None, slot_command_times=None,
                  tolerances: FlightTolerances = FlightTolerances()) -> dict:
    """Per-slot rows, checks and the overall verdict of one flight (see the module docstring).

    ``track`` is a :class:`~linksim.flight.estimation.TrackEstimate` on the vehicle clock,
    ``t0`` the schedule start on that clock, ``battery_*`` the cumulative energy counter,
    ``landing_position`` (3,) where the vehicle came to rest (None: not reported),
    ``slot_command_times`` (N,) the vehicle time at which slot n's USER_1 item took effect
    (NaN where not reported; None: no reports at all).
    """
    tol = tolerances
    sc, design = plan.scenario, plan.design
    N, N1 = sc.N, sc.N1
    checks: list[dict] = []
    if not track.covers(t0, t0 + profile.T):
        span = f"[{track.t[0]:.2f}, {track.t[-1]:.2f}] s" if len(track.t) else "nothing"
        msg = (f"telemetry covers {span}, the schedule needs [{t0:.2f}, {t0 + profile.T:.2f}] s")
        for cid, req in (("tracking", "tracking"), ("timing", "timing"), ("schedule", "timing"),
                         ("speed", "speed"), ("endpoint", "endpoint"), ("energy", "energy"),
                         ("covertness", "covertness"), ("secrecy", "secrecy"), ("rate_avg", "rate_avg")):
            checks.append(_check(cid, req, INCONCLUSIVE, None, None, msg))
        return {"slots": [], "checks": checks, "overall": overall_verdict(checks), "flown": {}}

    slots = flown_slots(track, profile, t0)
    q = profile.waypoints
    horiz_err = np.linalg.norm(slots.positions[:, :2] - q[1:], axis=1)
    alt_err = np.abs(slots.positions[:, 2] - profile.altitude)
    timing_err = along_track_lag(slots.positions[:, :2], q[1:], profile.segment_directions(),
                                 profile.speeds)
    flown_xy = np.vstack([slots.start[:2], slots.positions[:, :2]])
    flown_speed = np.linalg.norm(np.diff(flown_xy, axis=0), axis=1) / profile.durations
    planned = plan.evaluation()
    flown = model_along(sc, design, slots.positions)

    # tracking
    k_h, k_a = int(np.argmax(horiz_err)), int(np.argmax(alt_err))
    margin = min(tol.position_m - horiz_err[k_h], tol.altitude_m - alt_err[k_a])
    ok = horiz_err[k_h] <= tol.position_m and alt_err[k_a] <= tol.altitude_m
    worst = k_h + 1 if tol.position_m - horiz_err[k_h] <= tol.altitude_m - alt_err[k_a] else k_a + 1
    checks.append(_check(
        "tracking", "tracking", PASS if ok else FAIL, worst, margin,
        f"largest horizontal error {horiz_err[k_h]:.2f} m (slot {k_h + 1}, tolerance "
        f"{tol.position_m:g} m), largest altitude error {alt_err[k_a]:.2f} m (slot {k_a + 1}, "
        f"tolerance {tol.altitude_m:g} m)",
        value=float(horiz_err[k_h]), tolerance=tol.position_m, unit="m"))

    # timing
    timed = np.flatnonzero(np.isfinite(timing_err))
    if len(timed) == 0:
        checks.append(_check("timing", "timing", INCONCLUSIVE, None, None,
                             "every segment is near hover: no along-track timing is defined"))
    else:
        k = int(timed[np.argmax(np.abs(timing_err[timed]))])
        checks.append(_check(
            "timing", "timing", PASS if abs(timing_err[k]) <= tol.timing_s else FAIL, k + 1,
            tol.timing_s - abs(timing_err[k]),
            f"largest along-track timing error {timing_err[k]:+.3f} s at slot {k + 1} "
            f"(positive = late; tolerance {tol.timing_s:g} s)",
            value=float(timing_err[k]), tolerance=tol.timing_s, unit="s"))

    # schedule: when each slot's powers took effect
    if slot_command_times is None:
        checks.append(_check("schedule", "timing", INCONCLUSIVE, None, None,
                             "the vehicle reported no slot (USER_1) item execution times"))
    else:
        cmd_err = np.asarray(slot_command_times, dtype=float) - t0 - profile.arrival_times[:-1]
        known = np.flatnonzero(np.isfinite(cmd_err))
        if len(known) == 0:
            checks.append(_check("schedule", "timing", INCONCLUSIVE, None, None,
                                 "the vehicle reported no slot (USER_1) item execution times"))
        else:
            k = int(known[np.argmax(np.abs(cmd_err[known]))])
            missing = N - len(known)
            # a report lost on the link is not evidence of a late slot: unverified, not failed
            verdict = FAIL if abs(cmd_err[k]) > tol.timing_s else (INCONCLUSIVE if missing else PASS)
            note = f"; {missing} slot(s) never reported" if missing else ""
            checks.append(_check(
                "schedule", "timing", verdict, k + 1, tol.timing_s - abs(cmd_err[k]),
                f"slot powers took effect within {abs(cmd_err[k]):.3f} s of each slot start (worst "
                f"slot {k + 1}, {cmd_err[k]:+.3f} s; phase switch at slot {N1 + 1}: "
                f"{cmd_err[N1]:+.3f} s; tolerance {tol.timing_s:g} s){note}"
                if np.isfinite(cmd_err[N1]) else
                f"worst slot-start error {cmd_err[k]:+.3f} s at slot {k + 1} (tolerance {tol.timing_s:g} s){note}",
                value=float(cmd_err[k]), tolerance=tol.timing_s, unit="s"))

    # speed
    limit = sc.V_max * (1 + tol.speed_rtol)
    k = int(np.argmax(flown_speed))
    checks.append(_check(
        "speed", "speed", PASS if flown_speed[k] <= limit else FAIL, k + 1,
        limit - flown_speed[k],
        f"fastest flown segment {flown_speed[k]:.2f} m/s (segment {k + 1}; V_max = "
        f"{sc.V_max:g} m/s, tolerance {tol.speed_rtol:.0%})",
        value=float(flown_speed[k]), tolerance=float(limit), unit="m/s"))

    # endpoint
    d_start = float(np.linalg.norm(slots.start[:2] - q[0]))
    d_end = float(np.linalg.norm(slots.end[:2] - q[-1]))
    parts = [f"start {d_start:.2f} m from q_I", f"schedule end {d_end:.2f} m from q_F"]
    dists = [d_start, d_end]
    if landing_position is not None:
        d_land = float(np.linalg.norm(np.asarray(landing_position)[:2] - q[-1]))
        dists.append(d_land)
        parts.append(f"landed {d_land:.2f} m from q_F")
    worst_d = max(dists)
    checks.append(_check(
        "endpoint", "endpoint", PASS if worst_d <= tol.endpoint_m else FAIL,
        N if d_end == worst_d else (1 if d_start == worst_d else None), tol.endpoint_m - worst_d,
        ", ".join(parts) + f" (tolerance {tol.endpoint_m:g} m)"
        + ("" if landing_position is not None else "; landing point not reported"),
        value=worst_d, tolerance=tol.endpoint_m, unit="m"))

    # energy
    E_ref = design_energy(sc, design.waypoints, design.alpha, tol.energy_model)
    E_flown = None
    if battery_times is not None and battery_energy_J is not None:
        E_flown = energy_between(battery_times, battery_energy_J, t0, t0 + profile.T)
    if E_flown is None:
        checks.append(_check("energy", "energy", INCONCLUSIVE, None, None,
                             "the battery reported no energy counter over the schedule window"))
    else:
        rel = (E_flown - E_ref) / E_ref
        checks.append(_check(
            "energy", "energy", PASS if abs(rel) <= tol.energy_rtol else FAIL, None,
            tol.energy_rtol - abs(rel),
            f"battery drew {E_flown:.0f} J over the schedule, the plan's E_sum ({tol.energy_model} "
            f"model) is {E_ref:.0f} J: {rel:+.2%} (tolerance {tol.energy_rtol:.0%})",
            value=float(E_flown), tolerance=tol.energy_rtol, unit="J", margin_unit="relative",
            reference=float(E_ref)))

    # covertness (phase 1)
    ratio = flown["eps_flown"] / sc.eps
    k = int(np.argmax(ratio))
    limit = 1 + tol.covert_rtol
    checks.append(_check(
        "covertness", "covertness", PASS if ratio[k] <= limit else FAIL, k + 1, limit - ratio[k],
        f"robust covert constraint at the flown positions: worst slot {k + 1} has "
        f"1 - DEP = {flown['eps_flown'][k]:.5g} = {ratio[k]:.4f} ε (planned "
        f"{(1 - planned.dep_lower[k]) / sc.eps:.4f} ε; tolerance {limit:.4f} ε)",
        value=float(ratio[k]), tolerance=float(limit), unit="ε", warden="robust-radiometer"))

    # secrecy (phase 2) and R̄
    planned_phase2 = float((1 - design.alpha) * np.maximum(planned.R2, 0.0).mean())
    drop = planned.R2 - flown["R2"]
    k = int(np.argmax(drop))
    rel = flown["phase2_rate"] / planned_phase2 - 1 if planned_phase2 > 0 else 0.0
    checks.append(_check(
        "secrecy", "secrecy", PASS if rel >= -tol.secrecy_rtol else FAIL, N1 + k + 1,
        rel + tol.secrecy_rtol,
        f"phase-2 secrecy rate at the flown positions {flown['phase2_rate'] / 1e6:.4f} Mbit/s vs "
        f"planned {planned_phase2 / 1e6:.4f} Mbit/s ({rel:+.2%}; tolerance -{tol.secrecy_rtol:.0%}); "
        f"largest per-slot drop in slot {N1 + k + 1}",
        value=float(flown["phase2_rate"]), tolerance=tol.secrecy_rtol, unit="bit/s", margin_unit="relative"))
    rel = flown["rate_avg"] / planned.rate_avg - 1 if planned.rate_avg > 0 else 0.0
    phase1_term = float(design.alpha * flown["R1"].mean())
    if phase1_term <= flown["phase2_rate"]:  # R̄ is bound by phase 1
        worst = int(np.argmax(planned.R1 - flown["R1"])) + 1
    else:
        worst = N1 + k + 1
    checks.append(_check(
        "rate_avg", "rate_avg", PASS if rel >= -tol.secrecy_rtol else FAIL, worst,
        rel + tol.secrecy_rtol,
        f"R̄ at the flown positions {flown['rate_avg'] / 1e6:.4f} Mbit/s vs planned "
        f"{planned.rate_avg / 1e6:.4f} Mbit/s ({rel:+.2%}; tolerance -{tol.secrecy_rtol:.0%})",
        value=float(flown["rate_avg"]), tolerance=tol.secrecy_rtol, unit="bit/s", margin_unit="relative"))

    rows = []
    for n in range(1, N + 1):
        i = n - 1
        row = {
            "slot": n, "phase": 1 if n <= N1 else 2,
            "planned_time_s": float(profile.arrival_times[n]),
            "planned_xy": [float(v) for v in q[n]],
            "flown_xyz": [float(v) for v in slots.positions[i]],
            "position_error_m": float(horiz_err[i]), "altitude_error_m": float(alt_err[i]),
            "timing_error_s": None if not np.isfinite(timing_err[i]) else float(timing_err[i]),
            "slot_start_error_s": None if slot_command_times is None or not np.isfinite(slot_command_times[i])
            else float(slot_command_times[i] - t0 - profile.arrival_times[i]),
            "planned_speed": float(profile.speeds[i]), "flown_speed": float(flown_speed[i]),
        }
        if n <= N1:
            row.update({"P_S": float(design.P_S[i]), "eps_flown": float(flown["eps_flown"][i]),
                        "dep_lower_flown": float(flown["dep_lower"][i]),
                        "dep_lower_planned": float(planned.dep_lower[i]),
                        "covert_cap_flown": float(flown["covert_cap"][i]),
                        "R1_flown": float(flown["R1"][i]), "R1_planned": float(planned.R1[i])})
        else:
            j = n - N1 - 1
            row.update({"P_R": float(design.P_R[j]), "R2_flown": float(flown["R2"][j]),
                        "R2_planned": float(planned.R2[j])})
        rows.append(row)
    summary = {
        "rate_avg": flown["rate_avg"], "rate_avg_planned": planned.rate_avg,
        "energy_J": E_flown, "energy_planned_J": float(E_ref),
        "energy_planned_paper_J": finite_or_none(planned.energy_paper),
        "energy_planned_exact_J": planned.energy_exact,
        "cse": (flown["rate_avg"] / E_flown) if E_flown else None, "cse_planned": planned.cse,
        "max_position_error_m": float(horiz_err.max()), "rms_position_error_m":
            float(np.sqrt(np.mean(horiz_err**2))),
        "max_timing_error_s": float(np.nanmax(np.abs(timing_err))) if np.any(np.isfinite(timing_err)) else None,
        "start_xyz": [float(v) for v in slots.start], "end_xyz": [float(v) for v in slots.end],
    }
    return {"slots": rows, "checks": checks, "overall": overall_verdict(checks), "flown": summary}
