"""Geofences and rally points as the mission protocol carries them, and the geometry both ends
of the link judge them by.

Items (MAVLink common.xml; ``mission_type`` FENCE = 1, RALLY = 2; a global frame, x/y the
vertex or centre in degrees, as degE7 in MISSION_ITEM_INT):

- ``NAV_FENCE_POLYGON_VERTEX_INCLUSION`` (5001) / ``_EXCLUSION`` (5002): one vertex; param1 the
  polygon's vertex count (>= 3), repeated on every vertex; consecutive vertices of one command
  and count form one polygon (param2 of an inclusion vertex is PX4's inclusion group, kept);
- ``NAV_FENCE_CIRCLE_INCLUSION`` (5003) / ``_EXCLUSION`` (5004): the centre; param1 the radius
  in m (> 0);
- ``NAV_RALLY_POINT`` (5100): a rally ("safe") point; z its altitude above home, m.

:class:`Geofence` and :class:`RallyPoint` are these items decoded; :func:`fence_items` and
:func:`rally_items` encode them again (frame GLOBAL, as QGroundControl and pymavlink's ``mavwp``
write them); :class:`FenceError` is how a bad list is refused.

**Geometry** is in a local plane in metres (any right-handed orthonormal one: the mock's
north/east, the plan's east/north), reached through a ``to_local(lat, lon) -> (u, v)`` function
the caller gives. :meth:`LocalFence.clearance` is the signed distance to a breach: positive
while the vehicle is allowed where it is (inside the inclusion zones, outside the exclusion
zones), negative by how far it is out. Several inclusion zones combine as each firmware reads
them: PX4 as a union (inside at least one), ArduPilot as an intersection (inside every one).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Iterable, Sequence

import numpy as np

from linksim.mavproto.dialect import mavlink
from linksim.mavproto.local_frame import deg_e7
from linksim.mavproto.mission_items import GLOBAL_FRAMES, MissionItem

POLYGON_INCLUSION = mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
POLYGON_EXCLUSION = mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
CIRCLE_INCLUSION = mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION
CIRCLE_EXCLUSION = mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
RALLY_POINT = mavlink.MAV_CMD_NAV_RALLY_POINT
POLYGON_COMMANDS = (POLYGON_INCLUSION, POLYGON_EXCLUSION)
CIRCLE_COMMANDS = (CIRCLE_INCLUSION, CIRCLE_EXCLUSION)
FENCE_COMMANDS = POLYGON_COMMANDS + CIRCLE_COMMANDS
MISSION_TYPE_FENCE = mavlink.MAV_MISSION_TYPE_FENCE
MISSION_TYPE_RALLY = mavlink.MAV_MISSION_TYPE_RALLY

#: How several inclusion zones combine (see the module docstring).
INCLUSION_ANY, INCLUSION_ALL = "any", "all"

LatLon = tuple[float, float]


class FenceError(ValueError):
    """A fence or rally item list an autopilot refuses: ``result`` is the MAV_MISSION_RESULT
    it answers, ``seq`` the first offending item; ``str(err)`` is one line."""

    def __init__(self, message: str, result: int, seq: int):
        super().__init__(message)
        self.result, self.seq = result, seq


@dataclass(frozen=True)
class FencePolygon:
    """A polygon zone: vertices (lat, lon) in degrees, in order; inclusion or exclusion."""

    vertices: tuple[LatLon, ...]
    inclusion: bool = True
    group: int = 0  # PX4's inclusion group (param2), kept for a faithful download


@dataclass(frozen=True)
class FenceCircle:
    """A circular zone: centre (lat, lon) in degrees and radius in m."""

    center: LatLon
    radius_m: float
    inclusion: bool = True
    group: int = 0


@dataclass(frozen=True)
class Geofence:
    """The zones of one fence (an empty fence has none)."""

    polygons: tuple[FencePolygon, ...] = ()
    circles: tuple[FenceCircle, ...] = ()

    @property
    def empty(self) -> bool:
        return not self.polygons and not self.circles

    def local(self, to_local: Callable, inclusion: str = INCLUSION_ANY) -> "LocalFence":
        """This fence in a local plane (``to_local(lat, lon) -> (u, v)`` in m, vectorized)."""
        polygons = []
        for p in self.polygons:
            lat, lon = np.array(p.vertices, dtype=float).T
            u, v = to_local(lat, lon)
            polygons.append((np.column_stack([u, v]), p.inclusion))
        circles = []
        for c in self.circles:
            u, v = to_local(np.array([c.center[0]]), np.array([c.center[1]]))
            circles.append((np.array([float(u[0]), float(v[0])]), float(c.radius_m), c.inclusion))
        return LocalFence(tuple(polygons), tuple(circles), inclusion)


@dataclass(frozen=True)
class RallyPoint:
    """A rally ("safe") point: latitude, longitude (deg) and altitude above home (m)."""

    lat: float
    lon: float
    alt: float


# ---------------------------------------------------------------------- items
def _latlon(item: MissionItem) -> LatLon:
    return item.x_float(), item.y_float()


def fence_item_result(item: MissionItem) -> int:
    """The MAV_MISSION_RESULT for one fence item on its own (MAV_MISSION_ACCEPTED if valid)."""
    if item.command not in FENCE_COMMANDS:
        return mavlink.MAV_MISSION_UNSUPPORTED
    result = _positioned_result(item)
    if result:
        return result
    smallest = 3 if item.command in POLYGON_COMMANDS else 0  # vertex count / radius in m
    if not (math.isfinite(item.param1) and item.param1 > 0 and item.param1 >= smallest):
        return mavlink.MAV_MISSION_INVALID_PARAM1
    return mavlink.MAV_MISSION_ACCEPTED


def rally_item_result(item: MissionItem) -> int:
    """The MAV_MISSION_RESULT for one rally item (MAV_MISSION_ACCEPTED if valid)."""
    if item.command != RALLY_POINT:
        return mavlink.MAV_MISSION_UNSUPPORTED
    result = _positioned_result(item)
    if result:
        return result
    return mavlink.MAV_MISSION_ACCEPTED if math.isfinite(item.z) else mavlink.MAV_MISSION_INVALID_PARAM7


def _positioned_result(item: MissionItem) -> int:
    """0 if the item is in a global frame with a valid latitude and longitude, else the error."""
    if item.frame not in GLOBAL_FRAMES:
        return mavlink.MAV_MISSION_UNSUPPORTED_FRAME
    lat, lon = _latlon(item)
    if not (math.isfinite(lat) and -90.0 <= lat <= 90.0):
        return mavlink.MAV_MISSION_INVALID_PARAM5_X
    if not (math.isfinite(lon) and -180.0 <= lon <= 180.0):
        return mavlink.MAV_MISSION_INVALID_PARAM6_Y
    return 0


def geofence_from_items(items: Sequence[MissionItem]) -> Geofence:
    """Decode a fence item list (raises :class:`FenceError` for a bad list, e.g. a polygon
    whose vertex count does not match its param1)."""
    polygons, circles = [], []
    k = 0
    while k < len(items):
        item = items[k]
        result = fence_item_result(item)
        if result != mavlink.MAV_MISSION_ACCEPTED:
            raise FenceError(f"fence item {k}: command {item.command} refused", result, k)
        if item.command in CIRCLE_COMMANDS:
            circles.append(FenceCircle(_latlon(item), float(item.param1), item.command == CIRCLE_INCLUSION,
                                       int(item.param2) if item.command == CIRCLE_INCLUSION else 0))
            k += 1
            continue
        count = int(item.param1)
        vertices = items[k:k + count]
        if len(vertices) < count or any(v.command != item.command or int(v.param1) != count for v in vertices):
            bad = next((k + i for i, v in enumerate(vertices)
                        if v.command != item.command or int(v.param1) != count), len(items) - 1)
            raise FenceError(f"fence item {bad}: polygon starting at item {k} has fewer than its "
                             f"{count} vertices", mavlink.MAV_MISSION_INVALID_PARAM1, bad)
        polygons.append(FencePolygon(tuple(_latlon(v) for v in vertices), item.command == POLYGON_INCLUSION,
                                     int(item.param2) if item.command == POLYGON_INCLUSION else 0))
        k += count
    return Geofence(tuple(polygons), tuple(circles))


def rally_points_from_items(items: Sequence[MissionItem]) -> tuple[RallyPoint, ...]:
    """Decode a rally item list (raises :class:`FenceError` for a bad item)."""
    points = []
    for k, item in enumerate(items):
        result = rally_item_result(item)
        if result != mavlink.MAV_MISSION_ACCEPTED:
            raise FenceError(f"rally item {k}: refused", result, k)
        lat, lon = _latlon(item)
        points.append(RallyPoint(lat, lon, float(item.z)))
    return tuple(points)


def _fence_item(seq: int, command: int, lat: float, lon: float, p1: float, p2: float) -> MissionItem:
    return MissionItem(seq=seq, frame=mavlink.MAV_FRAME_GLOBAL, command=command, autocontinue=0,
                       param1=float(p1), param2=float(p2), x=deg_e7(lat), y=deg_e7(lon),
                       mission_type=MISSION_TYPE_FENCE)


def fence_items(fence: Geofence) -> list[MissionItem]:
    """The fence as mission items (``mission_type`` FENCE): polygons, then circles."""
    items: list[MissionItem] = []
    for p in fence.polygons:
        command = POLYGON_INCLUSION if p.inclusion else POLYGON_EXCLUSION
        for lat, lon in p.vertices:
            items.append(_fence_item(len(items), command, lat, lon, len(p.vertices), p.group))
    for c in fence.circles:
        command = CIRCLE_INCLUSION if c.inclusion else CIRCLE_EXCLUSION
        items.append(_fence_item(len(items), command, c.center[0], c.center[1], c.radius_m, c.group))
    return items


def rally_items(points: Iterable[RallyPoint]) -> list[MissionItem]:
    """Rally points as mission items (``mission_type`` RALLY, frame GLOBAL_RELATIVE_ALT)."""
    return [MissionItem(seq=k, frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, command=RALLY_POINT,
                        autocontinue=0, x=deg_e7(p.lat), y=deg_e7(p.lon), z=float(p.alt),
                        mission_type=MISSION_TYPE_RALLY) for k, p in enumerate(points)]


# ---------------------------------------------------------------------- geometry
def polygon_signed_distance(points, vertices) -> np.ndarray:
    """Distance (m) of each point (M, 2) to the polygon's boundary (K, 2), positive inside."""
    p = np.atleast_2d(np.asarray(points, dtype=float))
    a = np.asarray(vertices, dtype=float)
    b = np.roll(a, -1, axis=0)
    ab = b - a  # (K, 2)
    ap = p[:, None, :] - a[None, :, :]  # (M, K, 2)
    length2 = np.maximum(np.einsum("kj,kj->k", ab, ab), 1e-18)
    t = np.clip(np.einsum("mkj,kj->mk", ap, ab) / length2, 0.0, 1.0)
    nearest = a[None] + t[..., None] * ab[None]
    dist = np.min(np.linalg.norm(p[:, None, :] - nearest, axis=2), axis=1)
    # even-odd rule: a ray towards +u crosses the boundary an odd number of times from inside
    y, x = p[:, 1:2], p[:, 0:1]
    ay, by = a[None, :, 1], b[None, :, 1]
    straddles = (ay > y) != (by > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_cross = a[None, :, 0] + (y - ay) * (b[None, :, 0] - a[None, :, 0]) / (by - ay)
    inside = np.sum(straddles & (x < x_cross), axis=1) % 2 == 1
    return np.where(inside, dist, -dist)


def circle_signed_distance(points, center, radius: float) -> np.ndarray:
    """Distance (m) of each point (M, 2) to the circle's boundary, positive inside."""
    p = np.atleast_2d(np.asarray(points, dtype=float))
    return radius - np.linalg.norm(p - np.asarray(center, dtype=float), axis=1)


@dataclass(frozen=True)
class LocalFence:
    """A :class:`Geofence` in a local plane: ((vertices (K, 2), inclusion), ...) polygons and
    ((centre (2,), radius, inclusion), ...) circles, in m."""

    polygons: tuple
    circles: tuple
    inclusion: str = INCLUSION_ANY

    @property
    def empty(self) -> bool:
        return not self.polygons and not self.circles

    def clearance(self, points) -> np.ndarray:
        """Signed distance (m) of each point (M, 2) to a breach: positive while allowed there,
        negative outside the fence by that much (+inf for an empty fence)."""
        p = np.atleast_2d(np.asarray(points, dtype=float))
        inside = [polygon_signed_distance(p, v) for v, inc in self.polygons if inc]
        inside += [circle_signed_distance(p, c, r) for c, r, inc in self.circles if inc]
        outside = [-polygon_signed_distance(p, v) for v, inc in self.polygons if not inc]
        outside += [-circle_signed_distance(p, c, r) for c, r, inc in self.circles if not inc]
        result = np.full(len(p), np.inf)
        if inside:
            stack = np.vstack(inside)
            result = stack.max(axis=0) if self.inclusion == INCLUSION_ANY else stack.min(axis=0)
        if outside:
            result = np.minimum(result, np.vstack(outside).min(axis=0))
        return result
