"""The operating area as a fence in real flights against our mock (a subprocess): the default
flight uploads its fence and PASSes the geofence check; a fence drawn across the path is
breached, the vehicle's configured action happens (read back from the .tlog) and the check
FAILs (the negative control)."""

from __future__ import annotations

import numpy as np
import pytest
from flight_fixtures import straight_plan
from mavlink_fixtures import scaled_speedup

import linksim.mock_autopilot  # noqa: F401  (MAVLink 2 before pymavlink.mavutil is imported)
from linksim.flight.flight_settings import FlightSettings
from linksim.flight.geodesy import DEFAULT_ORIGIN, PlanFrame
from linksim.flight.session import fly_plan, validate_flight_document
from linksim.mavproto.modes import ARDUCOPTER_MODES, PX4_MODES
from planner.plan import plan_to_dict
from pymavlink import mavutil

FRAME = PlanFrame(DEFAULT_ORIGIN, "px4")
MISSION_SPEEDUP, OFFBOARD_SPEEDUP, MIN_SPEEDUP = 50.0, 10.0, 2.0


@pytest.fixture(scope="module")
def straight_doc():
    return plan_to_dict(straight_plan())


def _check(doc, name="geofence"):
    return next(c for c in doc["checks"] if c["id"] == name)


@pytest.mark.timeout(300)
@pytest.mark.parametrize("flavor", ["px4", "ardupilot"])
def test_the_flight_uploads_its_operating_area_and_stays_inside(straight_doc, flavor):
    settings = FlightSettings(mode="mission", flavor=flavor, seed=1,
                              speedup=scaled_speedup(MISSION_SPEEDUP, MIN_SPEEDUP))
    doc = fly_plan(straight_doc, settings)
    validate_flight_document(doc)
    fence = doc["geofence"]
    assert fence["verified"] and fence["source"] == "convex hull" and fence["margin_m"] == 20.0
    assert fence["breaches"] == []
    assert fence["vehicle_params"] == ({"FENCE_TYPE": 4, "FENCE_ENABLE": 1} if flavor == "ardupilot" else {})
    check = _check(doc)
    assert check["verdict"] == "PASS", check["message"]
    assert set(check["phases"]) == {"approach", "phase1", "phase2", "return"}
    assert all(v is not None and v > 10.0 for v in check["phases"].values()), check["phases"]
    assert doc["overall"] == "PASS", [(c["id"], c["message"]) for c in doc["checks"] if c["verdict"] != "PASS"]


@pytest.mark.timeout(300)
def test_without_a_fence_there_is_no_geofence_check(straight_doc):
    settings = FlightSettings(mode="mission", flavor="ardupilot", seed=1, geofence=False,
                              speedup=scaled_speedup(MISSION_SPEEDUP, MIN_SPEEDUP))
    doc = fly_plan(straight_doc, settings)
    validate_flight_document(doc)
    assert doc["geofence"] is None and "geofence" not in {c["id"] for c in doc["checks"]}
    assert doc["overall"] == "PASS"


def _fence_across_the_path(plan_doc, x_cut: float, west: float = -150.0):
    """A rectangle from ``west`` m behind q_I to x = ``x_cut`` (plan metres), 60 m either side of
    the straight path: with the defaults it holds take-off, run-up and the first part of the
    schedule, and the path leaves it during the schedule."""
    q_I = np.asarray(plan_doc["scenario"]["q_I"], dtype=float)
    corners = q_I + np.array([[west, -60.0], [x_cut - q_I[0], -60.0], [x_cut - q_I[0], 60.0], [west, 60.0]])
    lat, lon, _ = FRAME.to_geodetic(corners, 0.0)
    return [[float(a), float(b)] for a, b in zip(lat, lon)]


def _modes_after_breach(tlog, flavor):
    """Mode names in the vehicle's HEARTBEATs after its first FENCE_STATUS breach, in order."""
    names = {m.custom_mode: m.name for m in (PX4_MODES if flavor == "px4" else ARDUCOPTER_MODES).values()}
    log = mavutil.mavlink_connection(str(tlog))
    seen, breached = [], False
    while (msg := log.recv_match(type=["HEARTBEAT", "FENCE_STATUS"])) is not None:
        if msg.get_type() == "FENCE_STATUS" and msg.breach_status:
            breached = True
        elif breached and msg.get_type() == "HEARTBEAT" and msg.get_srcComponent() == 1:
            name = names.get(msg.custom_mode)
            if not seen or seen[-1] != name:
                seen.append(name)
    log.close()
    return seen


@pytest.mark.timeout(300)
@pytest.mark.parametrize("mode, flavor, actions", [
    ("offboard", "px4", ["AUTO_LOITER", "AUTO_LAND"]),  # GF_ACTION 2: hold; the bridge then lands it
    ("mission", "ardupilot", ["RTL"]),  # FENCE_ACTION 1: RTL, which lands at home
])
def test_a_fence_across_the_path_is_breached_and_the_action_happens(tmp_path, straight_doc, mode, flavor, actions):
    x_cut = 300.0
    speedup = scaled_speedup(OFFBOARD_SPEEDUP if mode == "offboard" else MISSION_SPEEDUP, MIN_SPEEDUP)
    settings = FlightSettings(mode=mode, flavor=flavor, seed=2, speedup=speedup, tlog=tmp_path / "f.tlog",
                              fence_polygon=_fence_across_the_path(straight_doc, x_cut))
    doc = fly_plan(straight_doc, settings)
    validate_flight_document(doc)
    fence = doc["geofence"]
    assert fence["source"] == "given" and fence["verified"]
    assert len(fence["breaches"]) >= 1 and fence["breaches"][0]["schedule_time"] > 0  # during the schedule
    check = _check(doc)
    assert check["verdict"] == "FAIL" and check["breaches"] >= 1, check["message"]
    assert doc["overall"] == "FAIL"
    assert any("failsafe geofence breach" in line for line in doc["telemetry"]["statustext"])
    seen = _modes_after_breach(tmp_path / "f.tlog", flavor)
    assert seen[:len(actions)] == actions, seen


@pytest.mark.timeout(300)
def test_a_breach_before_the_schedule_still_gives_a_failed_flight_document(tmp_path, straight_doc):
    """The fence's west edge between q_I and the run-up point: PX4 holds on the way to the
    run-up, the bridge lands it; no slot is flown, and the geofence check still FAILs."""
    settings = FlightSettings(mode="mission", flavor="px4", seed=3, tlog=tmp_path / "f.tlog",
                              speedup=scaled_speedup(MISSION_SPEEDUP, MIN_SPEEDUP),
                              fence_polygon=_fence_across_the_path(straight_doc, 300.0, west=-5.0))
    doc = fly_plan(straight_doc, settings)
    validate_flight_document(doc)
    assert doc["geofence"]["breaches"][0]["schedule_time"] < 0
    assert _check(doc)["verdict"] == "FAIL" and doc["overall"] == "FAIL"
    assert {c["verdict"] for c in doc["checks"] if c["id"] != "geofence"} == {"INCONCLUSIVE"}
    assert _modes_after_breach(tmp_path / "f.tlog", "px4")[:2] == ["AUTO_LOITER", "AUTO_LAND"]
