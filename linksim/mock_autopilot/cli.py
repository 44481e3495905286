"""``python -m linksim autopilot``: run the mock autopilot until SIGINT/SIGTERM.

Argument handling and the process lifecycle only; the work is in :mod:`.autopilot`.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import threading
from dataclasses import replace

from foundation.cli import bad_input, mavlink_key_arg, mock_seed_arg


def register(subparsers, vehicle_source=None) -> None:
    """Add ``autopilot``. ``vehicle_source`` (a module with ``add_arguments(parser)`` and
    ``vehicle_values(args)``, e.g. :mod:`linksim.flight.autopilot_vehicle`) adds the options that
    give the vehicle its V_max, altitude and power model from elsewhere (a planner scenario):
    this package has no power formula and imports nothing from the planner."""
    p = subparsers.add_parser(
        "autopilot", help="run a SITL-style MAVLink mock autopilot (PX4 or ArduPilot flavour)",
        description="A MAVLink 2 mock autopilot that MAVSDK, QGroundControl and pymavlink accept: "
                    "heartbeat, telemetry, mission protocol, commands, offboard setpoints, "
                    "failsafes and signing, flying a point-mass multicopter on a simulated clock. "
                    "Prints one JSON 'ready' line on stdout when its links are open; stops on "
                    "SIGINT/SIGTERM.")
    p.add_argument("--flavor", choices=("px4", "ardupilot"), default="px4",
                   help="firmware to imitate (identity, mode encodings, parameter names)")
    p.add_argument("--url", action="append", default=[], metavar="URL",
                   help="pymavlink connection string (repeatable), e.g. udpin:127.0.0.1:14560 or "
                        "udpout:127.0.0.1:14550; none given: send like PX4 SITL to 127.0.0.1:14540 "
                        "(API) and 127.0.0.1:14550 (GCS)")
    p.add_argument("--unsigned-url", action="append", default=[], metavar="URL",
                   help="a link that accepts unsigned MAVLink even with --signing-key (for clients "
                        "without signing, e.g. MAVSDK); repeatable")
    p.add_argument("--speedup", type=float, default=1.0, metavar="K",
                   help="run the simulated clock K times faster than real time (default 1)")
    mavlink_key_arg(p)
    mock_seed_arg(p)
    p.add_argument("--origin", metavar="LAT,LON,ALT",
                   help="home/origin in degrees and m AMSL (default PX4 SITL's 47.397742,8.545594,488)")
    if vehicle_source is not None:
        vehicle_source.add_arguments(p)
    p.add_argument("--v-max", type=float, metavar="M/S", help="horizontal speed limit (overrides the scenario)")
    p.add_argument("--takeoff-alt", type=float, metavar="M", help="takeoff/RTL altitude above home (default H)")
    p.add_argument("--cruise-speed", type=float, metavar="M/S", help="mission cruise speed (default min(10, V_max))")
    p.add_argument("--accel", type=float, metavar="M/S2", help="horizontal acceleration limit (default 5)")
    p.add_argument("--wind", metavar="N,E", help="mean wind towards north,east in m/s (default 0,0)")
    p.add_argument("--gust", type=float, default=0.0, metavar="M/S", help="turbulence std per axis (default 0)")
    p.add_argument("--gps-noise", metavar="H[,V]", help="GPS noise std in m, horizontal[,vertical] (default 0)")
    p.add_argument("--gcs-timeout", type=float, default=5.0, metavar="S",
                   help="wall seconds without a GCS heartbeat before the link-loss failsafe (default 5)")
    p.add_argument("--failsafe-hold", type=float, default=5.0, metavar="S",
                   help="simulated seconds of HOLD before the link-loss RTL (default 5)")
    p.add_argument("--offboard-timeout", type=float, default=1.0, metavar="S",
                   help="wall seconds without a setpoint before the offboard failsafe (default 1)")
    p.add_argument("--peer-timeout", type=float, metavar="S",
                   help="wall seconds of silence after which a udpin client is forgotten and gets no "
                        "more telemetry until it sends again (default 30, links.PEER_TIMEOUT_S)")
    p.add_argument("--mission-timeout", type=float, default=0.5, metavar="S",
                   help="wall seconds before re-requesting a mission item (default 0.5)")
    p.add_argument("--mission-retries", type=int, default=5, metavar="N",
                   help="re-requests of one item before an upload is cancelled (default 5)")
    p.add_argument("--system-id", type=int, default=1, metavar="ID", help="MAVLink system id (default 1)")
    p.add_argument("--events", metavar="FILE", help="append every event as a JSON line to FILE")
    p.add_argument("-v", "--verbose", action="store_true", help="log events to stderr")
    p.set_defaults(run=run, vehicle_source=vehicle_source)


def _pair(text: str, name: str, n_min: int = 2) -> tuple:
    parts = [t.strip() for t in str(text).split(",")]
    try:
        values = tuple(float(t) for t in parts)
    except ValueError:
        raise ValueError(f"--{name} '{text}': expected comma-separated numbers") from None
    if not n_min <= len(values) <= 2:
        raise ValueError(f"--{name} '{text}': expected {'two' if n_min == 2 else 'one or two'} numbers")
    return values


def settings_from_args(args):
    """AutopilotSettings from parsed arguments (raises ValueError with a one-line message)."""
    from foundation.keys import MAVLINK_SIGNING, read_key_file
    from linksim.mavproto.local_frame import PX4_SITL_HOME, parse_home
    from linksim.mock_autopilot.mission_server import TransferSettings
    from linksim.mock_autopilot.settings import AutopilotSettings
    from foundation.io import ensure_writable

    if args.events is not None:  # never an input of this command: the log is appended to
        ensure_writable(args.events, "event log", inputs={"plan file": getattr(args, "plan", None),
                                                          "scenario file": getattr(args, "scenario", None),
                                                          "signing key": args.signing_key})
    from linksim.mock_autopilot.vehicle import Environment, VehicleLimits

    source = getattr(args, "vehicle_source", None)
    vehicle = source.vehicle_values(args) if source is not None else {}
    wind = _pair(args.wind, "wind") if args.wind else (0.0, 0.0)
    noise = _pair(args.gps_noise, "gps-noise", 1) if args.gps_noise else (0.0,)
    env = Environment(wind_north=wind[0], wind_east=wind[1], gust_std=args.gust,
                      gps_noise_h=noise[0], gps_noise_v=noise[-1])  # one value: both
    limits = VehicleLimits() if args.accel is None else VehicleLimits(a_max=args.accel)
    values = dict(
        flavor=args.flavor, urls=tuple(args.url), unsigned_urls=tuple(args.unsigned_url),
        speedup=args.speedup, seed=args.seed,
        origin=parse_home(args.origin) if args.origin else PX4_SITL_HOME,
        signing_key=read_key_file(args.signing_key, MAVLINK_SIGNING),
        system_id=args.system_id, environment=env, limits=limits,
        gcs_timeout=args.gcs_timeout, failsafe_hold=args.failsafe_hold,
        offboard_timeout=args.offboard_timeout,
        mission=TransferSettings(request_timeout=args.mission_timeout, max_retries=args.mission_retries),
        events_path=args.events)
    if args.peer_timeout is not None:
        values["peer_timeout"] = args.peer_timeout
    settings = _with_vehicle(AutopilotSettings(**values), **vehicle)  # the scenario's, then ours
    settings = _with_vehicle(settings, v_max=args.v_max, takeoff_alt=args.takeoff_alt)
    if args.cruise_speed is not None:
        settings = replace(settings, cruise_speed=args.cruise_speed)
    return settings


def _with_vehicle(settings, v_max=None, takeoff_alt=None, propulsion=None):
    """``settings`` flying a vehicle with speed limit ``v_max`` (the cruise speed capped at it),
    takeoff and RTL altitude ``takeoff_alt`` and the power model ``propulsion``, where given."""
    if v_max is not None:
        settings = replace(settings, limits=replace(settings.limits, v_max=v_max),
                           cruise_speed=min(settings.cruise_speed, v_max))
    if takeoff_alt is not None:
        settings = replace(settings, takeoff_alt=takeoff_alt, rtl_alt=takeoff_alt)
    if propulsion is not None:
        settings = replace(settings, propulsion=propulsion)
    return settings


def run(args) -> int:
    import logging

    from linksim.mock_autopilot.autopilot import MockAutopilot

    try:
        settings = settings_from_args(args)
    except (ValueError, OSError) as err:  # ScenarioError, PlanError, KeyFileError are ValueErrors
        return bad_input(err, "autopilot")
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s", stream=sys.stderr)
    ap = MockAutopilot(settings)
    try:
        ap.open()
    except ValueError as err:  # LinkError, or the events file
        return bad_input(err, "autopilot")
    stop = threading.Event()
    received: list = []

    def on_signal(signum, frame):
        received.append(signal.Signals(signum).name)
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    env = settings.environment
    print(json.dumps({"event": "ready", "pid": os.getpid(), "flavor": settings.flavor,
                      "speedup": settings.speedup, "links": [i.to_dict() for i in ap.links],
                      "environment": {"wind_north": env.wind_north, "wind_east": env.wind_east,
                                      "gust_std": env.gust_std, "gust_tau": env.gust_tau}}), flush=True)
    try:
        ap.run(stop)
    finally:
        ap.close()
    snap = ap.probe.snapshot()
    print(json.dumps({"event": "stopped", "signal": received[0] if received else None,
                      "sim_time": round(snap.sim_time, 3), "armed": snap.armed,
                      "executed_commands": len(ap.probe.executed_commands()),
                      "max_sim_lag": round(ap.max_sim_lag, 4), "loop_load_mean": round(ap.loop_load_mean, 3),
                      "signing": ap.probe.signing_counters().to_dict()}), flush=True)
    return 0
