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

- ``tracking``: horizontal distance |p(t0+t_n) - q[n]| within the horizontal tolerance and
  altitude error |z - H| <= ``altitude_m`` in every slot. The horizontal tolerance is the plan's
  own relay error radius r_R when its scenario has r_R > 0 — its covert and secrecy claims hold
  for the relay anywhere within r_R of each waypoint, so a flight outside that disk is outside
  what the plan claims, and the check names the slots — and ``position_m`` for a plan with
  r_R = 0 (the paper's model, which claims nothing about the relay's own error).
- ``timing``: how late the relay is at each slot instant, the along-track error
  -(p_n - q[n]) · u_n over the planned speed v_n (u_n = segment n's direction; a closest-approach
  time is ambiguous because optimized paths revisit points), |lag| <= ``timing_s`` in every
  slot. Cross-track errors are the tracking check's. For a plan with r_R > 0 only the
  along-track error beyond r_R counts: the plan holds anywhere in that disk at the slot instant,
  and at a slow slot (1.85 m/s) 0.5 s is 0.9 m, less than a gust moves the relay.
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
  <= ε (1 + ``covert_rtol``) in every phase-1 slot, by default at zero tolerance (ε itself).
  Moving the relay away from the warden weakens the jamming it receives, so a plan with P_S at
  its covert cap and r_R = 0 has no slack against its own tracking error and fails here; a plan
  solved with r_R > 0 has that slack for any flown position within r_R.
- ``secrecy``: the phase-2 secrecy rate ((1-α)/N2) Σ [R2^sec(n)]^+ re-evaluated at the flown
  positions must be >= the planned value (1 - ``secrecy_rtol``).
- ``rate_avg``: R̄ re-evaluated at the flown positions (``Averatelowerbound``, both phases)
  must be >= the planned R̄ (1 - ``secrecy_rtol``).
- ``geofence``: no breach of the operating-area fence reported by the vehicle, and the smallest
  distance of the estimated track to the fence positive in every part of the flight
  (:func:`geofence_check`; judged over the whole flight, so it is decided even when a breach
  ended the flight before the schedule did). A flight without a fence has no such check.

The covertness, secrecy and rate checks use :mod:`planner.model` — the planner's own bound
functions — on purpose: the question is whether the flown path still satisfies the planner's
constraints, not whether the model is right (that is the Monte-Carlo verifier's question). At
the flown positions the relay's position is measured, so the bounds take no relay error disk
there (:func:`flown_gains`); the planned values they are compared with are the plan's own, with
its r_R.
Margins are positive when a check passes, in ``margin_unit`` when the entry has one (relative
margins of energy and rates) and otherwise in ``unit``, the unit of ``value``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict, model_validator

from planner import model
from planner.design import Evaluation, SlotBounds, design_energy, slot_bounds, slot_gains
from foundation.io import finite_or_none
from foundation.validation import require_finite
from foundation.verdicts import FAIL, INCONCLUSIVE, PASS, CheckEntry, check_dicts, combine

__all__ = ["FAIL", "INCONCLUSIVE", "PASS", "FlightTolerances", "along_track_lag", "energy_between",
           "geofence_check", "overall_verdict", "verify_flight"]


class FlightTolerances(BaseModel):
    """What the flown path may deviate from the plan before a check fails (units in the name)."""

    model_config = ConfigDict(frozen=True, extra="forbid", strict=True)

    position_m: float = 5.0  # horizontal tracking tolerance of a plan with r_R = 0; else r_R
    altitude_m: float = 2.0
    timing_s: float = 0.5
    speed_rtol: float = 0.05
    endpoint_m: float = 5.0
    energy_rtol: float = 0.05
    energy_model: str = "exact"
    covert_rtol: float = 0.0  # a covert claim holds at ε, not near it
    secrecy_rtol: float = 0.02

    @model_validator(mode="after")
    def _in_range(self) -> "FlightTolerances":
        values = self.model_dump()
        energy_model = values.pop("energy_model")
        if energy_model not in ("paper", "exact"):
            raise ValueError(f"tolerances: energy_model must be 'paper' or 'exact', got {energy_model!r}")
        require_finite(values, 0.0, prefix="tolerances: ")
        return self

    def as_dict(self) -> dict:
        return self.model_dump()


def overall_verdict(checks) -> str:
    """FAIL if any check fails, else INCONCLUSIVE if any is, else PASS (docs/interfaces.md);
    ``checks`` are check entries as documents store them."""
    return combine(c["verdict"] for c in checks)


def along_track_lag(positions_xy, waypoints, directions, speeds, min_speed: float = 0.5,
                    dead_band_m: float = 0.0) -> np.ndarray:
    """How late (s, positive) the relay is at each slot instant: the along-track error
    -(p_n - q[n]) · u_n divided by the planned speed v_n; NaN where v_n < ``min_speed`` m/s
    (a near-hover segment has no meaningful along-track time).

    ``dead_band_m``: along-track errors up to this many metres count as on time, and larger ones
    by their excess only. A plan designed for a relay position error r_R keeps every guarantee
    anywhere within r_R of q[n] at the slot instant, so an offset inside that disk is not
    lateness (the tracking check bounds it); beyond it, the lag is the time to reach the disk.
    """
    along = np.einsum("ij,ij->i", np.asarray(positions_xy) - np.asarray(waypoints), directions)
    if dead_band_m > 0:
        along = np.sign(along) * np.maximum(np.abs(along) - dead_band_m, 0.0)
    speeds = np.asarray(speeds, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(speeds >= min_speed, -along / speeds, np.nan)


@dataclass(frozen=True)
class HorizontalTolerance:
    """How far (m) the flown relay may be from q[n] horizontally, and why."""

    limit_m: float
    relay_error_radius: bool  # True: the plan's r_R; False: the tolerance position_m

    @property
    def source(self) -> str:
        """``"r_R"`` or ``"position_m"``: which setting the limit is."""
        return "r_R" if self.relay_error_radius else "position_m"

    def describe(self) -> str:
        return (f"the plan's relay error radius r_R = {self.limit_m:g} m" if self.relay_error_radius
                else f"tolerance {self.limit_m:g} m")


def horizontal_tolerance(scenario, tolerances: FlightTolerances) -> HorizontalTolerance:
    """The plan's r_R when its scenario has r_R > 0, else ``position_m`` (module docstring)."""
    r_R = float(scenario.r_R)
    if r_R > 0:
        return HorizontalTolerance(r_R, True)
    return HorizontalTolerance(tolerances.position_m, False)


def flown_gains(scenario, flown_xy, altitudes):
    """The planner's robust gains at flown slot positions ``flown_xy`` (N+1, 2) m and altitudes
    (N,) m, with the warden's and eavesdropper's disks but none around the relay: its flown
    position is measured (``relay_error`` 0, not the plan's r_R)."""
    return slot_gains(scenario, flown_xy, altitudes, relay_error=0.0)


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


@dataclass(frozen=True)
class FlownPath:
    """What the checks compare: the flown slot positions against the plan, and the planner's
    per-slot bounds at the flown positions and altitudes (``flown``) and at the plan's (``planned``)."""

    plan: object  # planner.plan.Plan
    profile: object  # linksim.flight.mission_builder.FlightProfile
    tolerances: FlightTolerances
    t0: float
    slots: FlownSlots
    horizontal_error: np.ndarray  # (N,) m
    altitude_error: np.ndarray  # (N,) m
    timing_error: np.ndarray  # (N,) s, NaN near hover
    flown_speed: np.ndarray  # (N,) m/s
    planned: Evaluation
    flown: SlotBounds
    horizontal: HorizontalTolerance


def measure_flown_path(plan, profile, track, t0: float, tolerances: FlightTolerances) -> FlownPath:
    """Sample the track at the slot instants and evaluate the planner's model along it."""
    sc, design = plan.scenario, plan.design
    slots = flown_slots(track, profile, t0)
    q = profile.waypoints
    flown_xy = np.vstack([slots.start[:2], slots.positions[:, :2]])
    return FlownPath(
        plan=plan, profile=profile, tolerances=tolerances, t0=t0, slots=slots,
        horizontal_error=np.linalg.norm(slots.positions[:, :2] - q[1:], axis=1),
        altitude_error=np.abs(slots.positions[:, 2] - profile.altitude),
        timing_error=along_track_lag(slots.positions[:, :2], q[1:], profile.segment_directions(),
                                     profile.speeds, dead_band_m=float(sc.r_R)),
        flown_speed=model.segment_speeds(flown_xy, design.alpha, sc.T, sc.N1, sc.N2),
        planned=plan.evaluation(),
        flown=slot_bounds(sc, design, flown_gains(sc, flown_xy, slots.positions[:, 2])),
        horizontal=horizontal_tolerance(sc, tolerances),
    )


def _slot_list(slots: np.ndarray, shown: int = 8) -> str:
    """Slot numbers (1-based, from 0-based indices) as a short list: "12, 13, 40 and 5 more"."""
    names = ", ".join(str(int(k) + 1) for k in slots[:shown])
    return names + (f" and {len(slots) - shown} more" if len(slots) > shown else "")


def tracking_check(f: FlownPath) -> CheckEntry:
    """Horizontal errors at every slot instant within the horizontal tolerance (the plan's r_R,
    or ``position_m`` when r_R = 0), altitude errors within ``altitude_m``; a failure names the
    slots outside."""
    tol, horiz, horiz_err, alt_err = f.tolerances, f.horizontal, f.horizontal_error, f.altitude_error
    limit = horiz.limit_m
    k_h, k_a = int(np.argmax(horiz_err)), int(np.argmax(alt_err))
    margin = min(limit - horiz_err[k_h], tol.altitude_m - alt_err[k_a])
    outside = np.flatnonzero(horiz_err > limit)
    ok = len(outside) == 0 and alt_err[k_a] <= tol.altitude_m
    worst = k_h + 1 if limit - horiz_err[k_h] <= tol.altitude_m - alt_err[k_a] else k_a + 1
    where = (f"; {len(outside)} slot(s) outside {'r_R' if horiz.relay_error_radius else 'the tolerance'}: "
             f"{_slot_list(outside)}" if len(outside) else "")
    return CheckEntry(
        "tracking", "tracking", PASS if ok else FAIL, worst, margin,
        f"largest horizontal error {horiz_err[k_h]:.2f} m (slot {k_h + 1}, {horiz.describe()}){where}; "
        f"largest altitude error {alt_err[k_a]:.2f} m (slot {k_a + 1}, tolerance {tol.altitude_m:g} m)",
        {"value": float(horiz_err[k_h]), "tolerance": limit, "unit": "m",
         "tolerance_source": horiz.source,
         "slots_outside": [int(k) + 1 for k in outside]})


def timing_check(f: FlownPath) -> CheckEntry:
    """Along-track lag at every slot instant within ``timing_s`` (beyond the plan's r_R, when it
    has one: :func:`along_track_lag`)."""
    tol, timing_err = f.tolerances, f.timing_error
    timed = np.flatnonzero(np.isfinite(timing_err))
    if len(timed) == 0:
        return CheckEntry("timing", "timing", INCONCLUSIVE, None, None,
                          "every segment is near hover: no along-track timing is defined")
    k = int(timed[np.argmax(np.abs(timing_err[timed]))])
    return CheckEntry(
        "timing", "timing", PASS if abs(timing_err[k]) <= tol.timing_s else FAIL, k + 1,
        tol.timing_s - abs(timing_err[k]),
        f"largest along-track timing error {timing_err[k]:+.3f} s at slot {k + 1} "
        f"(positive = late{f'; beyond r_R = {f.plan.scenario.r_R:g} m' if f.plan.scenario.r_R > 0 else ''}; "
        f"tolerance {tol.timing_s:g} s)",
        {"value": float(timing_err[k]), "tolerance": tol.timing_s, "unit": "s"})


def slot_start_errors(f: FlownPath, slot_command_times) -> np.ndarray | None:
    """When each slot's USER_1 item took effect minus the slot's planned start, s (NaN: not reported)."""
    if slot_command_times is None:
        return None
    return np.asarray(slot_command_times, dtype=float) - f.t0 - f.profile.arrival_times[:-1]


def schedule_check(f: FlownPath, slot_command_times) -> CheckEntry:
    """Each slot's powers took effect within ``timing_s`` of its planned start."""
    tol, N, N1 = f.tolerances, f.plan.scenario.N, f.plan.scenario.N1
    cmd_err = slot_start_errors(f, slot_command_times)
    known = np.array([], dtype=int) if cmd_err is None else np.flatnonzero(np.isfinite(cmd_err))
    if len(known) == 0:
        return CheckEntry("schedule", "timing", INCONCLUSIVE, None, None,
                          "the vehicle reported no slot (USER_1) item execution times")
    k = int(known[np.argmax(np.abs(cmd_err[known]))])
    missing = N - len(known)
    # a report lost on the link is not evidence of a late slot: unverified, not failed
    verdict = FAIL if abs(cmd_err[k]) > tol.timing_s else (INCONCLUSIVE if missing else PASS)
    note = f"; {missing} slot(s) never reported" if missing else ""
    message = (f"slot powers took effect within {abs(cmd_err[k]):.3f} s of each slot start (worst "
               f"slot {k + 1}, {cmd_err[k]:+.3f} s; phase switch at slot {N1 + 1}: "
               f"{cmd_err[N1]:+.3f} s; tolerance {tol.timing_s:g} s){note}"
               if np.isfinite(cmd_err[N1]) else
               f"worst slot-start error {cmd_err[k]:+.3f} s at slot {k + 1} (tolerance {tol.timing_s:g} s){note}")
    return CheckEntry("schedule", "timing", verdict, k + 1, tol.timing_s - abs(cmd_err[k]), message,
                      {"value": float(cmd_err[k]), "tolerance": tol.timing_s, "unit": "s"})


def speed_check(f: FlownPath) -> CheckEntry:
    """Flown segment speeds within V_max (1 + ``speed_rtol``) (``P1f``/``P1g``)."""
    tol, sc, flown_speed = f.tolerances, f.plan.scenario, f.flown_speed
    limit = sc.V_max * (1 + tol.speed_rtol)
    k = int(np.argmax(flown_speed))
    return CheckEntry(
        "speed", "speed", PASS if flown_speed[k] <= limit else FAIL, k + 1, limit - flown_speed[k],
        f"fastest flown segment {flown_speed[k]:.2f} m/s (segment {k + 1}; V_max = "
        f"{sc.V_max:g} m/s, tolerance {tol.speed_rtol:.0%})",
        {"value": float(flown_speed[k]), "tolerance": float(limit), "unit": "m/s"})


def endpoint_check(f: FlownPath, landing_position) -> CheckEntry:
    """Start, schedule end and landing point within ``endpoint_m`` of q_I and q_F."""
    tol, q, N = f.tolerances, f.profile.waypoints, f.plan.scenario.N
    d_start = float(np.linalg.norm(f.slots.start[:2] - q[0]))
    d_end = float(np.linalg.norm(f.slots.end[:2] - q[-1]))
    parts = [f"start {d_start:.2f} m from q_I", f"schedule end {d_end:.2f} m from q_F"]
    dists = [d_start, d_end]
    if landing_position is not None:
        d_land = float(np.linalg.norm(np.asarray(landing_position)[:2] - q[-1]))
        dists.append(d_land)
        parts.append(f"landed {d_land:.2f} m from q_F")
    worst_d = max(dists)
    return CheckEntry(
        "endpoint", "endpoint", PASS if worst_d <= tol.endpoint_m else FAIL,
        N if d_end == worst_d else (1 if d_start == worst_d else None), tol.endpoint_m - worst_d,
        ", ".join(parts) + f" (tolerance {tol.endpoint_m:g} m)"
        + ("" if landing_position is not None else "; landing point not reported"),
        {"value": worst_d, "tolerance": tol.endpoint_m, "unit": "m"})


def energy_check(f: FlownPath, E_flown: float | None, E_ref: float) -> CheckEntry:
    """Battery energy over the schedule within ``energy_rtol`` of the plan's E_sum."""
    tol = f.tolerances
    if E_flown is None:
        return CheckEntry("energy", "energy", INCONCLUSIVE, None, None,
                          "the battery reported no energy counter over the schedule window")
    rel = (E_flown - E_ref) / E_ref
    return CheckEntry(
        "energy", "energy", PASS if abs(rel) <= tol.energy_rtol else FAIL, None,
        tol.energy_rtol - abs(rel),
        f"battery drew {E_flown:.0f} J over the schedule, the plan's E_sum ({tol.energy_model} "
        f"model) is {E_ref:.0f} J: {rel:+.2%} (tolerance {tol.energy_rtol:.0%})",
        {"value": float(E_flown), "tolerance": tol.energy_rtol, "unit": "J", "margin_unit": "relative",
         "reference": float(E_ref)})


def covertness_check(f: FlownPath) -> CheckEntry:
    """The robust covert constraint ``P2b`` at the flown positions: λ(n) <= ε (1 + ``covert_rtol``)."""
    sc, eps_flown = f.plan.scenario, f.flown.detection_ratio
    ratio = eps_flown / sc.eps
    k = int(np.argmax(ratio))
    limit = 1 + f.tolerances.covert_rtol
    return CheckEntry(
        "covertness", "covertness", PASS if ratio[k] <= limit else FAIL, k + 1, limit - ratio[k],
        f"robust covert constraint at the flown positions: worst slot {k + 1} has "
        f"1 - DEP = {eps_flown[k]:.5g} = {ratio[k]:.4f} ε (planned "
        f"{(1 - f.planned.dep_lower[k]) / sc.eps:.4f} ε; tolerance {limit:.4f} ε)",
        {"value": float(ratio[k]), "tolerance": float(limit), "unit": "ε", "warden": "robust-radiometer"})


def _planned_phase2_rate(f: FlownPath) -> float:
    return float(model.phase2_average_rate(f.plan.design.alpha, f.planned.R2))


def secrecy_check(f: FlownPath) -> CheckEntry:
    """The phase-2 term of R̄ at the flown positions >= the planned one (1 - ``secrecy_rtol``)."""
    tol, N1 = f.tolerances, f.plan.scenario.N1
    planned, flown = _planned_phase2_rate(f), f.flown.phase2_rate
    k = int(np.argmax(f.planned.R2 - f.flown.R2))
    rel = flown / planned - 1 if planned > 0 else 0.0
    return CheckEntry(
        "secrecy", "secrecy", PASS if rel >= -tol.secrecy_rtol else FAIL, N1 + k + 1, rel + tol.secrecy_rtol,
        f"phase-2 secrecy rate at the flown positions {flown / 1e6:.4f} Mbit/s vs "
        f"planned {planned / 1e6:.4f} Mbit/s ({rel:+.2%}; tolerance -{tol.secrecy_rtol:.0%}); "
        f"largest per-slot drop in slot {N1 + k + 1}",
        {"value": float(flown), "tolerance": tol.secrecy_rtol, "unit": "bit/s", "margin_unit": "relative"})


def rate_avg_check(f: FlownPath) -> CheckEntry:
    """R̄ at the flown positions >= the planned R̄ (1 - ``secrecy_rtol``); the worst slot is in the
    phase whose term bounds R̄."""
    tol, N1, planned, flown = f.tolerances, f.plan.scenario.N1, f.planned, f.flown
    rel = flown.rate_avg / planned.rate_avg - 1 if planned.rate_avg > 0 else 0.0
    if flown.phase1_rate <= flown.phase2_rate:  # R̄ is bound by phase 1
        worst = int(np.argmax(planned.R1 - flown.R1)) + 1
    else:
        worst = N1 + int(np.argmax(planned.R2 - flown.R2)) + 1
    return CheckEntry(
        "rate_avg", "rate_avg", PASS if rel >= -tol.secrecy_rtol else FAIL, worst, rel + tol.secrecy_rtol,
        f"R̄ at the flown positions {flown.rate_avg / 1e6:.4f} Mbit/s vs planned "
        f"{planned.rate_avg / 1e6:.4f} Mbit/s ({rel:+.2%}; tolerance -{tol.secrecy_rtol:.0%})",
        {"value": float(flown.rate_avg), "tolerance": tol.secrecy_rtol, "unit": "bit/s", "margin_unit": "relative"})


def slot_rows(f: FlownPath, slot_command_times) -> list[dict]:
    """One row per slot: planned and flown position, errors, speeds, powers and bounds."""
    design, planned, flown, N1 = f.plan.design, f.planned, f.flown, f.plan.scenario.N1
    start_err = slot_start_errors(f, slot_command_times)
    rows = []
    for i in range(f.plan.scenario.N):
        row = {
            "slot": i + 1, "phase": 1 if i < N1 else 2,
            "planned_time_s": float(f.profile.arrival_times[i + 1]),
            "planned_xy": [float(v) for v in f.profile.waypoints[i + 1]],
            "flown_xyz": [float(v) for v in f.slots.positions[i]],
            "position_error_m": float(f.horizontal_error[i]), "altitude_error_m": float(f.altitude_error[i]),
            "position_tolerance_m": f.horizontal.limit_m,
            "position_margin_m": f.horizontal.limit_m - float(f.horizontal_error[i]),
            "timing_error_s": None if not np.isfinite(f.timing_error[i]) else float(f.timing_error[i]),
            "slot_start_error_s": None if start_err is None or not np.isfinite(start_err[i]) else float(start_err[i]),
            "planned_speed": float(f.profile.speeds[i]), "flown_speed": float(f.flown_speed[i]),
        }
        if i < N1:
            row.update({"P_S": float(design.P_S[i]), "eps_flown": float(flown.detection_ratio[i]),
                        "dep_lower_flown": float(flown.dep_lower[i]),
                        "dep_lower_planned": float(planned.dep_lower[i]),
                        "covert_cap_flown": float(flown.covert_cap[i]),
                        "R1_flown": float(flown.R1[i]), "R1_planned": float(planned.R1[i])})
        else:
            j = i - N1
            row.update({"P_R": float(design.P_R[j]), "R2_flown": float(flown.R2[j]),
                        "R2_planned": float(planned.R2[j])})
        rows.append(row)
    return rows


def flown_summary(f: FlownPath, E_flown: float | None, E_ref: float) -> dict:
    """The flight in a few numbers: R̄, energy and φ flown and planned, position and timing errors."""
    planned, rate, horiz_err, timing_err = f.planned, f.flown.rate_avg, f.horizontal_error, f.timing_error
    return {
        "rate_avg": rate, "rate_avg_planned": planned.rate_avg,
        "energy_J": E_flown, "energy_planned_J": float(E_ref),
        "energy_planned_paper_J": finite_or_none(planned.energy_paper),
        "energy_planned_exact_J": planned.energy_exact,
        "cse": (rate / E_flown) if E_flown else None, "cse_planned": planned.cse,
        "max_position_error_m": float(horiz_err.max()), "rms_position_error_m":
            float(np.sqrt(np.mean(horiz_err**2))),
        "r_R_m": float(f.plan.scenario.r_R),
        "position_tolerance_m": f.horizontal.limit_m,
        "position_tolerance_source": f.horizontal.source,
        "slots_outside_position_tolerance": [int(k) + 1 for k in np.flatnonzero(horiz_err > f.horizontal.limit_m)],
        "max_timing_error_s": float(np.nanmax(np.abs(timing_err))) if np.any(np.isfinite(timing_err)) else None,
        "start_xyz": [float(v) for v in f.slots.start], "end_xyz": [float(v) for v in f.slots.end],
    }


#: Every flight check as (id, requirement), in the order they are reported.
CHECKS = (("tracking", "tracking"), ("timing", "timing"), ("schedule", "timing"), ("speed", "speed"),
          ("endpoint", "endpoint"), ("energy", "energy"), ("covertness", "covertness"),
          ("secrecy", "secrecy"), ("rate_avg", "rate_avg"))


def _uncovered(track, t0: float, T: float) -> dict:
    """Every check INCONCLUSIVE: the telemetry does not cover the schedule."""
    span = f"[{track.t[0]:.2f}, {track.t[-1]:.2f}] s" if len(track.t) else "nothing"
    msg = f"telemetry covers {span}, the schedule needs [{t0:.2f}, {t0 + T:.2f}] s"
    checks = check_dicts(CheckEntry(cid, req, INCONCLUSIVE, None, None, msg) for cid, req in CHECKS)
    return {"slots": [], "checks": checks, "overall": overall_verdict(checks), "flown": {}}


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
    if not track.covers(t0, t0 + profile.T):
        return _uncovered(track, t0, profile.T)
    f = measure_flown_path(plan, profile, track, t0, tolerances)
    sc, design = plan.scenario, plan.design
    E_ref = design_energy(sc, design.waypoints, design.alpha, tolerances.energy_model)
    E_flown = None
    if battery_times is not None and battery_energy_J is not None:
        E_flown = energy_between(battery_times, battery_energy_J, t0, t0 + profile.T)
    entries = [tracking_check(f), timing_check(f), schedule_check(f, slot_command_times), speed_check(f),
               endpoint_check(f, landing_position), energy_check(f, E_flown, E_ref), covertness_check(f),
               secrecy_check(f), rate_avg_check(f)]
    checks = check_dicts(entries)
    return {"slots": slot_rows(f, slot_command_times), "checks": checks,
            "overall": combine(e.verdict for e in entries), "flown": flown_summary(f, E_flown, E_ref)}


def geofence_check(clearances: dict, breaches: list) -> CheckEntry:
    """The flight stayed inside its operating-area fence: the vehicle reported no breach and the
    estimated track's smallest distance to the fence (per part of the flight, ``clearances``
    from :func:`linksim.flight.operating_area.phase_clearances`) is positive."""
    known = {k: v for k, v in clearances.items() if v is not None}
    if not known:
        return CheckEntry("geofence", "geofence", INCONCLUSIVE, None, None, "no position telemetry")
    worst = min(known, key=known.get)
    margin = known[worst]
    parts = ", ".join(f"{k} {v:.1f} m" for k, v in known.items())
    reported = (f"the vehicle reported {len(breaches)} breach(es), the first at t = {breaches[0]['vehicle_time']:.2f} s"
                if breaches else "the vehicle reported no breach")
    verdict = FAIL if breaches or margin < 0 else PASS
    return CheckEntry("geofence", "geofence", verdict, None, margin,
                      f"smallest distance inside the fence: {parts} (worst: {worst}); {reported}",
                      {"value": float(margin), "tolerance": 0.0, "unit": "m", "phases": dict(clearances),
                       "breaches": len(breaches)})
