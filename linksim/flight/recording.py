"""A rerun recording (``.rrd``) of one flight: view it later with ``rerun FILE``.

Written with a private :class:`rerun.RecordingStream` and its file sink (``save``), never
spawning a viewer or opening a network connection. Entities (plan coordinates, m: x east,
y north, z up; ground at z = 0):

- ``world/nodes``: S, D, the estimated warden W and eavesdropper E, q_I and q_F (static);
- ``world/error_disks/warden``, ``world/error_disks/eavesdropper``: the error-disk circles
  of radius r_W, r_E around q̂_W, q̂_E (static);
- ``world/plan/path`` and ``world/plan/waypoints``: the planned path at altitude H (static);
  ``world/plan/runup``: the run-up from p_r to q_I;
- ``world/flown/path``: the estimated flown trajectory; ``world/flown/measured``: the raw
  position telemetry (static); ``world/flown/slots``: flown slot positions;
- timeline ``slot`` (1..N): ``schedule/P_S``, ``schedule/P_R`` (W), ``margins/covert_eps_ratio``
  (1 - DEP at the flown position over ε: <= 1 meets ``P2b``), ``margins/position_error_m``,
  ``margins/timing_error_s``, ``margins/R1_flown``, ``margins/R2_flown``, ``margins/R2_planned``
  (bit/s);
- timeline ``flight_time`` (s from the schedule start): ``world/flown/vehicle`` (the estimated
  position) and ``telemetry/altitude_m``;
- ``checks``: the verdicts as a markdown table (static).
"""

from __future__ import annotations

import uuid
from pathlib import Path

import numpy as np

from foundation.io import AtomicOutput

APPLICATION_ID = "covert-relay-flight"
_COLORS = {"S": (40, 160, 40), "D": (40, 90, 220), "W": (220, 40, 40), "E": (230, 140, 20),
           "q_I": (120, 120, 120), "q_F": (60, 60, 60)}


def _circle(center, radius, z=0.0, points=64) -> np.ndarray:
    a = np.linspace(0.0, 2.0 * np.pi, points + 1)
    return np.stack([center[0] + radius * np.cos(a), center[1] + radius * np.sin(a),
                     np.full_like(a, z)], axis=1)


def _scalar_series(rec, rr, path: str, slots: np.ndarray, values) -> None:
    values = np.asarray(values, dtype=float)
    keep = np.isfinite(values)
    if not np.any(keep):
        return
    rec.send_columns(path, indexes=[rr.TimeColumn("slot", sequence=slots[keep])],
                     columns=rr.Scalars.columns(scalars=values[keep]))


def _checks_markdown(checks) -> str:
    lines = ["| check | requirement | verdict | worst slot | margin | message |",
             "|---|---|---|---|---|---|"]
    for c in checks:
        margin = "" if c.get("margin") is None else f"{c['margin']:.4g}"
        worst = "" if c.get("worst_slot") is None else str(c["worst_slot"])
        message = str(c.get("message", "")).replace("|", "/")
        lines.append(f"| {c['id']} | {c['requirement']} | {c['verdict']} | {worst} | {margin} | {message} |")
    return "\n".join(lines)


def _log_scene(rec, rr, plan, profile) -> None:
    """Ground nodes, error disks, the planned path, its waypoints by phase and the run-up."""
    sc = plan.scenario
    H = profile.altitude
    names = ["S", "D", "W", "E", "q_I", "q_F"]
    keys = ["q_S", "q_D", "q_W", "q_E", "q_I", "q_F"]
    nodes = np.array([[*sc.point(k), 0.0] for k in keys])
    rec.log("world/nodes", rr.Points3D(nodes, radii=4.0, labels=names,
                                       colors=[_COLORS[n] for n in names]), static=True)
    rec.log("world/error_disks/warden", rr.LineStrips3D([_circle(sc.q_W, sc.r_W)],
                                                        colors=[_COLORS["W"]]), static=True)
    rec.log("world/error_disks/eavesdropper",
            rr.LineStrips3D([_circle(sc.q_E, sc.r_E)], colors=[_COLORS["E"]]), static=True)
    planned = np.column_stack([profile.waypoints, np.full(len(profile.waypoints), H)])
    rec.log("world/plan/path", rr.LineStrips3D([planned], colors=[(90, 90, 255)]), static=True)
    phase_colors = [(40, 160, 40) if n <= profile.N1 else (40, 90, 220) for n in range(profile.N + 1)]
    rec.log("world/plan/waypoints", rr.Points3D(planned, radii=0.8, colors=phase_colors),
            static=True)
    runup = np.array([[*profile.runup_start, H], [*profile.waypoints[0], H]])
    rec.log("world/plan/runup", rr.LineStrips3D([runup], colors=[(150, 150, 150)]), static=True)


def _log_flown(rec, rr, track, measurements, t0: float) -> None:
    """The raw measurements, the estimated path, and the vehicle and its altitude over flight time."""
    if measurements is not None and len(measurements):
        rec.log("world/flown/measured", rr.Points3D(np.asarray(measurements, dtype=float),
                                                    radii=0.3, colors=[(200, 200, 200)]),
                static=True)
    if track is not None and len(track.t):
        rec.log("world/flown/path", rr.LineStrips3D([track.position], colors=[(255, 120, 0)]),
                static=True)
        times = track.t - t0
        rec.send_columns("world/flown/vehicle",
                         indexes=[rr.TimeColumn("flight_time", duration=times)],
                         columns=rr.Points3D.columns(positions=track.position))
        rec.send_columns("telemetry/altitude_m",
                         indexes=[rr.TimeColumn("flight_time", duration=times)],
                         columns=rr.Scalars.columns(scalars=track.position[:, 2]))


def _log_slots(rec, rr, slots: list[dict], eps: float) -> None:
    """The flown slot positions, the power schedule and the per-slot margins."""
    n = np.array([row["slot"] for row in slots])

    def column(key):
        return [row.get(key) if row.get(key) is not None else np.nan for row in slots]

    rec.log("world/flown/slots", rr.Points3D(np.array([row["flown_xyz"] for row in slots]),
                                             radii=0.8, colors=[(255, 120, 0)]), static=True)
    _scalar_series(rec, rr, "schedule/P_S", n, column("P_S"))
    _scalar_series(rec, rr, "schedule/P_R", n, column("P_R"))
    eps_ratio = np.array(column("eps_flown"), dtype=float) / eps
    _scalar_series(rec, rr, "margins/covert_eps_ratio", n, eps_ratio)
    for key in ("position_error_m", "timing_error_s", "R1_flown", "R2_flown", "R2_planned"):
        _scalar_series(rec, rr, f"margins/{key}", n, column(key))


def write_flight_recording(path, plan, profile, *, track=None, measurements=None, t0: float = 0.0,
                           slots=(), checks=()) -> Path:
    """Write the ``.rrd`` of a flight (layout in the module docstring); returns the path.

    ``track`` is the estimated flown trajectory (vehicle clock), ``measurements`` the raw
    (M, 3) positions, ``slots`` and ``checks`` the per-slot rows and verdicts of the flight
    document. The file is written to a temporary name and renamed when complete.
    """
    import rerun as rr

    path = Path(path)
    out = AtomicOutput(path, "rerun recording")
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=str(uuid.uuid4()), send_properties=False)
    rec.save(out.temporary)
    try:
        _log_scene(rec, rr, plan, profile)
        _log_flown(rec, rr, track, measurements, t0)
        slots = list(slots)
        if slots:
            _log_slots(rec, rr, slots, plan.scenario.eps)
        if checks:
            rec.log("checks", rr.TextDocument(_checks_markdown(checks), media_type="text/markdown"),
                    static=True)
        rec.flush()
    except BaseException:
        rec.disconnect()
        out.discard()
        raise
    rec.disconnect()
    return out.commit()
