"""Mission Planner / MAVProxy waypoint files: the text format "QGC WPL 110".

One header line ``QGC WPL 110``, then one line per item, tab-separated::

    seq  current  frame  command  param1  param2  param3  param4  x  y  z  autocontinue

(pymavlink's ``mavwp.MAVWPLoader`` reads it, as MAVProxy's ``wp load`` and Mission Planner do).
A mission file holds ArduPilot's layout: home at seq 0 (frame 0, GLOBAL, altitude AMSL; the
vehicle replaces it with its own home), marked ``current`` = 1 as Mission Planner writes it,
then the items exactly as :func:`linksim.flight.mission_builder.flight_mission` uploads them.

Numbers are written so that reading them back gives the uploaded item bit for bit, not as
``mavwp``'s own ``save`` does (``%f``: six decimals, 0.1 m of latitude): latitude and
longitude of global frames from their degE7 integers with seven decimals, parameters and
altitudes as the shortest decimal that reads back as the same double, NaN (the mission's
"unchanged" yaw) as ``NaN`` (what Mission Planner writes and Python reads).

A fence file is the same format with the fence's items (``mission_type`` FENCE: polygon
vertices, circles) and no home line — what MAVProxy's ``fence load`` and Mission Planner's
fence import read.
"""

from __future__ import annotations

import math
from pathlib import Path

from linksim.mavproto.mission_items import GLOBAL_FRAMES, MissionItem
from foundation.io import write_text_atomic

HEADER = "QGC WPL 110"


def _number(value: float) -> str:
    return "NaN" if math.isnan(value) else repr(float(value))


def _degrees(value_e7: int) -> str:
    """A degE7 integer as exact decimal degrees (seven decimals: a double resolves 1e-7 degrees
    far below their rounding)."""
    return f"{int(value_e7) / 1e7:.7f}"


def item_line(item: MissionItem, current: int = 0) -> str:
    """One item as a QGC WPL 110 line (no newline)."""
    if item.frame in GLOBAL_FRAMES:
        x, y = _degrees(item.x_int()), _degrees(item.y_int())
    else:
        x, y = _number(item.x_float()), _number(item.y_float())
    fields = [str(item.seq), str(current), str(item.frame), str(item.command),
              *(_number(p) for p in (item.param1, item.param2, item.param3, item.param4)),
              x, y, _number(item.z), str(item.autocontinue)]
    return "\t".join(fields)


def waypoints_text(items, *, home_at_seq0: bool = True) -> str:
    """The QGC WPL 110 text of ``items`` (seq 0 is marked current when it is the home item)."""
    lines = [HEADER]
    for k, item in enumerate(items):
        lines.append(item_line(item, current=1 if home_at_seq0 and k == 0 else 0))
    return "\n".join(lines) + "\n"


def write_waypoints(path, items, *, home_at_seq0: bool = True) -> Path:
    """Write ``items`` as a QGC WPL 110 file atomically; returns the path."""
    return write_text_atomic(path, waypoints_text(items, home_at_seq0=home_at_seq0))


def fence_companion_path(path) -> Path:
    """Where the fence file of mission file ``path`` goes: ``NAME.fence.waypoints`` beside it."""
    path = Path(path)
    return path.with_name(path.stem + ".fence.waypoints")
