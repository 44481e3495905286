"""Flight verification: did the flown path keep the plan's schedule and its guarantees?

Input: the plan, its :class:`~linksim.flight.mission_builder.FlightProfile`, the estimated
flown track (:mod:`linksim.flight.estimation`, plan coordinates, vehicle time in s), the
schedule start t0 on the vehicle's clock, and the battery's energy counter. Output: per-slot
rows and a list of checks, each PASS / FAIL / INCONCLUSIVE against a stated tolerance
(:class:`~linksim.flight.flight_settings.FlightTolerances`): the path is sampled at the slot
instants (:mod:`linksim.flight.flown_path`), the checks of where and when the relay flew are
:mod:`linksim.flight.path_checks`, those of the link and the battery
:mod:`linksim.flight.link_checks`.

Margins are positive when a check passes, in ``margin_unit`` when the entry has one (relative
margins of energy and rates) and otherwise in ``unit``, the unit of ``value``.
"""

from __future__ import annotations

import numpy as np

from linksim.flight.flight_settings import FlightTolerances
from linksim.flight.flown_path import FlownPath, energy_between, measure_flown_path
from linksim.flight.link_checks import covertness_check, energy_check, rate_avg_check, secrecy_check
from linksim.flight.path_checks import (endpoint_check, schedule_check, slot_start_errors, speed_check,
                                        timing_check, tracking_check)
from planner.design import design_energy
from foundation.io import finite_or_none
from foundation.verdicts import INCONCLUSIVE, CheckEntry, check_dicts, combine


def overall_verdict(checks) -> str:
    """FAIL if any check fails, else INCONCLUSIVE if any is, else PASS (docs/interfaces.md);
    ``checks`` are check entries as documents store them."""
    return combine(c["verdict"] for c in checks)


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
