"""Fences and rally points on the mock against a plain pymavlink ground station: the mission
protocol with mission_type FENCE / RALLY (upload, download, clear, bad lists refused), the
parameters that enable and act on a breach with each firmware's defaults, the breach actions
(hold, RTL, land, and nothing while ArduPilot's fence is disabled) and RTL to the nearest
rally point. MAVSDK's Geofence plugin against the PX4 flavour is in test_mavlink_mavsdk.py."""

import json
import math
import struct
import time

import pytest

from linksim.mavproto.dialect import mavlink
from linksim.mavproto.local_frame import PX4_SITL_HOME, deg_e7, global_from_ned
from tests.mavlink_fixtures import GroundStation, vehicle_and_gcs

M = mavlink
FENCE, RALLY = M.MAV_MISSION_TYPE_FENCE, M.MAV_MISSION_TYPE_RALLY
BOX = [(40.0, -40.0), (40.0, 40.0), (-40.0, 40.0), (-40.0, -40.0)]  # north, east (m): the inclusion square
ALT = 10.0


def at(north, east):
    lat, lon = global_from_ned(north, east, PX4_SITL_HOME)
    return deg_e7(lat), deg_e7(lon)


def polygon(points, command=M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, count=None):
    return [dict(frame=0, command=command, param1=float(count or len(points)), x=at(n, e)[0], y=at(n, e)[1], z=0.0)
            for n, e in points]


def circle(north, east, radius, command=M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION):
    x, y = at(north, east)
    return dict(frame=0, command=command, param1=radius, x=x, y=y, z=0.0)


def rally(north, east, alt=15.0):
    x, y = at(north, east)
    return dict(frame=3, command=M.MAV_CMD_NAV_RALLY_POINT, x=x, y=y, z=alt)


def param(gs, flavor, name, value=None, ptype=M.MAV_PARAM_TYPE_INT32):
    """Read (value None) or set a parameter; returns its value as the vehicle reports it."""
    if value is None:
        gs.send(M.MAVLink_param_request_read_message(1, 1, name.encode(), -1))
    else:
        wire = struct.unpack("<f", struct.pack("<i", int(value)))[0] \
            if flavor == "px4" and ptype == M.MAV_PARAM_TYPE_INT32 else float(value)
        gs.send(M.MAVLink_param_set_message(1, 1, name.encode(), wire, ptype))
    msg = gs.wait("PARAM_VALUE", 3, lambda m: m.param_id == name)
    if flavor == "px4" and msg.param_type == M.MAV_PARAM_TYPE_INT32:
        return struct.unpack("<i", struct.pack("<f", msg.param_value))[0]
    return msg.param_value


def take_off(ap, gs, flavor):
    assert gs.arm() == M.MAV_RESULT_ACCEPTED
    if flavor == "ardupilot":
        assert gs.set_mode(flavor, "GUIDED") == M.MAV_RESULT_ACCEPTED
        assert gs.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, ALT) == M.MAV_RESULT_ACCEPTED
    else:
        assert gs.command(M.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7)) == M.MAV_RESULT_ACCEPTED
    ap.probe.wait_until(lambda s: abs(-s.down - ALT) < 0.5, 10)


def wait_event(ap, kind, timeout):
    """The first event of ``kind`` (bounded wall-clock wait)."""
    deadline = time.monotonic() + timeout
    while not ap.probe.events(kind):
        assert time.monotonic() < deadline, f"no {kind} event within {timeout} s"
        time.sleep(0.01)
    return ap.probe.events(kind)[0]


def go_to(gs, north, east, speed=10.0):
    x, y = at(north, east)
    assert gs.command(M.MAV_CMD_DO_REPOSITION, speed, 1, 0, math.nan, x, y, ALT,
                      int_frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT) == M.MAV_RESULT_ACCEPTED


# ---------------------------------------------------------------- the protocol
def test_ardupilot_fence_and_rally_round_trips_with_pymavlink():
    with vehicle_and_gcs("ardupilot") as (ap, gs):
        fence = polygon(BOX) + [circle(10.0, 10.0, 5.0)]
        assert gs.upload(fence, mission_type=FENCE) == M.MAV_MISSION_ACCEPTED
        back = gs.download(mission_type=FENCE)
        assert [(m.command, m.param1, m.x, m.y, m.mission_type) for m in back] == \
            [(f["command"], f["param1"], f["x"], f["y"], FENCE) for f in fence]
        points = [rally(30.0, 20.0), rally(-25.0, 5.0, 20.0)]
        assert gs.upload(points, mission_type=RALLY) == M.MAV_MISSION_ACCEPTED
        back = gs.download(mission_type=RALLY)
        assert [(m.command, m.x, m.y, m.z) for m in back] == [(p["command"], p["x"], p["y"], p["z"]) for p in points]
        assert len(gs.download()) == 1  # the mission is apart: ArduPilot's home only
        # a polygon with fewer vertices than its count is refused; the stored fence stays
        assert gs.upload(polygon(BOX[:3], count=4), mission_type=FENCE) == M.MAV_MISSION_INVALID_PARAM1
        assert gs.upload([circle(0, 0, -5.0)], mission_type=FENCE) == M.MAV_MISSION_INVALID_PARAM1
        assert gs.upload([rally(0, 0)], mission_type=FENCE) == M.MAV_MISSION_UNSUPPORTED
        assert len(gs.download(mission_type=FENCE)) == len(fence)
        assert ap.fences.fence.polygons[0].inclusion and not ap.fences.fence.circles[0].inclusion
        # clear one type, then all
        gs.send(M.MAVLink_mission_clear_all_message(1, 1, FENCE))
        assert gs.wait("MISSION_ACK", 2).type == M.MAV_MISSION_ACCEPTED
        assert gs.download(mission_type=FENCE) == [] and len(gs.download(mission_type=RALLY)) == 2
        gs.send(M.MAVLink_mission_clear_all_message(1, 1, M.MAV_MISSION_TYPE_ALL))
        assert gs.wait("MISSION_ACK", 2).type == M.MAV_MISSION_ACCEPTED
        assert gs.download(mission_type=RALLY) == []
        # ArduCopter's defaults: fence disabled, action 1 (RTL or land), type 7
        assert param(gs, "ardupilot", "FENCE_ENABLE") == 0
        assert param(gs, "ardupilot", "FENCE_ACTION") == 1
        assert param(gs, "ardupilot", "FENCE_TYPE") == 7
        assert param(gs, "ardupilot", "FENCE_ACTION", 9) == 1  # out of range: unchanged


def test_px4_stores_rally_points_as_safe_points_and_holds_by_default():
    with vehicle_and_gcs("px4") as (ap, gs):
        assert gs.upload([rally(30.0, 20.0)], mission_type=RALLY) == M.MAV_MISSION_ACCEPTED
        assert len(gs.download(mission_type=RALLY)) == 1
        assert gs.upload(polygon(BOX), mission_type=FENCE) == M.MAV_MISSION_ACCEPTED
        assert param(gs, "px4", "GF_ACTION") == 2  # hold
        assert param(gs, "px4", "GF_ACTION", 4) == 2  # termination stays behind the circuit breaker
        assert param(gs, "px4", "GF_ACTION", 5) == 5
        assert not ap.probe.events("mission_type_refused")


# ---------------------------------------------------------------- breaches
@pytest.mark.parametrize("flavor, params, mode, action", [
    ("px4", {}, "AUTO_LOITER", "hold"),
    ("px4", {"GF_ACTION": 3}, "AUTO_RTL", "rtl"),
    ("ardupilot", {"FENCE_ENABLE": 1, "FENCE_ACTION": 2}, "LAND", "land"),
    ("ardupilot", {"FENCE_ENABLE": 1, "FENCE_ACTION": 4}, "BRAKE", "hold"),
    ("ardupilot", {}, None, None),  # FENCE_ENABLE 0 (the default): the fence is stored, not enforced
])
def test_a_breach_triggers_the_configured_action(flavor, params, mode, action):
    with vehicle_and_gcs(flavor) as (ap, gs):
        assert gs.upload(polygon(BOX), mission_type=FENCE) == M.MAV_MISSION_ACCEPTED
        for name, value in params.items():
            assert param(gs, flavor, name, value) == value
        take_off(ap, gs, flavor)
        go_to(gs, 100.0, 0.0)
        if action is None:
            ap.probe.wait_until(lambda s: abs(s.north - 100.0) < 1.0, 20)
            assert not ap.probe.events("failsafe_geofence_breach")
            assert not gs.wait("SYS_STATUS", 5).onboard_control_sensors_enabled & M.MAV_SYS_STATUS_GEOFENCE
            return
        event = wait_event(ap, "failsafe_geofence_breach", 15)
        assert ap.probe.wait_until(lambda s: s.mode == mode, 2)
        assert event.detail["action"] == action and 0 < event.detail["outside_m"] < 3.0
        status = gs.wait("FENCE_STATUS", 3, lambda m: m.breach_status == 1)
        assert status.breach_count == 1 and status.breach_type == M.FENCE_BREACH_BOUNDARY
        gs.wait("STATUSTEXT", 3, lambda m: "geofence breach" in m.text)
        fence_bit = M.MAV_SYS_STATUS_GEOFENCE
        assert gs.wait("SYS_STATUS", 5).onboard_control_sensors_enabled & fence_bit
        if action in ("hold", "land"):  # it stays outside: SYS_STATUS shows the fence unhealthy
            gs.wait("SYS_STATUS", 5, lambda m: not m.onboard_control_sensors_health & fence_bit)
        if action == "hold":
            snap = ap.probe.wait_until(lambda s: math.hypot(s.vn, s.ve) < 0.2, 10)
            assert 40.0 < snap.north < 70.0  # stopped past the fence (braking), not at the target
        elif action == "land":
            snap = ap.probe.wait_until(lambda s: s.landed, 20)
            assert 40.0 < snap.north < 55.0
        else:
            snap = ap.probe.wait_until(lambda s: s.landed, 30)
            assert math.hypot(snap.north, snap.east) < 2.0


def test_ardupilot_breach_rtl_lands_at_the_nearest_rally_point(tmp_path):
    events = tmp_path / "events.jsonl"
    with vehicle_and_gcs("ardupilot", events_path=str(events)) as (ap, gs):
        assert gs.upload(polygon(BOX), mission_type=FENCE) == M.MAV_MISSION_ACCEPTED
        assert gs.upload([rally(30.0, 20.0), rally(-30.0, -30.0)], mission_type=RALLY) == M.MAV_MISSION_ACCEPTED
        assert param(gs, "ardupilot", "FENCE_ENABLE", 1) == 1  # FENCE_ACTION 1: RTL
        take_off(ap, gs, "ardupilot")
        go_to(gs, 70.0, 0.0)
        gs.wait("HEARTBEAT", 15, lambda m: m.custom_mode == 6)  # RTL
        snap = ap.probe.wait_until(lambda s: s.landed and not s.armed, 30)
        assert math.hypot(snap.north - 30.0, snap.east - 20.0) < 2.0  # the rally point, not home
        assert ap.probe.events("rtl_destination")[-1].detail["rally_point"] == 0
    logged = [json.loads(line) for line in events.read_text().splitlines()]
    breach = [e for e in logged if e["kind"] == "failsafe_geofence_breach"]
    assert len(breach) == 1 and breach[0]["action"] == "rtl"  # in the events file too


@pytest.mark.parametrize("include_home, lands_at", [(1, (0.0, 0.0)), (0, (-50.0, 0.0))])
def test_ardupilot_rtl_takes_home_when_closer_unless_rally_incl_home_is_off(include_home, lands_at):
    with vehicle_and_gcs("ardupilot") as (ap, gs):
        assert gs.upload([rally(-50.0, 0.0)], mission_type=RALLY) == M.MAV_MISSION_ACCEPTED
        assert param(gs, "ardupilot", "RALLY_INCL_HOME", include_home) == include_home
        take_off(ap, gs, "ardupilot")
        go_to(gs, 20.0, 0.0)
        ap.probe.wait_until(lambda s: abs(s.north - 20.0) < 0.5 and abs(s.vn) < 0.3, 10)
        assert gs.command(M.MAV_CMD_NAV_RETURN_TO_LAUNCH) == M.MAV_RESULT_ACCEPTED
        snap = ap.probe.wait_until(lambda s: s.landed and not s.armed, 30)
        assert math.hypot(snap.north - lands_at[0], snap.east - lands_at[1]) < 2.0


def test_a_breach_while_landing_keeps_the_landing():
    """A fence that the vehicle is outside of while it lands does not turn the landing into a
    hold (the default action): the breach is logged, the vehicle lands. Before it lands, the same
    breach holds it (test_a_breach_triggers_the_configured_action, the control)."""
    with vehicle_and_gcs("px4") as (ap, gs):
        take_off(ap, gs, "px4")
        go_to(gs, 100.0, 0.0)
        ap.probe.wait_until(lambda s: abs(s.north - 100.0) < 1.0, 20)
        assert gs.command(M.MAV_CMD_NAV_LAND, *([math.nan] * 7)) == M.MAV_RESULT_ACCEPTED
        ap.probe.wait_until(lambda s: s.mode == "AUTO_LAND", 3)
        assert gs.upload(polygon(BOX), mission_type=FENCE) == M.MAV_MISSION_ACCEPTED  # (100, 0) is outside
        wait_event(ap, "geofence_breach_while_landing", 10)
        snap = ap.probe.wait_until(lambda s: s.landed, 30)
        assert abs(snap.north - 100.0) < 2.0 and not ap.probe.events("failsafe_geofence_breach")
