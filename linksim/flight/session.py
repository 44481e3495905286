"""``fly_plan``: one flight of a plan, from the plan document to the ``covert-relay-flight``
document (schema ``linksim/schemas/flight.schema.json``).

plan -> :func:`~linksim.flight.mission_builder.flight_profile` -> a MAVLink link (our own mock
autopilot started as a subprocess when no URL is given) -> :mod:`linksim.flight.procedures` ->
:func:`~linksim.flight.estimation.estimate_track` over the position telemetry ->
:func:`~linksim.flight.verification.verify_flight` -> the document (+ ``.tlog``, ``.rrd``).
"""

from __future__ import annotations

import contextlib
import functools
import gc
import os
import signal
import tempfile
import time
from pathlib import Path

import numpy as np

from linksim.flight.bridge import MavlinkBridge
from linksim.flight.bridge.connection import BridgeError
from linksim.flight.estimation import estimate_track
from linksim.flight.operating_area import phase_clearances
from linksim.flight.mission_procedure import fly_mission, is_execution_report
from linksim.flight.offboard_procedure import fly_offboard
from linksim.flight.procedures import FlightRecord, prepare, prepare_fence
from linksim.flight.geodesy import PlanFrame
from linksim.flight.mission_builder import MAV_CMD_USER_1, MissionBuildError, flight_profile
from linksim.flight.reference import reference_accel_limit, shape_reference
from linksim.flight.flight_settings import FlightSettings
from linksim.flight.path_checks import geofence_check
from linksim.flight.verification import overall_verdict, verify_flight
from planner.model import waypoint_accelerations
from planner.plan import software_versions
from foundation.io import json_safe, open_stream
from foundation.processes import die_with_parent
from foundation.schemas import Schema
from foundation.verdicts import check_dicts

#: The distributions a flight document's provenance names.
FLIGHT_DISTRIBUTIONS = ("covert-relay", "numpy", "pymavlink", "filterpy", "rerun-sdk")

FLIGHT_FORMAT = "covert-relay-flight"
FLIGHT_VERSION = "1.0"
FLIGHT_SCHEMA = Schema("linksim", "flight")


class FlightError(RuntimeError):
    """A flight could not be flown to the end; ``str(err)`` is one line."""


def validate_flight_document(doc: dict) -> None:
    """Raise ``ValueError`` (one line) if ``doc`` does not follow the flight schema."""
    FLIGHT_SCHEMA.validate(doc, "flight document")


def _own_mock(scenario, frame: PlanFrame, settings: FlightSettings, workdir: Path):
    """Start our mock autopilot with home at q_I, the plan's V_max/H/propulsion, the GPS noise,
    wind and gusts."""
    from linksim.flight.autopilot_vehicle import mock_arguments
    from linksim.mock_autopilot.launch import launch_autopilot

    lat, lon, _ = frame.to_geodetic(np.asarray(scenario.q_I, dtype=float), 0.0)
    args = [*mock_arguments(scenario), "--accel", str(settings.vehicle_accel_mps2),
            "--origin", f"{float(lat):.9f},{float(lon):.9f},{frame.origin.alt_m}",
            "--gps-noise", f"{settings.gps_noise_h_m},{settings.gps_noise_v_m}", *settings.mock_air_arguments(),
            *settings.mock_args]
    log = open_stream(workdir / "autopilot.log", "mock autopilot log")
    try:
        # the mock gets SIGTERM (and stops cleanly) when this process dies, however it dies
        proc = launch_autopilot(("udpin:127.0.0.1:0",), flavor=settings.flavor, speedup=settings.speedup,
                                seed=settings.seed, signing_key_file=settings.signing_key,
                                extra_args=args, stderr=log,
                                preexec_fn=functools.partial(die_with_parent, os.getpid(), signal.SIGTERM))
    except Exception:
        log.close()
        raise
    return proc, log


def _mock_exit(code: int, log: Path) -> str:
    """One line: how our own mock ended mid-flight, and the tail of its log."""
    how = (f"was killed by {signal.Signals(-code).name}" if code < 0 and -code in signal.valid_signals()
           else f"exited with code {code}")
    tail = _log_tail(log)
    return f"the mock autopilot {how}" + (f" ({tail})" if tail else "")


def _log_tail(path: Path, lines: int = 3) -> str:
    try:
        text = path.read_text(errors="replace")
    except OSError:
        return ""
    return " | ".join([ln for ln in text.strip().splitlines() if ln.strip()][-lines:])


def _feasibility(plan, profile, settings: FlightSettings):
    """The offboard reference shaped to the vehicle's acceleration (None in mission mode), and
    what the plan asks of the vehicle's dynamics."""
    accel = waypoint_accelerations(profile.waypoints, profile.durations)
    shaped = None
    if settings.mode == "offboard":
        limit = reference_accel_limit(settings.vehicle_accel_mps2, settings.reference_accel_fraction,
                                      plan.scenario.a_max)
        shaped = shape_reference(profile, limit, plan.scenario.V_max)
    feasibility = {
        "vehicle_accel_mps2": settings.vehicle_accel_mps2,
        "max_required_accel_mps2": float(accel.max()) if accel.size else 0.0,
        "worst_waypoint": int(np.argmax(accel)) + 1 if accel.size else None,
        "waypoints_over_limit": int(np.sum(accel > settings.vehicle_accel_mps2)),
        "reference": None if shaped is None else {
            "accel_limit_mps2": shaped.accel_limit, "max_deviation_m": shaped.max_deviation_m,
            "status": shaped.status, "peak_accel_mps2": shaped.peak_accel,
            "reserve_mps2": settings.vehicle_accel_mps2 - shaped.peak_accel},
    }
    return shaped, feasibility


def _fly_procedure(bridge: MavlinkBridge, plan, profile, frame, settings: FlightSettings, shaped,
                   check) -> FlightRecord:
    """Prepare (home, upload, verify by download), fly in the configured mode, and record what
    happened."""
    layout, upload_s, download_s, differences, home = prepare(bridge, profile, frame, settings, plan.scenario.q_I)
    if differences:
        raise BridgeError(f"the downloaded mission differs from the uploaded one "
                          f"({len(differences)} item(s)), e.g. {differences[0]}")
    fence = prepare_fence(bridge, profile, frame, settings)
    if fence is not None and fence.differences:
        raise BridgeError(f"the downloaded fence differs from the uploaded one "
                          f"({len(fence.differences)} item(s)), e.g. {fence.differences[0]}")
    sim_start = bridge.now()
    if settings.mode == "mission":
        schedule = fly_mission(bridge, layout, settings, check)
    else:
        schedule = fly_offboard(bridge, profile, frame, settings, home, check, shaped)
    bridge.pump(wait_s=0.05)  # a last look at where it came to rest
    return FlightRecord(
        flavor=bridge.flavor, system_id=int(bridge.target_system), home=home, layout=layout, upload_s=upload_s,
        download_s=download_s, differences=differences, schedule=schedule,
        sim_start=sim_start, sim_end=bridge.now(), fence=fence)


def _fly_over_mavlink(url: str, key, plan, profile, frame, settings: FlightSettings, shaped, check,
                      autopilot_log: Path | None):
    """Connect, fly and record; (record, telemetry, signed). A bridge failure becomes a FlightError
    (with the tail of the own mock's log when there is one)."""
    with MavlinkBridge(url, signing_key=key, tlog=settings.tlog,
                       command_timeout_s=settings.command_timeout_s,
                       mission_timeout_s=settings.mission_timeout_s,
                       item_timeout_s=settings.mission_item_timeout_s,
                       link_timeout_s=settings.link_timeout_s) as bridge:
        try:
            record = _fly_procedure(bridge, plan, profile, frame, settings, shaped, check)
        except BridgeError as err:
            tail = f" (mock autopilot: {_log_tail(autopilot_log)})" if autopilot_log is not None else ""
            raise FlightError(f"{err}{tail}") from None
        return record, bridge.telemetry, bridge.signed


@contextlib.contextmanager
def frozen_heap():
    """Keep the objects alive now out of the garbage collector's passes while the block runs.

    The bridge streams setpoints and reads telemetry on the vehicle's clock. A full collection
    of a large heap — a process that has planned or run tests holds ~10^5 objects, ~0.1 s a
    pass — stalls it, and at 20x real time that is 2 s of flight without setpoints. Garbage is
    collected once before the block, objects made during it are still collected, and
    everything returns to the collector afterwards.
    """
    gc.collect()
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


def fly_plan(plan_doc: dict, settings: FlightSettings = FlightSettings(), *, allow_edited: bool = False,
             sign_key: bytes | None = None) -> dict:
    """Fly ``plan_doc`` (a validated plan document) and return the flight document.

    Raises :class:`planner.plan.PlanError` for a bad or edited plan (unless ``allow_edited``;
    the document's ``plan/integrity`` then says so), :class:`FlightError` when the flight
    cannot be completed (no vehicle, a refused command, a mission that did not verify).
    """
    from foundation.keys import MAVLINK_SIGNING, read_key_file

    from planner.plan import check_integrity, plan_from_dict, plan_hash

    wall_start = time.monotonic()
    plan = plan_from_dict(plan_doc, allow_edited=allow_edited, sign_key=sign_key)
    integrity = check_integrity(plan_doc, allow_edited=allow_edited, sign_key=sign_key)
    frame = PlanFrame(settings.origin, settings.projection)
    try:
        profile = flight_profile(plan, settings.runup_accel, settings.runup_margin)
    except MissionBuildError as err:
        raise FlightError(f"plan cannot be flown: {err}") from None
    key = read_key_file(settings.signing_key, MAVLINK_SIGNING)
    shaped, feasibility = _feasibility(plan, profile, settings)
    # the heap is collected and frozen before the mock autopilot starts its clock
    with frozen_heap(), tempfile.TemporaryDirectory(prefix="linksim-flight-") as tmp:
        workdir = Path(tmp)
        proc = log = None
        if settings.autopilot is None:
            try:
                proc, log = _own_mock(plan.scenario, frame, settings, workdir)
            except Exception as err:
                raise FlightError(f"cannot start the mock autopilot: {err} "
                                  f"({_log_tail(workdir / 'autopilot.log')})") from None
            url = proc.client_url(0)
        else:
            url = settings.autopilot

        def check():
            if proc is not None and proc.poll() is not None:
                raise BridgeError(_mock_exit(proc.poll(), workdir / "autopilot.log"))

        try:
            record, telemetry, signed = _fly_over_mavlink(
                url, key, plan, profile, frame, settings, shaped, check,
                workdir / "autopilot.log" if proc is not None else None)
        finally:
            if proc is not None:
                proc.stop()
            if log is not None:
                log.close()
    doc = _flight_document(plan, profile, frame, settings, record, telemetry, url, signed,
                           wall_start, plan_hash(plan_doc), feasibility,
                           mock_air=None if proc is None else proc.ready.get("environment"))
    doc["plan"]["integrity"] = integrity
    return doc


def _positions(record: FlightRecord, telemetry, frame: PlanFrame, source: str):
    """Measurement times (s) and plan-coordinate positions (M, 3) for the estimator."""
    if source == "GPS_RAW_INT":
        if not telemetry.gps:
            raise FlightError("no GPS_RAW_INT fixes were received")
        g = np.asarray(telemetry.gps, dtype=float)
        t, lat, lon, alt = g[:, 0], g[:, 1], g[:, 2], g[:, 3] - record.home[2]
    else:
        t, lat, lon, alt = telemetry.positions()
        if len(t) == 0:
            raise FlightError("no GLOBAL_POSITION_INT was received")
    return t, frame.to_plan(lat, lon, alt)


def _schedule_start(track, profile, hint: float) -> float:
    """When the estimated track crosses the plane through q[0] normal to the first segment,
    going forward, nearest to ``hint`` (the vehicle's "q[0] reached" time)."""
    u1 = profile.segment_directions()[0]
    grid = np.arange(hint - 3.0, hint + 3.0, 0.002)
    pos, _ = track.at(grid)
    along = (pos[:, :2] - profile.waypoints[0]) @ u1
    crossing = np.flatnonzero((along[:-1] < 0) & (along[1:] >= 0))
    if len(crossing) == 0:
        return hint
    k = crossing[np.argmin(np.abs(grid[crossing] - hint))]
    a0, a1 = along[k], along[k + 1]
    return float(grid[k] + (grid[k + 1] - grid[k]) * (-a0) / (a1 - a0))


def _slot_command_times(commands: list[dict], profile) -> np.ndarray:
    """Vehicle time at which each slot's USER_1 took effect (NaN: not reported), (N,)."""
    slot_times = np.full(profile.N, np.nan)
    for c in commands:
        if c["command"] == MAV_CMD_USER_1 and c.get("vehicle_time") is not None:
            n = int(round(c["params"][0]))
            if 1 <= n <= profile.N and np.isnan(slot_times[n - 1]):
                slot_times[n - 1] = c["vehicle_time"]
    return slot_times


def _estimated_track(record: FlightRecord, telemetry, frame, settings: FlightSettings):
    """The measurements (times, plan positions) and the smoothed track through them."""
    t, xyz = _positions(record, telemetry, frame, settings.position_source)
    noise_h = max(settings.gps_noise_h_m, 0.02) if settings.position_source == "GPS_RAW_INT" else 0.05
    noise_v = max(settings.gps_noise_v_m, 0.02) if settings.position_source == "GPS_RAW_INT" else 0.05
    return t, xyz, estimate_track(t, xyz, noise_h, noise_v, accel_std=settings.accel_std)


def _verify_record(plan, profile, frame, settings: FlightSettings, record: FlightRecord, telemetry,
                   track, t0: float) -> tuple[dict, int]:
    """:func:`~linksim.flight.verification.verify_flight` of one flight record, and how many
    battery samples it had."""
    landing = None  # where the vehicle came to rest: its last reported position
    if telemetry.position_t:
        landing = frame.to_plan(telemetry.position_lat[-1], telemetry.position_lon[-1],
                                telemetry.position_rel_alt[-1])
    # no battery samples or slot reports verify as none given would (energy_between, schedule_check)
    result = verify_flight(plan, profile, track, t0, battery_times=telemetry.battery_t,
                           battery_energy_J=telemetry.battery_energy_J, landing_position=landing,
                           slot_command_times=_slot_command_times(record.schedule.commands, profile),
                           tolerances=settings.tolerances)
    return result, len(telemetry.battery_t)


def _flight_document(plan, profile, frame, settings, record, telemetry, url, signed,
                     wall_start, digest, feasibility, mock_air=None) -> dict:
    """The flight document; ``mock_air`` is the wind and turbulence our own mock reported in its
    ready line (None: an external autopilot, whose air the bridge does not know)."""
    from linksim.flight.recording import write_flight_recording

    t, xyz, track = _estimated_track(record, telemetry, frame, settings)
    schedule = record.schedule
    t0 = _schedule_start(track, profile, schedule.t0_hint) if schedule.t0 is None else schedule.t0
    result, battery_samples = _verify_record(plan, profile, frame, settings, record, telemetry, track, t0)
    geofence, geofence_entries = _geofence(record, telemetry, track, t, t0, profile)
    checks = result["checks"] + check_dicts(geofence_entries)
    commands = [dict(c, schedule_time=float(c["vehicle_time"] - t0)) if c.get("vehicle_time") is not None
                else dict(c) for c in schedule.commands]
    sim_s = float(record.sim_end - record.sim_start)
    wall_s = time.monotonic() - wall_start
    doc = {
        "format": FLIGHT_FORMAT, "version": FLIGHT_VERSION,
        "plan": {"hash": digest, "scheme": plan.scheme, "N1": plan.scenario.N1, "N2": plan.scenario.N2,
                 "T": plan.scenario.T, "alpha": plan.design.alpha},
        "settings": settings.as_dict() | {"frame": frame.as_dict()},
        "vehicle": {"autopilot": url, "own_mock": settings.autopilot is None, "flavor": record.flavor,
                    "system_id": record.system_id, "signed": bool(signed),
                    "home": [float(v) for v in record.home], "environment": mock_air},
        "mission": {"mode": settings.mode, "items": len(record.layout.items), "upload_s": record.upload_s,
                    "download_s": record.download_s, "verified": not record.differences,
                    "differences": list(record.differences)},
        "schedule": {"t0": float(t0), "T": profile.T,
                     "runup_start_xy": [float(v) for v in profile.runup_start],
                     "runup_length_m": profile.runup_length, "source": schedule.t0_source,
                     "slot_commands": commands, "command_acks": schedule.acks},
        "telemetry": {"position_source": settings.position_source, "position_samples": int(len(t)),
                      "battery_samples": int(battery_samples),
                      "message_counts": dict(sorted(telemetry.counts.items())),
                      "statustext": [f"{ts:.2f} {text}" for ts, _, text in telemetry.statustext
                                     if not is_execution_report(text)][:200]},
        "feasibility": feasibility,
        "slots": result["slots"],
        "flown": result["flown"],
        "checks": checks,
        "overall": overall_verdict(checks),
        "geofence": geofence,
        "timing": {"wall_s": wall_s, "sim_s": sim_s,
                   "speedup_achieved": sim_s / wall_s if wall_s > 0 else None},
        "files": {"tlog": None if settings.tlog is None else str(settings.tlog),
                  "rrd": None if settings.rrd is None else str(settings.rrd)},
        "provenance": {"software": software_versions(FLIGHT_DISTRIBUTIONS)},
    }
    if settings.rrd is not None:
        write_flight_recording(settings.rrd, plan, profile, track=track, measurements=xyz, t0=t0,
                               slots=result["slots"], checks=result["checks"])
    doc = json_safe(doc)
    validate_flight_document(doc)
    return doc


def _geofence(record: FlightRecord, telemetry, track, times, t0: float,
              profile) -> tuple[dict | None, list]:
    """The document's ``geofence`` block and the geofence check of one flight (none without a fence)."""
    breaches = [{"vehicle_time": float(t), "schedule_time": float(t - t0), "count": count, "breach_type": kind}
                for t, count, kind in telemetry.fence_breaches]
    if record.fence is None:
        return None, []
    pos, _ = track.at(np.asarray(times, dtype=float))
    clearances = phase_clearances(record.fence.area, times, pos[:, :2], t0, profile)
    doc = dict(record.fence.area.as_dict(), items=len(record.fence.items), upload_s=record.fence.upload_s,
               verified=not record.fence.differences, vehicle_params=record.fence.params,
               breaches=breaches, clearance_m=clearances)
    return doc, [geofence_check(clearances, breaches)]
