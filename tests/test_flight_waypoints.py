"""Mission Planner / MAVProxy files: ``export-waypoints`` read back by pymavlink's own QGC WPL
parsers (``mavwp.MAVWPLoader``, ``MissionItemProtocol_Fence``), item for item equal to what the
flight uploads; the operating-area fence (geometry, the ``.plan``'s ``geoFence``); bad input."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

import linksim.mock_autopilot  # noqa: F401  (MAVLink 2 before pymavlink.mavutil is imported)
from linksim.cli import main
from linksim.flight.geodesy import DEFAULT_ORIGIN, PlanFrame
from linksim.flight.mission_builder import flight_mission, flight_profile
from linksim.flight.operating_area import (DEFAULT_MARGIN_M, automatic_margin, convex_hull, flight_operating_area,
                                           grow, operating_area)
from linksim.flight.flight_settings import FlightSettings
from linksim.mavproto.fence import (INCLUSION_ALL, INCLUSION_ANY, FenceCircle, FencePolygon, Geofence,
                                    LocalFence, fence_items, geofence_from_items, polygon_signed_distance)
from linksim.mavproto.mission_items import GLOBAL_FRAMES, MissionItem
from planner.plan import write_plan
from pymavlink import mavwp

FRAME = PlanFrame(DEFAULT_ORIGIN, "px4")


@pytest.fixture(scope="module")
def plan_file(tmp_path_factory, small_prop_plan):
    return write_plan(small_prop_plan, tmp_path_factory.mktemp("wpl") / "plan.json")


def _as_items(loader) -> list[MissionItem]:
    """MISSION_ITEM messages (degrees) as MissionItems with degE7 integers."""
    out = []
    for k in range(loader.count()):
        it = MissionItem.from_message(loader.item(k))
        if it.frame in GLOBAL_FRAMES:
            it = replace(it, x=it.x_int(), y=it.y_int(), int_form=True)
        else:
            it = replace(it, x=int(it.x), y=int(it.y), int_form=True)
        out.append(replace(it, current=0))
    return out


def _differences(sent, loaded) -> list[str]:
    """Exact (float64, NaN-aware) differences between two item lists."""
    out = [f"{len(loaded)} items loaded, {len(sent)} built"] if len(sent) != len(loaded) else []
    for a, b in zip(sent, loaded):
        for name in ("seq", "frame", "command", "autocontinue", "x", "y", "mission_type",
                     "param1", "param2", "param3", "param4", "z"):
            va, vb = getattr(a, name), getattr(b, name)
            if not (va == vb or (isinstance(va, float) and math.isnan(va) and math.isnan(vb))):
                out.append(f"item {a.seq} {name}: {vb!r} != {va!r}")
    return out


def test_export_waypoints_loads_in_mavwp_with_every_item_equal_to_the_upload(tmp_path, plan_file, small_prop_plan):
    out = tmp_path / "relay.waypoints"
    assert main(["export-waypoints", str(plan_file), "-o", str(out)]) == 0
    text = out.read_text()
    assert text.splitlines()[0] == "QGC WPL 110" and "\t" in text.splitlines()[1]
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(out)) == len(text.splitlines()) - 1
    home = loader.item(0)
    assert (home.seq, home.current, home.frame, home.command) == (0, 1, 0, 16)  # ArduPilot's home
    assert home.z == DEFAULT_ORIGIN.alt_m
    built = flight_mission(flight_profile(small_prop_plan), FRAME, FlightSettings(), home_item=True).items
    assert _differences(built, _as_items(loader)) == []
    # negative control: mavwp's own writer (six decimals) loses the degE7 positions
    resaved = tmp_path / "mavwp.waypoints"
    loader.save(str(resaved))
    again = mavwp.MAVWPLoader()
    again.load(str(resaved))
    assert any(" x: " in d or " y: " in d for d in _differences(built, _as_items(again)))


def test_companion_fence_file_loads_in_mavwp_and_contains_the_whole_flight(tmp_path, plan_file, small_prop_plan):
    out = tmp_path / "relay.waypoints"
    assert main(["export-waypoints", str(plan_file), "-o", str(out)]) == 0
    loader = mavwp.MissionItemProtocol_Fence()
    loader.load(str(tmp_path / "relay.fence.waypoints"))
    items = _as_items(loader)
    assert all(it.mission_type == 1 for it in items)
    fence = geofence_from_items(items)
    profile = flight_profile(small_prop_plan)
    area = flight_operating_area(profile, FRAME, FlightSettings())
    assert area.margin_m == pytest.approx(max(DEFAULT_MARGIN_M, profile.speeds.max() ** 2 / 10 + 5))
    assert _differences(fence_items(area.geofence), items) == []
    inside = area.local().clearance(np.vstack([profile.waypoints, profile.runup_start]))
    assert inside.min() >= area.margin_m - 0.01  # every planned point at least the margin inside
    local = fence.local(lambda lat, lon: tuple(FRAME.to_plan(lat, lon, 0.0)[..., :2].T))
    q_far = profile.waypoints.max(axis=0) + 3 * area.margin_m
    assert local.clearance([q_far])[0] < 0  # negative control: a point beyond the margin is out


def test_export_qgc_writes_the_operating_area_as_geofence(tmp_path, plan_file, small_prop_plan):
    out = tmp_path / "relay.plan"
    assert main(["export-qgc", str(plan_file), "-o", str(out), "--fence-margin", "30"]) == 0
    doc = json.loads(out.read_text())
    polygons = doc["geoFence"]["polygons"]
    assert doc["geoFence"]["version"] == 2 and len(polygons) == 1 and polygons[0]["inclusion"] is True
    area = operating_area(flight_profile(small_prop_plan), FRAME, 30.0)
    assert polygons[0]["polygon"] == [list(v) for v in area.geofence.polygons[0].vertices]
    assert main(["export-qgc", str(plan_file), "-o", str(out), "--no-fence"]) == 0
    assert json.loads(out.read_text())["geoFence"]["polygons"] == []


@pytest.mark.parametrize("args, fragment", [
    (["export-waypoints", "{d}/absent.json", "-o", "{d}/x.waypoints"], "no such plan file"),
    (["export-waypoints", "{plan}", "-o", "/proc/x.waypoints"], "/proc/x.waypoints"),
    (["export-waypoints", "{plan}", "-o", "{d}/x.waypoints", "--fence-output", "/proc/f.waypoints"],
     "/proc/f.waypoints"),
    (["export-waypoints", "{plan}", "-o", "{d}/x.waypoints", "--fence-polygon", "47.1,8.5;47.2"], "--fence-polygon"),
    (["export-waypoints", "{plan}", "-o", "{d}/x.waypoints", "--fence-margin", "-3"], "fence_margin_m"),
    (["export-waypoints", "{plan}", "-o", "{d}/x.waypoints", "--origin", "95,8"], "latitude"),
])
def test_export_waypoints_bad_input_is_one_line_and_exit_2(tmp_path, capsys, plan_file, args, fragment):
    argv = [a.format(d=tmp_path, plan=plan_file) for a in args]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert fragment in err and err.count("\n") == 1 and err.startswith("export-waypoints: ")
    assert not (tmp_path / "x.waypoints").exists()


# ---------------------------------------------------------------- geometry
def test_grown_hull_keeps_every_point_within_the_margin_inside():
    rng = np.random.default_rng(4)
    for points in (rng.normal(0, 100, (30, 2)), np.array([[0.0, 0.0], [100.0, 0.0], [300.0, 0.0]]),
                   np.array([[5.0, 5.0]])):
        hull = convex_hull(points)
        grown = grow(hull, 20.0)
        boundary = np.array([p + 20.0 * np.array([math.cos(a), math.sin(a)])
                             for p in points for a in np.linspace(0, 2 * math.pi, 24)])
        assert polygon_signed_distance(boundary, grown).min() >= -1e-9
        assert polygon_signed_distance(points, grown).min() >= 20.0 - 1e-9
        assert polygon_signed_distance(points, grown).min() <= 20.0 / math.cos(math.radians(15)) + 1e-9
    assert len(convex_hull([[0, 0], [1, 0], [2, 0], [1, 1]])) == 3  # collinear (1, 0) dropped


def test_automatic_margin_is_the_stopping_distance_plus_tracking_at_least_20_m(small_prop_plan):
    profile = flight_profile(small_prop_plan)
    v = profile.speeds.max()
    assert automatic_margin(profile, 5.0) == pytest.approx(max(20.0, v * v / 10.0 + 5.0))
    assert automatic_margin(profile, 0.5) == pytest.approx(v * v / 1.0 + 5.0)  # a sluggish vehicle
    slow = replace(profile, speeds=np.full_like(profile.speeds, 3.0))
    assert automatic_margin(slow, 5.0) == DEFAULT_MARGIN_M
    # a flight-ready plan for gusts: tracked within its r_R, braking at its own (lower) a_max
    gusty = replace(profile, relay_error=10.0, a_max=3.0)
    assert automatic_margin(gusty, 5.0) == pytest.approx(max(20.0, v * v / 6.0 + 10.0))
    assert automatic_margin(replace(profile, relay_error=2.0), 5.0) == automatic_margin(profile, 5.0)


def test_signed_distances_and_how_inclusion_zones_combine():
    square = [(0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0)]
    d = polygon_signed_distance([[5, 5], [5, 12], [-3, -4]], square)
    np.testing.assert_allclose(d, [5.0, -2.0, -5.0])
    to_local = lambda lat, lon: (np.asarray(lat, float), np.asarray(lon, float))  # noqa: E731 (degrees as metres)
    fence = Geofence((FencePolygon(tuple(square)),), (FenceCircle((20.0, 5.0), 4.0),
                                                      FenceCircle((5.0, 5.0), 1.0, inclusion=False)))
    pts = [[20.0, 5.0], [5.0, 5.0], [5.0, 8.0], [30.0, 30.0]]
    any_of = fence.local(to_local, INCLUSION_ANY).clearance(pts)
    all_of = fence.local(to_local, INCLUSION_ALL).clearance(pts)
    np.testing.assert_allclose(any_of, [4.0, -1.0, 2.0, -np.hypot(10, 25) + 4.0])
    assert all_of[0] < 0 and all_of[2] < 0  # inside only one of two inclusion zones
    assert LocalFence((), ()).clearance([[0, 0]])[0] == np.inf
