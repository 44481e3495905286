"""A SITL-style MAVLink 2 mock autopilot (PX4 or ArduPilot flavour) that third-party clients
(MAVSDK 4.x, pymavlink ground stations, QGroundControl) accept unchanged.

MAVLink 2 only. pymavlink chooses its wire protocol when :mod:`pymavlink.mavutil` is first
imported, so importing this package sets ``MAVLINK20=1`` first. Import ``linksim.mock_autopilot``
before anything that imports mavutil (or export MAVLINK20=1); otherwise importing it raises
ImportError.

Layout (one module per service, as MAVSDK's plugins): :mod:`.vehicle` (the point-mass
multicopter, no MAVLink), :mod:`.navigator` (modes and mission execution), :mod:`.mission`
(mission protocol), :mod:`.command` (COMMAND_LONG/INT), :mod:`.telemetry` (streams and rates),
:mod:`.params` (parameter protocol), :mod:`.signing` (MAVLink 2 signing), :mod:`.links`,
:mod:`.offboard` (streamed setpoints and their timeout), :mod:`.failsafe` (ground-link loss),
:mod:`.geofence` (stored fences and rally points, breach actions, RTL destination),
:mod:`.power` (the power model passed in, and the sampled default),
:mod:`.autopilot` (the process: scheduler, dispatch), :mod:`.launch` (subprocess helper),
:mod:`.cli` (``python -m linksim autopilot``). What the mock shares with the ground station
(dialect, origin and projection, mode encodings, mission items, key files) lives in
:mod:`linksim.mavproto`.

Stable Python API (for tests and the bridge):

In-process::

    from linksim.mock_autopilot import MockAutopilot, AutopilotSettings, VehicleLimits
    from linksim.flight.autopilot_vehicle import Propulsion   # the planner's power, passed in
    sc = plan.scenario
    settings = AutopilotSettings(flavor="px4", urls=("udpin:127.0.0.1:0",), speedup=20, seed=1,
                                 limits=VehicleLimits(v_max=sc.V_max), takeoff_alt=sc.H,
                                 cruise_speed=min(10.0, sc.V_max), propulsion=Propulsion.from_scenario(sc))
    with MockAutopilot(settings) as ap:          # start() binds the ports, runs a thread
        url = ap.links[0].client_url()             # "udpout:127.0.0.1:PORT"  (pymavlink)
        url = ap.links[0].client_url("mavsdk")     # "udpout://127.0.0.1:PORT" (MAVSDK)
        ...fly...
        ap.executed_commands()   # [ExecutedCommand(seq, command, params(p1..p7), sim_time, detail)]
        ap.snapshot()            # VehicleSnapshot: sim_time, armed, mode, NED, lat/lon, energy_j...
        ap.events("failsafe_gcs_link_lost"), ap.signing_counters(), ap.link_stats()
        ap.wait_until(lambda s: s.landed and not s.armed, timeout=10)

Subprocess::

    from linksim.mock_autopilot import launch_autopilot
    with launch_autopilot(["udpin:127.0.0.1:0"], flavor="px4", speedup=20, seed=1,
                          extra_args=["--plan", "plan.json", "--events", "ev.jsonl"]) as proc:
        proc.pid, proc.ports, proc.client_url(0, "mavsdk")
    # leaving the block sends SIGTERM and waits (bounded); proc.stopped has the final counters

What the bridge can read back over MAVLink: every immediate mission item executed
(DO_CHANGE_SPEED, MAV_CMD_USER_1..5) is announced as ``NAMED_VALUE_INT(name="MIS_EXEC",
value=seq, time_boot_ms=simulated ms)`` plus a STATUSTEXT ``"MIS_EXEC seq=S cmd=C t=T"``;
every completed item as MISSION_ITEM_REACHED and ``NAMED_VALUE_INT("MIS_REACH", seq)``. All
``time_boot_ms``/``time_usec`` fields are simulated time since boot. With ``--events FILE``
(or ``events_path``) every event, including ``mission_command_executed`` with all seven
parameters, is appended to FILE as a JSON line.
"""

import os as _os

_os.environ.setdefault("MAVLINK20", "1")

from linksim.mavproto.dialect import mavlink, mavutil  # noqa: E402
from linksim.mock_autopilot.autopilot import (  # noqa: E402
    PX4_SITL_URLS, AutopilotSettings, Event, MockAutopilot, VehicleSnapshot)
from linksim.mavproto.geo import PX4_SITL_HOME, Origin, deg_e7, global_from_ned, ned_from_global  # noqa: E402
from linksim.mock_autopilot.launch import AutopilotLaunchError, AutopilotProcess, launch_autopilot  # noqa: E402
from linksim.mock_autopilot.links import LinkError, LinkInfo  # noqa: E402
from linksim.mock_autopilot.mission import MissionItem, TransferSettings  # noqa: E402
from linksim.mock_autopilot.navigator import ExecutedCommand  # noqa: E402
from linksim.mock_autopilot.signing import SigningCounters, SigningKeyError, load_key, write_key  # noqa: E402
from linksim.mock_autopilot.power import DEFAULT_POWER, PowerCurve, PowerModel  # noqa: E402
from linksim.mock_autopilot.vehicle import Battery, Environment, VehicleLimits  # noqa: E402

__all__ = [
    "DEFAULT_POWER", "AutopilotLaunchError", "AutopilotProcess", "AutopilotSettings", "Battery",
    "Environment", "Event", "ExecutedCommand", "LinkError", "LinkInfo", "MissionItem", "MockAutopilot",
    "Origin", "PX4_SITL_HOME", "PX4_SITL_URLS", "PowerCurve", "PowerModel", "SigningCounters",
    "SigningKeyError", "TransferSettings", "VehicleLimits", "VehicleSnapshot", "deg_e7",
    "global_from_ned", "launch_autopilot", "load_key", "mavlink", "mavutil", "ned_from_global",
    "write_key",
]
