"""Local tangent-plane coordinates around the home position, and MAVLink's integer encodings.

The projection is the azimuthal equidistant one PX4 uses for its local frame (``map_projection``
with a spherical Earth of radius 6 371 000 m): distances and bearings from the origin are exact,
so a plan's metres become the same metres on the ground. North/East/Down (NED) in metres;
latitudes and longitudes in degrees; altitudes in metres above mean sea level (AMSL) unless
named ``relative``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Earth radius of the spherical model, m (PX4's CONSTANTS_RADIUS_OF_EARTH).
EARTH_RADIUS_M = 6_371_000.0


@dataclass(frozen=True)
class Origin:
    """The local frame's origin: latitude, longitude (deg) and altitude AMSL (m)."""

    lat: float
    lon: float
    alt: float

    def __post_init__(self):
        if not (math.isfinite(self.lat) and -90.0 < self.lat < 90.0):
            raise ValueError(f"origin latitude must lie in (-90, 90) degrees, got {self.lat!r}")
        if not (math.isfinite(self.lon) and -180.0 <= self.lon <= 180.0):
            raise ValueError(f"origin longitude must lie in [-180, 180] degrees, got {self.lon!r}")
        if not math.isfinite(self.alt):
            raise ValueError(f"origin altitude must be finite, got {self.alt!r}")


#: PX4 SITL's default home (Zurich airfield), used when no origin is given.
PX4_SITL_HOME = Origin(47.397742, 8.545594, 488.0)


def parse_origin(text: str) -> Origin:
    """Parse ``"LAT,LON,ALT"`` (degrees, degrees, m AMSL); raises ValueError with one line."""
    parts = [p.strip() for p in str(text).split(",")]
    if len(parts) != 3:
        raise ValueError(f"origin '{text}': expected LAT,LON,ALT (three numbers)")
    try:
        lat, lon, alt = (float(p) for p in parts)
    except ValueError:
        raise ValueError(f"origin '{text}': LAT,LON,ALT must be numbers") from None
    return Origin(lat, lon, alt)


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


def deg_e7(deg: float) -> int:
    """Degrees as MAVLink's int32 degE7, rounded to nearest (``int()`` would bias by ~1 cm)."""
    return int(round(float(deg) * 1e7))


def from_deg_e7(value: int) -> float:
    """MAVLink degE7 back to degrees."""
    return float(value) * 1e-7
