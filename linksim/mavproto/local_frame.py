"""The local frame's origin, PX4's local projection, and MAVLink's integer position encodings.

The projection is the azimuthal equidistant one PX4 uses for its local frame (``map_projection``
with a spherical Earth of radius 6 371 000 m): distances and bearings from the origin are exact,
so a plan's metres become the same metres on the ground. North/East/Down (NED) in metres;
latitudes and longitudes in degrees; altitudes in metres above mean sea level (AMSL) unless
named ``relative``. MAVLink carries positions as 1e-7 degree integers (about 1.1 cm), which
:func:`to_degE7` encodes with ``round`` (``int`` would truncate, a bias of up to 1.1 cm).

Both sides use this module: the mock autopilot for its home and local frame, the flight bridge
for the plan frame it flies in (:class:`linksim.flight.geodesy.PlanFrame`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Earth radius of the spherical model, m (PX4's CONSTANTS_RADIUS_OF_EARTH).
EARTH_RADIUS_M = 6_371_000.0


class OriginError(ValueError):
    """A geodetic origin is malformed or out of range; ``str(err)`` is one line."""


@dataclass(frozen=True)
class Origin:
    """Where the local (0, 0, 0) lies: latitude and longitude in degrees, ground altitude in m.

    ``lat``, ``lon`` and ``alt`` are the same three numbers under the short names the MAVLink
    side uses. The latitude stays within [-89, 89] degrees (the local tangent plane degenerates
    at the poles) and the altitude within [-1000, 10000] m.
    """

    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0

    def __post_init__(self):
        for name in ("lat_deg", "lon_deg", "alt_m"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise OriginError(f"origin: {name} must be a finite number, got {value!r}")
        if not -89.0 <= self.lat_deg <= 89.0:
            raise OriginError(f"origin: latitude {self.lat_deg!r} deg outside [-89, 89] "
                              f"(the local tangent plane degenerates at the poles)")
        if not -180.0 <= self.lon_deg <= 180.0:
            raise OriginError(f"origin: longitude {self.lon_deg!r} deg outside [-180, 180]")
        if not -1000.0 <= self.alt_m <= 10000.0:
            raise OriginError(f"origin: altitude {self.alt_m!r} m outside [-1000, 10000]")

    @property
    def lat(self) -> float:
        return self.lat_deg

    @property
    def lon(self) -> float:
        return self.lon_deg

    @property
    def alt(self) -> float:
        return self.alt_m

    def as_list(self) -> list[float]:
        return [float(self.lat_deg), float(self.lon_deg), float(self.alt_m)]


#: PX4 SITL's default home (Zurich airfield), used when no origin is given.
PX4_SITL_HOME = Origin(47.397742, 8.545594, 488.0)


def parse_origin(text: str, *, altitude_required: bool = False) -> Origin:
    """Parse ``LAT,LON[,ALT]`` (degrees, degrees, m) into an :class:`Origin`; ALT defaults to 0
    unless ``altitude_required``. Raises :class:`OriginError` with one line."""
    parts = [p.strip() for p in str(text).split(",")]
    if altitude_required and len(parts) != 3:
        raise OriginError(f"origin '{text}': expected LAT,LON,ALT (three numbers)")
    if len(parts) not in (2, 3):
        raise OriginError(f"--origin '{text}': expected LAT,LON or LAT,LON,ALT")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise OriginError(f"--origin '{text}': LAT, LON and ALT must be numbers") from None
    return Origin(*values)


def parse_home(text: str) -> Origin:
    """The mock's ``--origin LAT,LON,ALT``: :func:`parse_origin` with the altitude required (the
    home altitude AMSL is what every AMSL frame is measured from, so it is never guessed)."""
    return parse_origin(text, altitude_required=True)


def ned_from_global(lat, lon, origin: Origin):
    """North and east offsets (m) of ``lat, lon`` (deg) from ``origin``; vectorized."""
    lat0, lon0 = math.radians(origin.lat), math.radians(origin.lon)
    phi = np.radians(np.asarray(lat, dtype=float))
    dlam = np.radians(np.asarray(lon, dtype=float)) - lon0
    cos_c = np.clip(math.sin(lat0) * np.sin(phi) + math.cos(lat0) * np.cos(phi) * np.cos(dlam),
                    -1.0, 1.0)
    c = np.arccos(cos_c)
    with np.errstate(invalid="ignore", divide="ignore"):
        k = np.where(c > 1e-15, c / np.sin(np.where(c > 1e-15, c, 1.0)), 1.0)
    north = k * (math.cos(lat0) * np.sin(phi) - math.sin(lat0) * np.cos(phi) * np.cos(dlam))
    east = k * np.cos(phi) * np.sin(dlam)
    north, east = north * EARTH_RADIUS_M, east * EARTH_RADIUS_M
    if np.ndim(north) == 0:
        return float(north), float(east)
    return north, east


def global_from_ned(north, east, origin: Origin):
    """Latitude and longitude (deg) of the point ``north, east`` (m) from ``origin``; vectorized."""
    lat0, lon0 = math.radians(origin.lat), math.radians(origin.lon)
    x = np.asarray(north, dtype=float) / EARTH_RADIUS_M
    y = np.asarray(east, dtype=float) / EARTH_RADIUS_M
    c = np.hypot(x, y)
    sin_c, cos_c = np.sin(c), np.cos(c)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(c > 1e-15, x * sin_c / np.where(c > 1e-15, c, 1.0), x)
    phi = np.arcsin(np.clip(cos_c * math.sin(lat0) + ratio * math.cos(lat0), -1.0, 1.0))
    lam = lon0 + np.arctan2(y * np.where(c > 1e-15, sin_c / np.where(c > 1e-15, c, 1.0), 1.0),
                            cos_c * math.cos(lat0) - ratio * math.sin(lat0))
    lat, lon = np.degrees(phi), (np.degrees(lam) + 180.0) % 360.0 - 180.0
    if np.ndim(lat) == 0:
        return float(lat), float(lon)
    return lat, lon


def to_degE7(deg) -> np.ndarray:
    """Degrees -> MAVLink's 1e-7 degree integers, rounded to nearest (int64 array)."""
    return np.round(np.asarray(deg, dtype=float) * 1e7).astype(np.int64)


def from_degE7(value) -> np.ndarray:
    """MAVLink's 1e-7 degree integers -> degrees."""
    return np.asarray(value, dtype=float) * 1e-7


def deg_e7(deg: float) -> int:
    """One position in degrees as MAVLink's int32 degE7 (:func:`to_degE7` for a scalar)."""
    return int(to_degE7(deg))
