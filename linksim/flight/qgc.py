"""QGroundControl ``.plan`` files: export a plan's mission, read one back.

The file is QGroundControl's JSON plan format (``fileType`` "Plan", ``version`` 1, mission
``version`` 2; see QGroundControl's developer guide, "Plan File Format"). Every mission item of
:func:`linksim.flight.mission_builder.build_mission` becomes one ``SimpleItem`` with its
``command``, ``frame``, ``autoContinue`` and seven ``params`` (NaN written as ``null``, as
QGroundControl does). Positional items (frame 3, GLOBAL_RELATIVE_ALT) store latitude and
longitude in degrees in params 5 and 6 and the height above home in param 7; the USER_1 /
USER_2 items carrying the phase switch and the powers keep their layout (frame 2, MISSION).
``plannedHomePosition`` is q_I at the origin's ground altitude (AMSL, m). ``geoFence`` holds
the flight's operating area (:mod:`linksim.flight.operating_area`) as QGroundControl writes a
fence: ``polygons`` of ``{"inclusion", "polygon": [[lat, lon], ...], "version": 1}`` and
``circles`` of ``{"inclusion", "circle": {"center": [lat, lon], "radius"}, "version": 1}``;
``rallyPoints`` an empty ``points`` list (a flight has no rally points).

A ``.plan`` file has no place for the plan's local frame: :func:`read_qgc_plan` returns the
items, and decoding them into plan coordinates needs the same ``--origin`` (and projection)
the export used.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from foundation.io import read_json_file
from linksim.flight.geodesy import PlanFrame
from linksim.mavproto.dialect import mavlink
from linksim.mavproto.fence import Geofence
from linksim.mavproto.local_frame import from_degE7, to_degE7
from linksim.mavproto.mission_items import GLOBAL_FRAMES, MissionItem

#: MAV_AUTOPILOT values QGroundControl writes as ``firmwareType``.
FIRMWARE_TYPES = {"px4": 12, "ardupilot": 3}
ALTITUDE_MODE_RELATIVE = 1


class QGCPlanError(ValueError):
    """A ``.plan`` file is unreadable or not a mission we can read; ``str(err)`` is one line."""


def _param(value: float) -> float | None:
    return None if math.isnan(value) else float(value)


def _item_to_json(item: MissionItem, jump_id: int) -> dict[str, Any]:
    if item.frame in GLOBAL_FRAMES:
        x, y = float(from_degE7(item.x)), float(from_degE7(item.y))
    else:
        x, y = float(item.x), float(item.y)
    out: dict[str, Any] = {
        "autoContinue": bool(item.autocontinue),
        "command": int(item.command),
        "doJumpId": jump_id,
        "frame": int(item.frame),
        "params": [_param(item.param1), _param(item.param2), _param(item.param3),
                   _param(item.param4), x, y, _param(item.z)],
        "type": "SimpleItem",
    }
    if item.frame == mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT:
        out.update({"AMSLAltAboveTerrain": None, "Altitude": float(item.z),
                    "AltitudeMode": ALTITUDE_MODE_RELATIVE})
    return out


def geofence_json(fence: Geofence | None) -> dict[str, Any]:
    """A fence as the ``.plan``'s ``geoFence`` object (empty lists for no fence)."""
    fence = fence or Geofence()
    return {"circles": [{"circle": {"center": [float(c.center[0]), float(c.center[1])], "radius": float(c.radius_m)},
                         "inclusion": bool(c.inclusion), "version": 1} for c in fence.circles],
            "polygons": [{"inclusion": bool(p.inclusion), "polygon": [[float(a), float(b)] for a, b in p.vertices],
                          "version": 1} for p in fence.polygons],
            "version": 2}


def qgc_plan_document(items, home_xy, frame: PlanFrame, *, flavor: str = "px4",
                      geofence: Geofence | None = None) -> dict[str, Any]:
    """The ``.plan`` JSON document of mission ``items`` (a home item at seq 0 is left out:
    QGroundControl keeps home in ``plannedHomePosition``), with ``geofence`` if given."""
    if flavor not in FIRMWARE_TYPES:
        raise QGCPlanError(f"flavor must be one of {sorted(FIRMWARE_TYPES)}, got {flavor!r}")
    lat, lon, _ = frame.to_geodetic(np.asarray(home_xy, dtype=float), 0.0)
    mission_items = [it for it in items if not (it.seq == 0 and it.frame == mavlink.MAV_FRAME_GLOBAL)]
    return {
        "fileType": "Plan",
        "geoFence": geofence_json(geofence),
        "groundStation": "QGroundControl",
        "mission": {
            "cruiseSpeed": 15.0,
            "firmwareType": FIRMWARE_TYPES[flavor],
            "globalPlanAltitudeMode": ALTITUDE_MODE_RELATIVE,
            "hoverSpeed": 5.0,
            "items": [_item_to_json(it, k + 1) for k, it in enumerate(mission_items)],
            "plannedHomePosition": [float(lat), float(lon), float(frame.origin.alt_m)],
            "vehicleType": mavlink.MAV_TYPE_QUADROTOR,
            "version": 2,
        },
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }


def write_qgc_plan(path, items, home_xy, frame: PlanFrame, **kwargs) -> Path:
    """Write a ``.plan`` file atomically; returns the path."""
    from foundation.io import write_json_atomic

    return write_json_atomic(qgc_plan_document(items, home_xy, frame, **kwargs), path)


def _number(value: Any, where: str, allow_null: bool = True) -> float:
    if value is None and allow_null:
        return float("nan")
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise QGCPlanError(f"{where}: expected a number, got {value!r}")
    return float(value)


def _check_lat_lon(lat: float, lon: float, where: str) -> None:
    if not -90.0 <= lat <= 90.0:
        raise QGCPlanError(f"{where}: latitude {lat:g} is outside [-90, 90] degrees")
    if not -180.0 <= lon <= 180.0:
        raise QGCPlanError(f"{where}: longitude {lon:g} is outside [-180, 180] degrees")


def items_from_qgc_document(doc: Any, source: str = "plan") -> tuple[list[MissionItem], list[float]]:
    """Mission items (seq from 0) and ``plannedHomePosition`` of a ``.plan`` document."""
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan":
        raise QGCPlanError(f"{source}: not a QGroundControl plan (fileType must be \"Plan\")")
    mission = doc.get("mission")
    if not isinstance(mission, dict) or not isinstance(mission.get("items"), list):
        raise QGCPlanError(f"{source}: 'mission/items' missing or not a list")
    if mission.get("version") != 2:
        raise QGCPlanError(f"{source}: mission version {mission.get('version')!r} not supported (expected 2)")
    home = mission.get("plannedHomePosition")
    if not (isinstance(home, list) and len(home) == 3):
        raise QGCPlanError(f"{source}: 'mission/plannedHomePosition' must be [lat, lon, alt]")
    home = [_number(v, f"{source}: mission/plannedHomePosition", allow_null=False) for v in home]
    _check_lat_lon(home[0], home[1], f"{source}: mission/plannedHomePosition")
    items = []
    for k, raw in enumerate(mission["items"]):
        where = f"{source}: mission/items/{k}"
        if not isinstance(raw, dict):
            raise QGCPlanError(f"{where}: not an object")
        if raw.get("type") != "SimpleItem":
            raise QGCPlanError(f"{where}: type {raw.get('type')!r} not supported (only SimpleItem)")
        params = raw.get("params")
        if not (isinstance(params, list) and len(params) == 7):
            raise QGCPlanError(f"{where}: 'params' must be a list of 7 values")
        p = [_number(v, f"{where}/params/{i}") for i, v in enumerate(params)]
        for key in ("command", "frame"):
            if not isinstance(raw.get(key), int) or isinstance(raw.get(key), bool):
                raise QGCPlanError(f"{where}: '{key}' must be an integer, got {raw.get(key)!r}")
        command, frame = raw["command"], raw["frame"]
        if frame in GLOBAL_FRAMES:
            if math.isnan(p[4]) or math.isnan(p[5]):
                raise QGCPlanError(f"{where}: a positional item needs latitude and longitude")
            _check_lat_lon(p[4], p[5], f"{where}/params")
            x, y = int(to_degE7(p[4])), int(to_degE7(p[5]))
        else:
            x = 0 if math.isnan(p[4]) else int(round(p[4]))
            y = 0 if math.isnan(p[5]) else int(round(p[5]))
        items.append(MissionItem(seq=k, command=command, frame=frame, param1=p[0], param2=p[1],
                                 param3=p[2], param4=p[3], x=x, y=y, z=p[6],
                                 autocontinue=int(bool(raw.get("autoContinue", True)))))
    if not items:
        raise QGCPlanError(f"{source}: the mission has no items")
    return items, home


def read_qgc_plan(path) -> tuple[list[MissionItem], list[float]]:
    """Read a ``.plan`` file: (mission items, plannedHomePosition [lat, lon, alt])."""
    doc = read_json_file(path, QGCPlanError, "file")
    return items_from_qgc_document(doc, str(path))
