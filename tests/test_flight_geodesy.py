"""Plan metres <-> latitude/longitude: round trips, known values, encodings, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from linksim.flight.geodesy import (
    DEFAULT_ORIGIN,
    WGS84_A,
    PlanFrame,
    ecef_to_geodetic,
    geodetic_to_ecef,
)
from linksim.mavproto.local_frame import Origin, OriginError, from_degE7, parse_origin, to_degE7

ORIGINS = [DEFAULT_ORIGIN, Origin(-33.9, 151.2, 20.0), Origin(64.1, -21.9, 0.0),
           Origin(0.5, 179.99, 5.0)]


@pytest.mark.parametrize("projection", ["px4", "wgs84"])
@pytest.mark.parametrize("origin", ORIGINS, ids=lambda o: f"{o.lat_deg:g},{o.lon_deg:g}")
def test_plan_frame_round_trip_is_exact(projection, origin):
    rng = np.random.default_rng(7)
    xy = rng.uniform(-5000.0, 5000.0, size=(200, 2))
    alt = rng.uniform(0.0, 300.0, size=200)
    frame = PlanFrame(origin, projection)
    lat, lon, rel = frame.to_geodetic(xy, alt)
    back = frame.to_plan(lat, lon, rel)
    assert np.max(np.abs(back[:, :2] - xy)) < 1e-6
    np.testing.assert_array_equal(back[:, 2], alt)


@pytest.mark.parametrize("projection", ["px4", "wgs84"])
def test_origin_maps_to_itself_and_axes_point_east_and_north(projection):
    frame = PlanFrame(DEFAULT_ORIGIN, projection)
    lat, lon, _ = frame.to_geodetic(np.array([0.0, 0.0]))
    assert abs(lat - DEFAULT_ORIGIN.lat_deg) < 1e-12 and abs(lon - DEFAULT_ORIGIN.lon_deg) < 1e-12
    lat_e, lon_e, _ = frame.to_geodetic(np.array([100.0, 0.0]))
    lat_n, lon_n, _ = frame.to_geodetic(np.array([0.0, 100.0]))
    assert lon_e > DEFAULT_ORIGIN.lon_deg and abs(lat_e - DEFAULT_ORIGIN.lat_deg) < 1e-6
    assert lat_n > DEFAULT_ORIGIN.lat_deg and abs(lon_n - DEFAULT_ORIGIN.lon_deg) < 1e-12


def test_wgs84_metres_are_true_metres():
    """A 700 m east step of the tangent plane is a 700 m chord between ECEF points."""
    frame = PlanFrame(DEFAULT_ORIGIN, "wgs84")
    lat, lon, _ = frame.to_geodetic(np.array([[0.0, 0.0], [700.0, 0.0], [0.0, 700.0]]))
    ecef = geodetic_to_ecef(lat, lon, DEFAULT_ORIGIN.alt_m)
    # the points lie on the ellipsoid below the plane; the chord differs from 700 m by ~d³/R²
    assert abs(np.linalg.norm(ecef[1] - ecef[0]) - 700.0) < 1e-3
    assert abs(np.linalg.norm(ecef[2] - ecef[0]) - 700.0) < 1e-3


def test_px4_sphere_and_wgs84_agree_to_a_few_tenths_of_a_percent():
    px4, wgs = PlanFrame(DEFAULT_ORIGIN, "px4"), PlanFrame(DEFAULT_ORIGIN, "wgs84")
    lat, lon, _ = px4.to_geodetic(np.array([700.0, 350.0]))
    back = wgs.to_plan(lat, lon)
    rel = np.abs(back[:2] - [700.0, 350.0]) / np.array([700.0, 350.0])
    assert np.all(rel < 4e-3) and np.any(rel > 1e-4)  # different, but only slightly


def test_ecef_known_values_and_inverse():
    np.testing.assert_allclose(geodetic_to_ecef(0.0, 0.0, 0.0), [WGS84_A, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(geodetic_to_ecef(0.0, 90.0, 100.0), [0.0, WGS84_A + 100.0, 0.0],
                               atol=1e-8)
    assert abs(geodetic_to_ecef(90.0, 0.0, 0.0)[2] - 6356752.314245) < 1e-5  # semi-minor axis
    rng = np.random.default_rng(3)
    lat = rng.uniform(-89.0, 89.0, 500)
    lon = rng.uniform(-180.0, 180.0, 500)
    alt = rng.uniform(-500.0, 10000.0, 500)
    lat2, lon2, alt2 = ecef_to_geodetic(geodetic_to_ecef(lat, lon, alt))
    assert np.max(np.abs(lat2 - lat)) < 1e-10
    assert np.max(np.abs(lon2 - lon)) < 1e-10
    assert np.max(np.abs(alt2 - alt)) < 1e-6


def test_degE7_rounds_to_nearest():
    assert to_degE7(47.39774249) == 473977425  # int() would truncate to ...424
    assert to_degE7(-8.54559951) == -85455995
    assert abs(from_degE7(473977425) - 47.3977425) < 1e-12


@pytest.mark.parametrize("text, fragment", [
    ("47.3", "expected LAT,LON"), ("a,b", "must be numbers"), ("91,8,0", "latitude"),
    ("47,200", "longitude"), ("47,8,1e6", "altitude"), ("1,2,3,4", "expected LAT,LON"),
    ("nan,8", "finite"),
])
def test_bad_origin_is_one_clear_line(text, fragment):
    with pytest.raises(OriginError, match=fragment) as err:
        parse_origin(text)
    assert "\n" not in str(err.value)


def test_parse_origin_defaults_altitude_to_zero():
    assert parse_origin("47.1, 8.2") == Origin(47.1, 8.2, 0.0)
    with pytest.raises(OriginError, match="projection"):
        PlanFrame(DEFAULT_ORIGIN, "mercator")
