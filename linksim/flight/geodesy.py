"""Plan coordinates (local metres) <-> WGS-84 latitude, longitude and altitude.

The plan lives in a flat local frame: ``x`` east, ``y`` north, in metres, around a geodetic
origin given by the user (``--origin LAT,LON,ALT``; ALT is the ground's height above the WGS-84
ellipsoid, in m). The third coordinate ``up`` is the height above the origin's ground (MAVLink's
relative altitude), so a relay flying at the plan's H has ``up = H``.

Horizontal positions map to latitude and longitude through a :class:`PlanFrame` (PX4's local
projection or the exact WGS-84 east-north-up tangent plane through Earth-centred Earth-fixed
(ECEF) coordinates, see there). Both are exact inverses of themselves to far
below a millimetre at the kilometre scale of a plan (tested by round trip), so no error of ours
enters the flight checks. The origin (:class:`~linksim.mavproto.local_frame.Origin`), PX4's projection
and MAVLink's 1e-7 degree integers are shared with the mock autopilot and live in
:mod:`linksim.mavproto.local_frame`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from linksim.mavproto.local_frame import PX4_SITL_HOME, Origin, OriginError, global_from_ned, ned_from_global

#: WGS-84 semi-major axis, m.
WGS84_A = 6378137.0
#: WGS-84 flattening.
WGS84_F = 1.0 / 298.257223563
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)
WGS84_B = WGS84_A * (1.0 - WGS84_F)
WGS84_EP2 = WGS84_E2 / (1.0 - WGS84_E2)


#: The plan frame's origin unless the user gives one: PX4 SITL's default home (Zurich); a plan
#: has no geodetic position of its own.
DEFAULT_ORIGIN = PX4_SITL_HOME


def geodetic_to_ecef(lat_deg, lon_deg, alt_m):
    """WGS-84 geodetic coordinates -> ECEF (x, y, z), m; arrays broadcast, result shape (..., 3)."""
    lat = np.radians(np.asarray(lat_deg, dtype=float))
    lon = np.radians(np.asarray(lon_deg, dtype=float))
    h = np.asarray(alt_m, dtype=float)
    sin_lat, cos_lat = np.sin(lat), np.cos(lat)
    n = WGS84_A / np.sqrt(1.0 - WGS84_E2 * sin_lat**2)  # prime-vertical radius of curvature
    x = (n + h) * cos_lat * np.cos(lon)
    y = (n + h) * cos_lat * np.sin(lon)
    z = (n * (1.0 - WGS84_E2) + h) * sin_lat
    return np.stack(np.broadcast_arrays(x, y, z), axis=-1)


def ecef_to_geodetic(ecef):
    """ECEF (..., 3) in m -> (lat_deg, lon_deg, alt_m) on WGS-84: three iterations of Bowring's
    method, exact to far below a millimetre within a few hundred kilometres of the surface."""
    ecef = np.asarray(ecef, dtype=float)
    x, y, z = ecef[..., 0], ecef[..., 1], ecef[..., 2]
    lon = np.arctan2(y, x)
    p = np.hypot(x, y)
    beta = np.arctan2(z * WGS84_A, p * WGS84_B)  # reduced latitude, first guess
    for _ in range(3):
        lat = np.arctan2(z + WGS84_EP2 * WGS84_B * np.sin(beta) ** 3,
                         p - WGS84_E2 * WGS84_A * np.cos(beta) ** 3)
        beta = np.arctan2((1.0 - WGS84_F) * np.sin(lat), np.cos(lat))
    sin_lat = np.sin(lat)
    n = WGS84_A / np.sqrt(1.0 - WGS84_E2 * sin_lat**2)
    # height along the normal; the form below is well conditioned at every latitude
    alt = p * np.cos(lat) + (z + WGS84_E2 * n * sin_lat) * sin_lat - n
    return np.degrees(lat), np.degrees(lon), alt


def _enu_rotation(origin: Origin) -> np.ndarray:
    """Rows are the east, north and up unit vectors at the origin, in ECEF."""
    lat, lon = np.radians(origin.lat_deg), np.radians(origin.lon_deg)
    sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    return np.array([[-so, co, 0.0],
                     [-sl * co, -sl * so, cl],
                     [cl * co, cl * so, sl]])


def enu_to_geodetic(east, north, up, origin: Origin):
    """Local ENU metres around ``origin`` -> (lat_deg, lon_deg, alt_m above the ellipsoid)."""
    enu = np.stack(np.broadcast_arrays(np.asarray(east, dtype=float), np.asarray(north, dtype=float),
                                       np.asarray(up, dtype=float)), axis=-1)
    ecef0 = geodetic_to_ecef(origin.lat_deg, origin.lon_deg, origin.alt_m)
    ecef = ecef0 + enu @ _enu_rotation(origin)
    return ecef_to_geodetic(ecef)


def geodetic_to_enu(lat_deg, lon_deg, alt_m, origin: Origin):
    """(lat_deg, lon_deg, alt_m above the ellipsoid) -> local ENU metres, shape (..., 3)."""
    ecef = geodetic_to_ecef(lat_deg, lon_deg, alt_m)
    ecef0 = geodetic_to_ecef(origin.lat_deg, origin.lon_deg, origin.alt_m)
    return (ecef - ecef0) @ _enu_rotation(origin).T


PROJECTIONS = ("px4", "wgs84")


@dataclass(frozen=True)
class PlanFrame:
    """The plan's local frame on the Earth: an origin and how metres map to latitude/longitude.

    ``px4`` (default): the azimuthal equidistant projection on a sphere of radius 6 371 000 m
    that PX4 uses for its local frame (and so does our mock; :mod:`linksim.mavproto.local_frame`). A
    vehicle then measures the plan's metres as its own metres, so a segment flown at the
    plan's speed takes the plan's time. True WGS-84 distances differ from these by up to
    ~0.3 % (the sphere is not the ellipsoid).

    ``wgs84``: the exact east-north-up tangent plane of the WGS-84 ellipsoid: geographically
    exact metres, but a PX4-like vehicle's own metres (and so its speeds) differ by that
    ~0.3 %, which shows up as a timing drift of up to ~0.3 s over 100 s.
    """

    origin: Origin = DEFAULT_ORIGIN
    projection: str = "px4"

    def __post_init__(self):
        if self.projection not in PROJECTIONS:
            raise OriginError(f"projection must be one of {PROJECTIONS}, got {self.projection!r}")

    def to_geodetic(self, points_xy, rel_alt_m=0.0):
        """Plan points (..., 2) (x east, y north, m) at ``rel_alt_m`` above the origin's ground
        -> (lat_deg, lon_deg, rel_alt_m).

        The altitude is relative to the origin's height, which is what MAVLink's
        GLOBAL_RELATIVE_ALT frames mean, so a plan's "relay altitude H above flat ground"
        becomes "H above home" everywhere, as a vehicle flies it.
        """
        pts = np.asarray(points_xy, dtype=float)
        if self.projection == "px4":
            lat, lon = global_from_ned(pts[..., 1], pts[..., 0], self.origin)
            lat, lon = np.asarray(lat, dtype=float), np.asarray(lon, dtype=float)
        else:
            # the tangent-plane point (x, y, 0) projected along its ellipsoid normal
            lat, lon, _ = enu_to_geodetic(pts[..., 0], pts[..., 1], 0.0, self.origin)
        rel = np.broadcast_to(np.asarray(rel_alt_m, dtype=float), np.shape(lat)).astype(float)
        return lat, lon, rel

    def to_plan(self, lat_deg, lon_deg, rel_alt_m=0.0) -> np.ndarray:
        """(lat, lon, altitude above the origin's ground) -> plan (x east, y north, up), (..., 3).

        The exact inverse of :meth:`to_geodetic` (tested by round trip).
        """
        lat = np.asarray(lat_deg, dtype=float)
        lon = np.asarray(lon_deg, dtype=float)
        if self.projection == "px4":
            north, east = ned_from_global(lat, lon, self.origin)
            xy = np.stack(np.broadcast_arrays(np.asarray(east, dtype=float),
                                              np.asarray(north, dtype=float)), axis=-1)
        else:
            enu = geodetic_to_enu(lat, lon, self.origin.alt_m, self.origin)
            # climb the normal by the tangent plane's height above the ellipsoid there (d²/2R,
            # 4 cm at 700 m); the residual after this step is ~1e-12 m
            enu = geodetic_to_enu(lat, lon, self.origin.alt_m - enu[..., 2], self.origin)
            xy = enu[..., :2]
        rel = np.broadcast_to(np.asarray(rel_alt_m, dtype=float), xy.shape[:-1])
        return np.concatenate([xy, rel[..., None]], axis=-1)

    def as_dict(self) -> dict:
        return {"origin": self.origin.as_list(), "projection": self.projection}
