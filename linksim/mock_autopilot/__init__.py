"""A SITL-style MAVLink 2 mock autopilot (PX4 or ArduPilot flavour) that third-party clients
(MAVSDK 4.x, pymavlink ground stations, QGroundControl) accept unchanged.

MAVLink 2 only. pymavlink chooses its wire protocol when :mod:`pymavlink.mavutil` is first
imported, so importing this package sets ``MAVLINK20=1`` first. Import ``linksim.mock_autopilot``
before anything that imports mavutil (or export MAVLINK20=1); otherwise importing it raises
ImportError.

Modules are named by their role (the map is in docs/architecture.md); :mod:`.launch` is the
only one the bridge imports. What the mock shares with the ground station (dialect, origin and
projection, mode encodings, mission items) lives in :mod:`linksim.mavproto`; signing-key files
in :mod:`foundation.keys`.

Use: :class:`~.autopilot.MockAutopilot` in-process (tests; its docstring has the example),
:func:`~.launch.launch_autopilot` as a subprocess (the bridge), or ``python -m linksim
autopilot``. What a client reads back over MAVLink is in :mod:`.autopilot`, the ``--events``
file's lines in :mod:`.event_log`.
"""

from linksim.mavproto import dialect as _dialect  # noqa: F401  (sets MAVLINK20=1 first, or raises ImportError)
