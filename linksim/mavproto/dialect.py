"""The one place that imports :mod:`pymavlink.mavutil`, after MAVLink 2 has been forced on.

pymavlink picks its wire protocol when :mod:`pymavlink.mavutil` is first imported: MAVLink 1
unless ``MAVLINK20`` is in the environment. A MAVLink 1 vehicle is never discovered by MAVSDK,
so :mod:`linksim.mock_autopilot` sets ``MAVLINK20=1`` before importing this module. If another module
imported mavutil earlier without it, the wire protocol is already MAVLink 1 and cannot be
changed safely: importing this module then raises :class:`ImportError` naming the fix.
"""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402  (must follow the environment change)

mavlink = mavutil.mavlink

if mavlink.WIRE_PROTOCOL_VERSION != "2.0":
    raise ImportError(
        "linksim.mock_autopilot needs MAVLink 2, but pymavlink.mavutil was imported before MAVLINK20=1 "
        "was set; import linksim.mock_autopilot first or set MAVLINK20=1 in the environment")

__all__ = ["mavutil", "mavlink"]
