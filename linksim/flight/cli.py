"""Command line of the flight bridge: ``python -m linksim fly | export-qgc | export-waypoints |
import-qgc``.

Argument handling and output only; the work is in :mod:`linksim.flight.session`.

Exit codes of ``fly`` (docs/interfaces.md, shared with ``check``): 0 PASS, 1 FAIL,
3 INCONCLUSIVE — including a flight that could not be completed (no vehicle, refused command,
mission not verified: no verdict is possible; stderr says why in one line) — and 2 bad input
(plan, settings, files).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from foundation.cli import (ExitCode, bad_input, integrity_args, mavlink_key_arg, mock_seed_arg, plan_command,
                           verdict_exit_code)
#: Simulated-clock rate of our own mock unless --speedup says otherwise: the default plan then
#: flies in about 15 s wall and offboard setpoints keep the slot clock on 2 busy cores (every
#: flight measured at 20x passed; at a load of 6, 30x missed the clock in one flight of two, 10x
#: takes 25 s; benchmarks/results/first_use.md). An external autopilot flies in real time.
DEFAULT_MOCK_SPEEDUP = 20.0


def _frame_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--origin", metavar="LAT,LON[,ALT]",
                   help="geodetic origin of the plan's local frame (deg, deg, m AMSL of the ground); "
                        "default PX4 SITL's home 47.397742,8.545594,488")
    p.add_argument("--projection", choices=("px4", "wgs84"), default="px4",
                   help="plan metres <-> lat/lon: PX4's local projection (default; the vehicle's own "
                        "metres) or the exact WGS-84 tangent plane")


def _fence_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--fence-margin", type=float, default=None, metavar="M",
                   help="margin of the operating-area fence around the convex hull of the plan's waypoints "
                        "and run-up point, m (default: the vehicle's stopping distance from the plan's "
                        "fastest segment plus 5 m, at least 20)")
    p.add_argument("--fence-polygon", metavar="LAT,LON;LAT,LON;...",
                   help="use this polygon (at least 3 vertices, degrees) as the operating-area fence instead")
    p.add_argument("--no-fence", action="store_true", help="no operating-area fence")


def _fence_settings(args) -> dict:
    """The FlightSettings keys the fence options set (raises OperatingAreaError for a bad polygon)."""
    from linksim.flight.operating_area import parse_fence_polygon

    out = {"geofence": not args.no_fence, "fence_margin_m": args.fence_margin}
    if args.fence_polygon is not None:
        out["fence_polygon"] = parse_fence_polygon(args.fence_polygon)
    return out


def register(subparsers) -> None:
    """Add ``fly``, ``export-qgc``, ``export-waypoints`` and ``import-qgc``."""
    _register_fly(subparsers)
    _register_exports(subparsers)


def _register_fly(subparsers) -> None:
    fly = plan_command(
        subparsers, "fly", "fly a plan over MAVLink and verify the flight",
        "Upload a plan as a timed MAVLink mission (or stream it as setpoints), verify the "
        "upload by download, fly it on an autopilot (our own mock when --autopilot is not "
        "given), land, and check the flown path against the plan: tracking, timing, "
        "energy, covertness and secrecy re-evaluated along the flown positions.",
        "plan file written by 'python -m planner solve'")
    fly.add_argument("--autopilot", metavar="URL",
                     help="pymavlink connection string of a running autopilot (e.g. udpin:127.0.0.1:14540 "
                          "for PX4 SITL); omitted: start our own mock autopilot")
    fly.add_argument("--mode", choices=("mission", "offboard"), default="offboard",
                     help="stream setpoints on the slot clock (default: holds the plan's timing) or fly a "
                          "timed mission (waypoint following: the vehicle's own guidance sets the pace)")
    fly.add_argument("--flavor", choices=("px4", "ardupilot"), default="px4",
                     help="firmware flavour of our own mock (ignored with --autopilot)")
    mavlink_key_arg(fly)
    _frame_args(fly)
    fly.add_argument("--speedup", type=float, default=None, metavar="K",
                     help=f"our mock's simulated clock runs K times faster than real time (default "
                          f"{DEFAULT_MOCK_SPEEDUP:g}; 1 = real time; ignored with --autopilot, which flies "
                          f"in real time)")
    mock_seed_arg(fly)
    fly.add_argument("--vehicle-accel", type=float, default=5.0, metavar="M/S2",
                     help="the vehicle's horizontal acceleration limit (default 5, PX4's MPC_ACC_HOR_MAX): "
                          "our mock is started with it; the offboard reference is shaped to it")
    fly.add_argument("--gps-noise", metavar="H[,V]",
                     help="GPS noise 1-sigma in m, horizontal[,vertical] (default 0.5,0.8): given to our "
                          "mock and to the Kalman filter")
    fly.add_argument("--wind", metavar="N,E",
                     help="mean wind of our mock towards north,east in m/s (default 0,0; the plan frame's "
                          "x is east, y north); not with --autopilot, whose wind is its simulator's setting")
    fly.add_argument("--gust", type=float, default=0.0, metavar="M/S",
                     help="turbulence of our mock, 1-sigma per horizontal axis in m/s (default 0; "
                          "not with --autopilot)")
    fly.add_argument("--tolerance", action="append", default=[], metavar="NAME=VALUE",
                     help="override a verification tolerance, e.g. --tolerance position_m=3 "
                          "(repeatable; names: " + ", ".join(_tolerance_names()) + ")")
    fly.add_argument("--connect-timeout", type=float, default=15.0, metavar="S",
                     help="wall seconds to wait for the autopilot's HEARTBEAT (default 15)")
    fly.add_argument("--link-timeout", type=float, default=10.0, metavar="S",
                     help="once connected, wall seconds without the vehicle's HEARTBEAT after which the "
                          "link counts as lost and the flight stops (default 10, PX4's COM_DL_LOSS_T)")
    fly.add_argument("--tlog", metavar="FILE", help="record the MAVLink traffic as a .tlog")
    fly.add_argument("--rrd", metavar="FILE", help="write a rerun recording of the flight")
    fly.add_argument("-o", "--output", default="flight.json", metavar="FLIGHT.json",
                     help="flight document to write (default flight.json)")
    _fence_args(fly)
    integrity_args(fly)
    fly.set_defaults(run=run_fly)


def _register_exports(subparsers) -> None:
    exp = subparsers.add_parser("export-qgc", help="export a plan as a QGroundControl .plan file",
                                description="Write the timed mission of a plan as a QGroundControl "
                                            "plan file (JSON).")
    exp.add_argument("plan", metavar="PLAN.json")
    exp.add_argument("-o", "--output", required=True, metavar="MISSION.plan")
    exp.add_argument("--flavor", choices=("px4", "ardupilot"), default="px4",
                     help="firmwareType written into the file (default px4)")
    _frame_args(exp)
    _fence_args(exp)
    integrity_args(exp)
    exp.set_defaults(run=run_export_qgc)

    wpl = subparsers.add_parser(
        "export-waypoints", help="export a plan as a Mission Planner / MAVProxy .waypoints file",
        description="Write the timed mission of a plan as a QGC WPL 110 text file (home at seq 0, as "
                    "ArduPilot stores it; the items the flight uploads), and its operating-area fence "
                    "as a companion QGC WPL 110 fence file.")
    wpl.add_argument("plan", metavar="PLAN.json")
    wpl.add_argument("-o", "--output", required=True, metavar="MISSION.waypoints")
    wpl.add_argument("--fence-output", metavar="FENCE.waypoints",
                     help="the fence file (default: MISSION.fence.waypoints beside the mission file)")
    _frame_args(wpl)
    _fence_args(wpl)
    integrity_args(wpl)
    wpl.set_defaults(run=run_export_waypoints)

    imp = subparsers.add_parser("import-qgc", help="read a QGroundControl .plan file back into a schedule",
                                description="Decode a .plan file written by export-qgc: waypoints, "
                                            "slot speeds, phases and powers.")
    imp.add_argument("plan_file", metavar="MISSION.plan")
    _frame_args(imp)
    imp.add_argument("-o", "--output", metavar="SCHEDULE.json", help="write the decoded schedule as JSON")
    imp.set_defaults(run=run_import_qgc)


def _speedup(args) -> float:
    if args.speedup is None:
        return 1.0 if args.autopilot else DEFAULT_MOCK_SPEEDUP
    return args.speedup


def _tolerance_names() -> list[str]:
    from linksim.flight.flight_settings import FlightTolerances

    return list(FlightTolerances.model_fields)


def _frame(args):
    from linksim.flight.geodesy import DEFAULT_ORIGIN, PlanFrame
    from linksim.mavproto.local_frame import parse_origin

    origin = parse_origin(args.origin) if args.origin else DEFAULT_ORIGIN
    return PlanFrame(origin, args.projection)


def _tolerances(items):
    from linksim.flight.flight_settings import FlightTolerances
    from foundation.validation import build_settings

    values = {}
    names = _tolerance_names()
    for text in items:
        if "=" not in text:
            raise ValueError(f"--tolerance '{text}': expected NAME=VALUE")
        name, raw = (part.strip() for part in text.split("=", 1))
        if name not in names:
            raise ValueError(f"--tolerance '{text}': unknown name '{name}' (known: {', '.join(names)})")
        if name == "energy_model":
            values[name] = raw
        else:
            try:
                values[name] = float(raw)
            except ValueError:
                raise ValueError(f"--tolerance '{text}': value must be a number") from None
    return build_settings(FlightTolerances, values)


def _numbers(text: str, option: str, counts: tuple[int, ...], expected: str) -> tuple[float, ...]:
    """``OPTION A,B,...`` as numbers, as many as one of ``counts`` (else ValueError with one line)."""
    try:
        values = tuple(float(part) for part in text.split(","))
    except ValueError:
        values = ()
    if len(values) not in counts:
        raise ValueError(f"{option} '{text}': expected {expected}")
    return values


def _settings(args):
    from linksim.flight.flight_settings import FlightSettings

    frame = _frame(args)
    noise = _numbers(args.gps_noise, "--gps-noise", (1, 2), "H or H,V in m") if args.gps_noise else (0.5, 0.8)
    wind = _numbers(args.wind, "--wind", (2,), "N,E in m/s") if args.wind else (0.0, 0.0)  # north, east m/s
    if args.autopilot and (args.wind or args.gust):
        raise ValueError("--wind/--gust set our own mock's air; with --autopilot the wind and gusts are "
                         "the external simulator's setting")
    if args.signing_key is not None and not Path(args.signing_key).exists():
        raise ValueError(f"--signing-key {args.signing_key}: no such file")
    return FlightSettings.from_mapping(dict(
        autopilot=args.autopilot, flavor=args.flavor, mode=args.mode, speedup=_speedup(args),
        seed=args.seed, signing_key=args.signing_key, origin=frame.origin, projection=frame.projection,
        gps_noise_h_m=noise[0], gps_noise_v_m=noise[-1], vehicle_accel_mps2=args.vehicle_accel,
        wind_north_mps=wind[0], wind_east_mps=wind[1], gust_mps=args.gust,
        tolerances=_tolerances(args.tolerance), connect_timeout_s=args.connect_timeout,
        link_timeout_s=args.link_timeout,
        tlog=args.tlog, rrd=args.rrd, **_fence_settings(args)))


def print_summary(doc: dict, out=sys.stdout) -> None:
    """The flight in a few lines: verdicts, errors, energy, times, files."""
    flown, timing = doc["flown"], doc["timing"]
    print(f"flight: {doc['overall']}  ({doc['mission']['mode']} mode, {doc['vehicle']['flavor']} "
          f"{'mock' if doc['vehicle']['own_mock'] else 'autopilot'}"
          f"{', signed' if doc['vehicle']['signed'] else ''}; {doc['mission']['items']} items uploaded "
          f"in {doc['mission']['upload_s']:.2f} s, verified by download)", file=out)
    for c in doc["checks"]:
        print(f"  {c['verdict']:<12} {c['id']:<11} {c['message']}", file=out)
    feas = doc["feasibility"]
    if feas["waypoints_over_limit"]:
        ref = feas["reference"]
        closest = (f"; the streamed reference, the closest one within {ref['accel_limit_mps2']:g} m/s², "
                   f"misses a slot point by up to {ref['max_deviation_m']:.1f} m") if ref else ""
        print(f"  note: the plan implies up to {feas['max_required_accel_mps2']:.1f} m/s² (waypoint "
              f"{feas['worst_waypoint']}); {feas['waypoints_over_limit']} waypoint(s) exceed the "
              f"vehicle's {feas['vehicle_accel_mps2']:g} m/s²{closest}", file=out)
    print(f"  flown {timing['sim_s']:.1f} s of vehicle time in {timing['wall_s']:.1f} s wall "
          f"(x{timing['speedup_achieved'] or 0:.1f}); max position error "
          f"{flown.get('max_position_error_m', float('nan')):.2f} m", file=out)
    files = [f"{k} {v}" for k, v in doc["files"].items() if v]
    if files:
        print("  wrote " + ", ".join(files), file=out)


def _outputs_writable(outputs, inputs) -> None:
    """Raise FileError unless every given output path can be written and is none of the inputs
    nor another output (checked before flying)."""
    from foundation.io import ensure_writable

    others = dict(inputs)
    for path, what in outputs:
        if path is not None:
            ensure_writable(path, what, inputs=others)
            others[what] = path


def run_fly(args) -> int:
    from linksim.flight.bridge.connection import BridgeError
    from linksim.flight.session import FlightError, fly_plan
    from linksim.mavproto.local_frame import OriginError
    from linksim.flight.flight_settings import FlightSettingsError

    from foundation.io import FileError, write_json_atomic
    from foundation.keys import MAVLINK_SIGNING, PLAN_SIGNING, read_key_file
    from planner.plan import PlanError, read_plan_document

    try:
        sign_key = read_key_file(args.sign_key, PLAN_SIGNING)
        doc = read_plan_document(args.plan, allow_edited=args.allow_edited, sign_key=sign_key)
        settings = _settings(args)
        _outputs_writable(((args.output, "flight document"), (args.tlog, "telemetry log"),
                           (args.rrd, "rerun recording")),
                          {"plan file": args.plan, "signing key": args.sign_key,
                           "MAVLink signing key": args.signing_key})
        read_key_file(settings.signing_key, MAVLINK_SIGNING)  # refused here, before the mock starts
    except (PlanError, OriginError, FlightSettingsError, FileError, ValueError) as err:
        return bad_input(err, "fly")  # OperatingAreaError is a ValueError
    try:
        flight = fly_plan(doc, settings, allow_edited=args.allow_edited, sign_key=sign_key)
        write_json_atomic(flight, args.output)
    except (FlightError, BridgeError) as err:
        print(f"fly: flight not completed: {' '.join(str(err).split())}", file=sys.stderr)
        return ExitCode.INCONCLUSIVE
    except FileError as err:  # the telemetry log, recording or document refused (/dev/full)
        return bad_input(err, "fly")
    if flight["plan"]["integrity"] in ("edited", "unsealed"):
        print(f"note: {args.plan} is {flight['plan']['integrity']} (flown with --allow-edited); the "
              f"flight document says so")
    print_summary(flight)
    print(f"  -> {args.output}")
    return verdict_exit_code(flight["overall"])


def _export_mission(args, *, home_item: bool, output: str, what: str):
    """(plan, frame, the mission the flight uploads, the operating area or None) for an export
    written to ``output`` (checked first: writable, and none of the command's inputs); raises the
    one-line errors the export commands report."""
    from linksim.flight.mission_builder import flight_mission, flight_profile
    from linksim.flight.operating_area import flight_operating_area
    from linksim.flight.flight_settings import FlightSettings

    from foundation.io import ensure_writable
    from foundation.keys import PLAN_SIGNING, read_key_file
    from planner.plan import load_plan

    ensure_writable(output, what, inputs=_export_inputs(args))
    plan = load_plan(args.plan, allow_edited=args.allow_edited, sign_key=read_key_file(args.sign_key, PLAN_SIGNING))
    frame = _frame(args)
    settings = FlightSettings.from_mapping(dict(origin=frame.origin, projection=frame.projection,
                                                **_fence_settings(args)))
    profile = flight_profile(plan, settings.runup_accel, settings.runup_margin)
    layout = flight_mission(profile, frame, settings, home_item=home_item)
    area = flight_operating_area(profile, frame, settings) if settings.geofence else None
    return plan, frame, layout, area


def _export_inputs(args) -> dict:
    """The files an export reads, which no output of it may be."""
    return {"plan file": args.plan, "signing key": args.sign_key}


def _export_errors():
    from linksim.mavproto.local_frame import OriginError
    from linksim.flight.mission_builder import MissionBuildError
    from linksim.flight.operating_area import OperatingAreaError
    from linksim.flight.flight_settings import FlightSettingsError

    from foundation.io import FileError
    from planner.plan import PlanError

    return PlanError, OriginError, MissionBuildError, FileError, OperatingAreaError, FlightSettingsError


def run_export_qgc(args) -> int:
    from linksim.flight.qgc import write_qgc_plan

    try:
        plan, frame, layout, area = _export_mission(args, home_item=False, output=args.output,
                                                    what="QGroundControl plan")
        write_qgc_plan(args.output, layout.items, plan.scenario.q_I, frame, flavor=args.flavor,
                       geofence=None if area is None else area.geofence)
    except _export_errors() as err:
        return bad_input(err, "export-qgc")
    fence = "" if area is None else f", operating-area fence of {len(area.vertices_xy)} vertices"
    print(f"export-qgc: {len(layout.items)} mission items ({plan.scenario.N} slots){fence} -> {args.output}")
    return ExitCode.SUCCESS


def run_export_waypoints(args) -> int:
    from linksim.flight.waypoints import fence_companion_path, write_waypoints
    from linksim.mavproto.fence import fence_items

    from foundation.io import ensure_writable, output_target

    fence_path = None
    try:
        plan, frame, layout, area = _export_mission(args, home_item=True, output=args.output,
                                                    what="waypoint file")
        outputs = [(args.output, layout.items, True)]
        if area is not None:
            fence_path = fence_companion_path(args.output) if args.fence_output is None else args.fence_output
            ensure_writable(fence_path, "fence file", inputs={**_export_inputs(args), "waypoint file": args.output})
            outputs.append((fence_path, fence_items(area.geofence), False))
        # a device (/dev/full) may refuse data as it is written: write into it before any file
        for path, items, home in sorted(outputs, key=lambda out: output_target(out[0])[1] != "device"):
            write_waypoints(path, items, home_at_seq0=home)
    except _export_errors() as err:
        return bad_input(err, "export-waypoints")
    print(f"export-waypoints: {len(layout.items)} mission items, home at seq 0 ({plan.scenario.N} slots) "
          f"-> {args.output}")
    if fence_path is not None:
        print(f"  operating-area fence, {len(area.vertices_xy)} vertices -> {fence_path}")
    return ExitCode.SUCCESS


def run_import_qgc(args) -> int:
    from linksim.mavproto.local_frame import OriginError
    from linksim.flight.mission_builder import MissionBuildError
    from linksim.flight.mission_schedule import schedule_from_mission
    from linksim.flight.qgc import QGCPlanError, read_qgc_plan

    from foundation.io import FileError, ensure_writable, json_safe, write_json_atomic

    try:
        frame = _frame(args)
        items, home = read_qgc_plan(args.plan_file)
        sched = schedule_from_mission(items, frame)
        if args.output is not None:
            ensure_writable(args.output, "schedule", inputs={"QGroundControl plan": args.plan_file})
    except (QGCPlanError, OriginError, MissionBuildError, FileError) as err:
        return bad_input(err, "import-qgc")
    d1, d2 = sched.slot_lengths
    print(f"import-qgc: {len(items)} items, N1 = {sched.N1}, N2 = {sched.N2}, alpha = {sched.alpha:.6g}, "
          f"delta1 = {d1:.4g} s, delta2 = {d2:.4g} s, altitude {sched.altitude:g} m, "
          f"P_S {sched.P_S.min():.4g}..{sched.P_S.max():.4g} W, P_R {sched.P_R.min():.4g}..{sched.P_R.max():.4g} W")
    if args.output is not None:
        doc = {"home": home, **dataclasses.asdict(sched), "frame": frame.as_dict()}
        try:
            write_json_atomic(json_safe(doc), args.output)
        except FileError as err:
            return bad_input(err, "import-qgc")
        print(f"  -> {args.output}")
    return ExitCode.SUCCESS
