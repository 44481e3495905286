"""The operating area of a flight as a geofence, and how far a flown path stays inside it.

**Derived** (default): the convex hull of every point the flight is planned through — the
plan's waypoints q[0..N] (take-off over q_I, landing at q_F) and the run-up point p_r, where
the vehicle backs off before the schedule — grown outwards by ``margin_m``. By default
(:func:`automatic_margin`) that is the distance the vehicle needs to stop from the plan's
fastest segment at its acceleration limit, v_max² / (2 a), plus 5 m (the tracking tolerance),
and at least :data:`DEFAULT_MARGIN_M` = 20 m: the plan's model ends at q_F still moving at
v_N and turns instantly, so a vehicle overshoots q_F and the outer side of turns by up to its
stopping distance (measured: the Prop plan of N1 = N2 = 10 in mission mode, 17.2 m/s on its
first segment, overshot a 20 m margin by 8 m near q_F after the schedule on ArduPilot and
breached).
The grown hull has arcs around its corners; they are drawn as polygon vertices at most 30°
apart on a circle slightly larger than ``margin_m`` (radius ``margin_m / cos(15°)``), so every
point within ``margin_m`` of the hull is inside the polygon (the polygon is at most 3.5 % wider).

**Given**: a polygon of (lat, lon) vertices, used as it is (at least 3 vertices, no margin).

Either way the fence is one inclusion polygon (:class:`linksim.mavproto.fence.Geofence`), in
plan coordinates too (x east, y north, m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from linksim.flight.geodesy import PlanFrame
from linksim.mavproto.fence import FencePolygon, Geofence, LocalFence

DEFAULT_MARGIN_M = 20.0
#: Tracking error allowed for in the automatic margin when the plan's r_R is smaller, m.
TRACKING_ALLOWANCE_M = 5.0
_ARC_STEP = math.radians(30.0)


class OperatingAreaError(ValueError):
    """A fence polygon cannot be used; ``str(err)`` is one line."""


@dataclass(frozen=True)
class OperatingArea:
    """The flight's inclusion fence: vertices in plan coordinates and as a geofence."""

    vertices_xy: np.ndarray  # (K, 2) m, counter-clockwise
    geofence: Geofence
    source: str  # "convex hull" or "given"
    margin_m: float | None  # the hull's margin (None for a given polygon)

    def local(self) -> LocalFence:
        """The fence in plan coordinates (for :meth:`LocalFence.clearance`)."""
        return LocalFence(((self.vertices_xy, True),), ())

    def as_dict(self) -> dict:
        """What the flight document records of the fence."""
        return {"source": self.source, "margin_m": self.margin_m,
                "vertices_latlon": [list(v) for v in self.geofence.polygons[0].vertices],
                "vertices_xy": self.vertices_xy.tolist()}


def convex_hull(points) -> np.ndarray:
    """The convex hull of (M, 2) points, counter-clockwise without repeated or collinear
    vertices (Andrew's monotone chain); a segment (2 points) or a point for degenerate input."""
    pts = sorted(set(map(tuple, np.asarray(points, dtype=float).tolist())))
    if len(pts) <= 2:
        return np.array(pts, dtype=float)

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    def half(seq):
        chain: list = []
        for p in seq:
            while len(chain) >= 2 and cross(chain[-2], chain[-1], p) <= 0:
                chain.pop()
            chain.append(p)
        return chain

    lower, upper = half(pts), half(reversed(pts))
    return np.array(lower[:-1] + upper[:-1], dtype=float)


def grow(hull, margin_m: float) -> np.ndarray:
    """A polygon containing every point within ``margin_m`` of the convex polygon ``hull``
    (counter-clockwise; a segment or a single point is allowed), see the module docstring."""
    hull = np.atleast_2d(np.asarray(hull, dtype=float))
    if not (math.isfinite(margin_m) and margin_m > 0):
        raise OperatingAreaError(f"fence margin must be a positive number of metres, got {margin_m!r}")
    k = len(hull)
    out = []
    for i in range(k):
        v = hull[i]
        if k == 1:
            start, sweep = 0.0, 2 * math.pi
        else:
            d_in, d_out = v - hull[i - 1], hull[(i + 1) % k] - v
            # outward (right-hand) normals of the edges into and out of v
            start = math.atan2(-d_in[0], d_in[1])
            end = math.atan2(-d_out[0], d_out[1])
            sweep = (end - start) % (2 * math.pi)
            if k == 2:
                sweep = math.pi
        steps = max(1, math.ceil(sweep / _ARC_STEP - 1e-9))
        step = sweep / steps
        radius = margin_m / math.cos(step / 2)
        for j in range(steps + 1 if k > 1 else steps):
            a = start + j * step
            out.append(v + radius * np.array([math.cos(a), math.sin(a)]))
    return np.array(out)


def automatic_margin(profile, accel_mps2: float) -> float:
    """The default fence margin (m): stopping distance from the fastest planned segment at
    ``accel_mps2`` (or the plan's a_max if lower: a plan for a gusty flight keeps a reserve and
    its reference brakes at that), plus the tracking allowance (5 m, or the plan's r_R if larger:
    a plan for a gusty flight is tracked only within r_R), at least :data:`DEFAULT_MARGIN_M`."""
    if not (math.isfinite(accel_mps2) and accel_mps2 > 0):
        raise OperatingAreaError(f"vehicle acceleration must be > 0 m/s², got {accel_mps2!r}")
    if profile.a_max is not None:
        accel_mps2 = min(accel_mps2, profile.a_max)
    v = float(np.max(profile.speeds)) if len(profile.speeds) else 0.0
    tracking = max(TRACKING_ALLOWANCE_M, profile.relay_error)
    return max(DEFAULT_MARGIN_M, v * v / (2.0 * accel_mps2) + tracking)


def operating_area(profile, frame: PlanFrame, margin_m: float = DEFAULT_MARGIN_M,
                   polygon=None) -> OperatingArea:
    """The operating area of a :class:`~linksim.flight.mission_builder.FlightProfile`: the grown
    convex hull of its waypoints and run-up point, or ``polygon`` ((lat, lon) vertices) if given."""
    if polygon is not None:
        latlon = np.asarray(polygon, dtype=float)
        if latlon.ndim != 2 or latlon.shape[1] != 2 or len(latlon) < 3 or not np.all(np.isfinite(latlon)):
            raise OperatingAreaError("fence polygon: expected at least 3 finite (lat, lon) vertices")
        if np.any(np.abs(latlon[:, 0]) > 90) or np.any(np.abs(latlon[:, 1]) > 180):
            raise OperatingAreaError("fence polygon: a vertex is outside [-90, 90] x [-180, 180] degrees")
        xy = frame.to_plan(latlon[:, 0], latlon[:, 1], 0.0)[:, :2]
        if _signed_area(xy) < 0:
            xy = xy[::-1]
        vertices = tuple((float(a), float(b)) for a, b in latlon)
        return OperatingArea(xy, Geofence((FencePolygon(vertices, True),)), "given", None)
    points = np.vstack([profile.waypoints, profile.runup_start[None, :]])
    xy = grow(convex_hull(points), margin_m)
    lat, lon, _ = frame.to_geodetic(xy, 0.0)
    vertices = tuple((float(a), float(b)) for a, b in zip(np.atleast_1d(lat), np.atleast_1d(lon)))
    return OperatingArea(xy, Geofence((FencePolygon(vertices, True),)), "convex hull", float(margin_m))


def parse_fence_polygon(text: str) -> tuple[tuple[float, float], ...]:
    """``"LAT,LON;LAT,LON;LAT,LON[;...]"`` -> (lat, lon) vertices (raises OperatingAreaError)."""
    try:
        vertices = tuple(tuple(float(v) for v in part.split(",")) for part in text.split(";") if part.strip())
    except ValueError:
        raise OperatingAreaError(f"--fence-polygon '{text}': expected LAT,LON;LAT,LON;LAT,LON") from None
    if len(vertices) < 3 or any(len(v) != 2 or not all(map(math.isfinite, v)) for v in vertices):
        raise OperatingAreaError(f"--fence-polygon '{text}': expected at least 3 finite LAT,LON vertices")
    return vertices


def _signed_area(xy) -> float:
    x, y = np.asarray(xy).T
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def flight_operating_area(profile, frame: PlanFrame, settings) -> OperatingArea:
    """The operating area a flight with ``settings`` (FlightSettings) uses: the given polygon,
    or the hull grown by ``fence_margin_m`` (None: :func:`automatic_margin` at the vehicle's
    acceleration)."""
    margin = settings.fence_margin_m if settings.fence_margin_m is not None \
        else automatic_margin(profile, settings.vehicle_accel_mps2)
    return operating_area(profile, frame, margin, settings.fence_polygon)


def phase_clearances(area: OperatingArea, times, positions_xy, t0: float, profile) -> dict[str, float | None]:
    """The smallest signed distance (m, positive inside) to the fence in each part of a flight:
    ``approach`` (before the schedule: take-off, transit, run-up), ``phase1`` and ``phase2``
    (the relay's phases, split at t_N1), ``return`` (after the schedule: hold, landing);
    None for a part without samples. ``times`` on the vehicle clock, t0 the schedule start."""
    t = np.asarray(times, dtype=float)
    clearance = area.local().clearance(np.asarray(positions_xy, dtype=float))
    split, end = t0 + profile.arrival_times[profile.N1], t0 + profile.T
    masks = {"approach": t < t0, "phase1": (t >= t0) & (t < split), "phase2": (t >= split) & (t <= end),
             "return": t > end}
    return {name: float(clearance[m].min()) if np.any(m) else None for name, m in masks.items()}
