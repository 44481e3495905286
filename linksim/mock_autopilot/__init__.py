"""A SITL-style MAVLink 2 mock autopilot (PX4 or ArduPilot flavour) that third-party clients
(MAVSDK 4.x, pymavlink ground stations, QGroundControl) accept unchanged.

MAVLink 2 only. pymavlink chooses its wire protocol when :mod:`pymavlink.mavutil` is first
imported, so importing this package sets ``MAVLINK20=1`` first. Import ``linksim.mock_autopilot``
before anything that imports mavutil (or export MAVLINK20=1); otherwise importing it raises
ImportError.

Layout (modules named by their role; the bridge's :mod:`linksim.flight.bridge` keeps MAVSDK's
plugin names): :mod:`.vehicle` (the point-mass multicopter, no MAVLink), :mod:`.navigator`
(modes and mission execution), :mod:`.mission_server` (the vehicle side of the mission
protocol), :mod:`.command_server` (COMMAND_LONG/INT), :mod:`.telemetry_streams` (messages,
streams and rates), :mod:`.parameter_server` (parameter protocol), :mod:`.signing` (MAVLink 2
signing), :mod:`.links`, :mod:`.offboard_setpoints` (streamed setpoints and their timeout),
:mod:`.failsafe` (ground-link loss), :mod:`.geofence` (stored fences and rally points, breach
actions, RTL destination), :mod:`.power` (the power model passed in, and the sampled default),
:mod:`.routing` (the message routing table the services fill), :mod:`.event_log`,
:mod:`.settings`, :mod:`.autopilot` (the process: services, links, the loop), :mod:`.probe`
(read-only views for tests), :mod:`.launch` (subprocess helper; the only module the bridge
imports), :mod:`.cli` (``python -m linksim autopilot``). What the mock shares with the ground
station (dialect, origin and projection, mode encodings, mission items) lives in
:mod:`linksim.mavproto`; signing-key files in :mod:`foundation.keys`.

In-process::

    from linksim.mock_autopilot.autopilot import MockAutopilot
    from linksim.mock_autopilot.settings import AutopilotSettings
    from linksim.mock_autopilot.vehicle import VehicleLimits
    from linksim.flight.mock_vehicle import Propulsion   # the planner's power, passed in
    sc = plan.scenario
    settings = AutopilotSettings(flavor="px4", urls=("udpin:127.0.0.1:0",), speedup=20, seed=1,
                                 limits=VehicleLimits(v_max=sc.V_max), takeoff_alt=sc.H,
                                 cruise_speed=min(10.0, sc.V_max), propulsion=Propulsion.from_scenario(sc))
    with MockAutopilot(settings) as ap:          # start() binds the ports, runs a thread
        url = ap.links[0].client_url()             # "udpout:127.0.0.1:PORT"  (pymavlink)
        url = ap.links[0].client_url("mavsdk")     # "udpout://127.0.0.1:PORT" (MAVSDK)
        ...fly...
        ap.probe.executed_commands()   # [ExecutedCommand(seq, command, params(p1..p7), sim_time, detail)]
        ap.probe.snapshot()            # VehicleSnapshot: sim_time, armed, mode, NED, lat/lon, energy_j...
        ap.probe.events("failsafe_gcs_link_lost"), ap.probe.signing_counters(), ap.probe.link_stats()
        ap.probe.wait_until(lambda s: s.landed and not s.armed, timeout=10)

Subprocess::

    from linksim.mock_autopilot.launch import launch_autopilot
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
parameters, is appended to FILE as a JSON line (:mod:`.event_log`).
"""

from linksim.mavproto import dialect as _dialect  # noqa: F401  (sets MAVLINK20=1 first, or raises ImportError)
