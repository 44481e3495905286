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

Use: :class:`~.autopilot.MockAutopilot` in-process (tests; its docstring has the example),
:func:`~.launch.launch_autopilot` as a subprocess (the bridge), or ``python -m linksim
autopilot``. What a client reads back over MAVLink is in :mod:`.autopilot`, the ``--events``
file's lines in :mod:`.event_log`.
"""

from linksim.mavproto import dialect as _dialect  # noqa: F401  (sets MAVLINK20=1 first, or raises ImportError)
