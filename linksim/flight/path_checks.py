"""Where and when the relay flew: the tracking, timing, schedule, speed, endpoint and geofence
checks of a flight (``requirement`` names follow docs/interfaces.md).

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
- ``geofence``: no breach of the operating-area fence reported by the vehicle, and the smallest
  distance of the estimated track to the fence positive in every part of the flight
  (:func:`geofence_check`; judged over the whole flight, so it is decided even when a breach
  ended the flight before the schedule did). A flight without a fence has no such check.
"""

from __future__ import annotations

import numpy as np

from linksim.flight.flown_path import FlownPath
from foundation.verdicts import FAIL, INCONCLUSIVE, PASS, CheckEntry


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
