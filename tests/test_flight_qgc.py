"""QGroundControl .plan export and import: exact round trip, structure, bad files."""

from __future__ import annotations

import json

import numpy as np
import pytest
from flight_fixtures import WGS84

from linksim.flight.mission_builder import build_mission, flight_profile
from linksim.flight.mission_schedule import schedule_from_mission
from linksim.flight.qgc import QGCPlanError, qgc_plan_document, read_qgc_plan, write_qgc_plan


@pytest.fixture(scope="module")
def layout(small_prop_plan):
    return build_mission(flight_profile(small_prop_plan), WGS84)


def test_round_trip_is_item_by_item_exact(tmp_path, small_prop_plan, layout):
    path = write_qgc_plan(tmp_path / "relay.plan", layout.items, small_prop_plan.scenario.q_I, WGS84)
    items, home = read_qgc_plan(path)
    assert len(items) == len(layout.items)
    for a, b in zip(layout.items, items):
        assert a.seq == b.seq and a.command == b.command and a.frame == b.frame
        assert (a.x, a.y, a.autocontinue) == (b.x, b.y, b.autocontinue)
        for name in ("param1", "param2", "param3", "param4", "z"):
            va, vb = getattr(a, name), getattr(b, name)
            assert va == vb or (np.isnan(va) and np.isnan(vb)), (a.seq, name)
    lat, lon, _ = WGS84.to_geodetic(np.asarray(small_prop_plan.scenario.q_I))
    assert home == pytest.approx([float(lat), float(lon), WGS84.origin.alt_m])
    sched = schedule_from_mission(items, WGS84)
    np.testing.assert_allclose(sched.waypoints, small_prop_plan.design.waypoints, atol=0.012)
    np.testing.assert_array_equal(sched.P_S, small_prop_plan.design.P_S)  # doubles survive JSON
    np.testing.assert_array_equal(sched.P_R, small_prop_plan.design.P_R)


def test_document_follows_qgroundcontrols_plan_format(small_prop_plan, layout):
    doc = qgc_plan_document(layout.items, small_prop_plan.scenario.q_I, WGS84, flavor="ardupilot")
    assert doc["fileType"] == "Plan" and doc["version"] == 1
    assert doc["groundStation"] == "QGroundControl"
    mission = doc["mission"]
    assert mission["version"] == 2 and mission["firmwareType"] == 3 and mission["vehicleType"] == 2
    first = mission["items"][0]
    assert first["type"] == "SimpleItem" and first["command"] == 22 and first["doJumpId"] == 1
    assert len(first["params"]) == 7 and first["params"][3] is None  # NaN yaw as null
    assert first["AltitudeMode"] == 1 and first["Altitude"] == small_prop_plan.scenario.H
    json.dumps(doc, allow_nan=False)  # strict JSON: no NaN literals
    # an ArduPilot home placeholder at seq 0 goes to plannedHomePosition, not into the items
    ardu = build_mission(flight_profile(small_prop_plan), WGS84, home_item=True)
    doc2 = qgc_plan_document(ardu.items, small_prop_plan.scenario.q_I, WGS84)
    assert len(doc2["mission"]["items"]) == len(layout.items)


@pytest.mark.parametrize("content, fragment", [
    ("{not json", "not valid JSON"),
    ('{"fileType": "Mission"}', "not a QGroundControl plan"),
    ('{"fileType": "Plan", "mission": {"version": 2, "items": [], "plannedHomePosition": [1, 2, 3]}}',
     "no items"),
    ('{"fileType": "Plan", "mission": {"version": 1, "items": [{}], "plannedHomePosition": [1, 2, 3]}}',
     "mission version"),
    ('{"fileType": "Plan", "mission": {"version": 2, "items": [{"type": "ComplexItem"}], '
     '"plannedHomePosition": [1, 2, 3]}}', "only SimpleItem"),
    ('{"fileType": "Plan", "mission": {"version": 2, "items": [{"type": "SimpleItem", "command": 16, '
     '"frame": 3, "params": [0, 0, 0, 0, null, 8, 50]}], "plannedHomePosition": [1, 2, 3]}}',
     "latitude and longitude"),
    ('{"fileType": "Plan", "mission": {"version": 2, "items": [{"type": "SimpleItem", "command": 16, '
     '"frame": 3, "params": [0, 0, 0]}], "plannedHomePosition": [1, 2, 3]}}', "7 values"),
])
def test_bad_plan_files_give_one_line(tmp_path, content, fragment):
    path = tmp_path / "bad.plan"
    path.write_text(content)
    with pytest.raises(QGCPlanError, match=fragment) as err:
        read_qgc_plan(path)
    assert "\n" not in str(err.value) and str(path) in str(err.value)


def test_missing_file(tmp_path):
    with pytest.raises(QGCPlanError, match="no such file"):
        read_qgc_plan(tmp_path / "absent.plan")
