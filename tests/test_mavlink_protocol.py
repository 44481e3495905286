"""The mock autopilot against a plain pymavlink ground station: identity, capabilities, PING,
parameters, stream rates, the mission protocol (both message forms, all frames, errors,
re-requests), commands, offboard setpoints and their failsafe, and a mission flight with
MAV_CMD_USER_n and DO_CHANGE_SPEED items. Both flavours where they differ."""

import math
import struct
import time

import pytest

from linksim.mavproto.dialect import mavlink
from linksim.mock_autopilot.mission_server import TransferSettings
from linksim.mock_autopilot.telemetry_streams import REQUESTABLE, TelemetryBuilder
from linksim.mavproto.local_frame import PX4_SITL_HOME, deg_e7, global_from_ned
from tests.mavlink_fixtures import GroundStation, home_item, speed_item, user_item, vehicle_and_gcs, waypoint

M = mavlink
FLAVORS = ("px4", "ardupilot")


def mission_for(flavor, items):
    """ArduPilot missions carry home at seq 0."""
    return ([home_item()] if flavor == "ardupilot" else []) + items


# ---------------------------------------------------------------- identity and capabilities
@pytest.mark.parametrize("flavor", FLAVORS)
def test_heartbeat_identity_and_arm_state(flavor):
    with vehicle_and_gcs(flavor) as (ap, gs):
        hb = gs.wait_heartbeat()
        assert hb.get_msgbuf()[0] == 0xFD  # MAVLink 2 frame
        assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, 1)
        assert hb.type == M.MAV_TYPE_QUADROTOR
        assert hb.autopilot == (M.MAV_AUTOPILOT_PX4 if flavor == "px4" else M.MAV_AUTOPILOT_ARDUPILOTMEGA)
        boot = (4 << 16) | (3 << 24) if flavor == "px4" else 0  # AUTO_LOITER / STABILIZE
        assert hb.custom_mode == boot
        assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
        assert gs.arm() == M.MAV_RESULT_ACCEPTED
        hb = gs.wait("HEARTBEAT", 3, lambda m: m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
        assert hb.system_status == M.MAV_STATE_ACTIVE


@pytest.mark.parametrize("flavor", FLAVORS)
def test_autopilot_version_on_request_message_and_legacy_request(flavor):
    with vehicle_and_gcs(flavor) as (ap, gs):
        required = (M.MAV_PROTOCOL_CAPABILITY_MISSION_INT | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                    | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED)
        for command, p1 in ((M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION),
                            (M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1)):
            assert gs.command(command, p1) == M.MAV_RESULT_ACCEPTED
            version = gs.wait("AUTOPILOT_VERSION", 2)
            assert version.capabilities & required == required
            encoding = (M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE if flavor == "px4"
                        else M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST)
            assert version.capabilities & encoding
            assert version.flight_sw_version >> 24 == (1 if flavor == "px4" else 4)
        assert gs.command(M.MAV_CMD_REQUEST_MESSAGE, 280) == M.MAV_RESULT_UNSUPPORTED  # no gimbal
        assert gs.command(4242) == M.MAV_RESULT_UNSUPPORTED


def test_ping_is_echoed():
    with vehicle_and_gcs() as (ap, gs):
        gs.send(M.MAVLink_ping_message(123456789, 42, 0, 0))
        pong = gs.wait("PING", 2, lambda m: m.seq == 42)
        assert (pong.time_usec, pong.target_system, pong.target_component) == (123456789, 255, 190)


# ---------------------------------------------------------------- parameters
def _read_param(gs, name):
    gs.send(M.MAVLink_param_request_read_message(1, 1, name.encode(), -1))
    return gs.wait("PARAM_VALUE", 2, lambda m: m.param_id == name)


def test_px4_parameters_list_read_set_and_bytewise_ints():
    with vehicle_and_gcs("px4") as (ap, gs):
        gs.send(M.MAVLink_param_request_list_message(1, 1))
        first = gs.wait("PARAM_VALUE", 2)
        names = {first.param_id}
        for _ in range(first.param_count - 1):
            names.add(gs.wait("PARAM_VALUE", 2).param_id)
        assert {"MIS_TAKEOFF_ALT", "MPC_XY_CRUISE", "MPC_XY_VEL_MAX", "NAV_ACC_RAD", "COM_DL_LOSS_T"} <= names
        sysid = _read_param(gs, "MAV_SYS_ID")
        assert sysid.param_type == M.MAV_PARAM_TYPE_INT32
        assert struct.unpack("<i", struct.pack("<f", sysid.param_value))[0] == 1  # bytewise
        gs.send(M.MAVLink_param_set_message(1, 1, b"MPC_XY_CRUISE", 7.5, M.MAV_PARAM_TYPE_REAL32))
        assert gs.wait("PARAM_VALUE", 2, lambda m: m.param_id == "MPC_XY_CRUISE").param_value == 7.5
        assert ap.nav.params.cruise_speed == 7.5  # the live setting changed
        gs.send(M.MAVLink_param_set_message(1, 1, b"MPC_XY_CRUISE", -3.0, M.MAV_PARAM_TYPE_REAL32))
        assert gs.wait("PARAM_VALUE", 2, lambda m: m.param_id == "MPC_XY_CRUISE").param_value == 7.5
        gs.send(M.MAVLink_param_set_message(1, 1, b"NO_SUCH_PARAM", 1.0, M.MAV_PARAM_TYPE_REAL32))
        with pytest.raises(TimeoutError):
            gs.wait("PARAM_VALUE", 0.5, lambda m: m.param_id == "NO_SUCH_PARAM")


def test_ardupilot_parameters_in_centimetres():
    with vehicle_and_gcs("ardupilot") as (ap, gs):
        speed = _read_param(gs, "WPNAV_SPEED")
        assert speed.param_value == pytest.approx(ap.nav.params.cruise_speed * 100)
        gs.send(M.MAVLink_param_set_message(1, 1, b"WPNAV_SPEED", 650.0, M.MAV_PARAM_TYPE_REAL32))
        gs.wait("PARAM_VALUE", 2, lambda m: m.param_id == "WPNAV_SPEED")
        assert ap.nav.params.cruise_speed == pytest.approx(6.5)
        assert _read_param(gs, "SYSID_THISMAV").param_value == 1.0  # C cast


# ---------------------------------------------------------------- stream rates
def test_set_message_interval_changes_the_rate_in_simulated_time():
    with vehicle_and_gcs(speedup=10.0) as (ap, gs):
        pos = M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
        assert gs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, pos, 50_000) == M.MAV_RESULT_ACCEPTED  # 20 Hz
        assert gs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, -1) == M.MAV_RESULT_ACCEPTED
        assert gs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 1000) == M.MAV_RESULT_DENIED  # heartbeat
        assert gs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, 9999, 1000) == M.MAV_RESULT_UNSUPPORTED
        gs.drain(0.2)
        stamps, attitude = [], 0
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            m = gs.recv(0.1)
            if m is not None and m.get_type() == "GLOBAL_POSITION_INT":
                stamps.append(m.time_boot_ms)
            attitude += m is not None and m.get_type() == "ATTITUDE"
        gaps = [b - a for a, b in zip(stamps, stamps[1:])]
        # 20 Hz of simulated time on average; each sample falls on a 20 ms physics step
        assert len(gaps) > 100 and (stamps[-1] - stamps[0]) / len(gaps) == pytest.approx(50.0, abs=1.0)
        assert all(abs(g - 50) <= 20 and g % 20 == 0 for g in gaps)
        assert attitude == 0
        assert gs.command(M.MAV_CMD_GET_MESSAGE_INTERVAL, pos) == M.MAV_RESULT_ACCEPTED
        assert gs.wait("MESSAGE_INTERVAL", 2).interval_us == 50_000


# ---------------------------------------------------------------- mission protocol
def _all_frames_mission():
    o = PX4_SITL_HOME
    items = [waypoint(10, 0, 10, frame=frame) for frame in (0, 3, 10, 5, 6, 11)]
    items.append(waypoint(20, 5, 12, frame=1))
    items.append(speed_item(4.0))
    items.append(user_item(3, 0.5, 1.5, 2.5, 3.5, 4.5))
    items.append(dict(frame=2, command=M.MAV_CMD_NAV_RETURN_TO_LAUNCH, x=0, y=0, z=0.0))
    return items


@pytest.mark.parametrize("flavor", FLAVORS)
def test_mission_upload_download_both_forms_and_all_frames(flavor):
    items = mission_for(flavor, _all_frames_mission())
    with vehicle_and_gcs(flavor) as (ap, gs):
        assert gs.upload(items) == M.MAV_MISSION_ACCEPTED
        got = gs.download()
        assert len(got) == len(items)
        first = 1 if flavor == "ardupilot" else 0
        for sent, back in zip(items[first:], got[first:]):
            assert (back.frame, back.command, back.x, back.y) == (sent["frame"], sent["command"], sent["x"], sent["y"])
            assert back.z == pytest.approx(sent["z"], nan_ok=True)
        if flavor == "ardupilot":  # seq 0 reports home, frame GLOBAL, AMSL
            assert (got[0].frame, got[0].x, got[0].y, got[0].z) == (0, deg_e7(PX4_SITL_HOME.lat),
                                                                    deg_e7(PX4_SITL_HOME.lon), 488.0)
        floats = gs.download(use_int=False)
        wp = floats[first]
        assert wp.get_type() == "MISSION_ITEM"
        assert wp.x == pytest.approx(items[first]["x"] * 1e-7) and wp.y == pytest.approx(items[first]["y"] * 1e-7)
        local = floats[first + 6]
        assert (local.frame, local.x, local.y) == (1, pytest.approx(20.0), pytest.approx(5.0))
        # an upload answered with the float MISSION_ITEM: the vehicle then asks with MISSION_REQUEST
        assert gs.upload(items, use_int=False) == M.MAV_MISSION_ACCEPTED
        stored = ap.probe.mission_items()
        assert [it.int_form for it in stored[first:first + 2]] == [False, False]
        # float32 degrees keep ~0.4 m at this latitude: why MISSION_ITEM_INT exists
        assert abs(stored[first].x_int() - items[first]["x"]) <= 50
        assert stored[first + 6].x_float() == pytest.approx(20.0)
        assert ap.probe.snapshot().mission_count == len(items) - first


@pytest.mark.parametrize("flavor", FLAVORS)
def test_mission_errors_are_acknowledged_and_keep_the_old_mission(flavor):
    with vehicle_and_gcs(flavor) as (ap, gs):
        good = mission_for(flavor, [waypoint(10, 0, 10), waypoint(20, 0, 10)])
        assert gs.upload(good) == M.MAV_MISSION_ACCEPTED
        cases = [
            (dict(frame=2, command=M.MAV_CMD_DO_SET_SERVO, x=0, y=0, z=0.0), M.MAV_MISSION_UNSUPPORTED),
            (dict(waypoint(10, 0, 10), frame=M.MAV_FRAME_LOCAL_ENU), M.MAV_MISSION_UNSUPPORTED_FRAME),
            (dict(waypoint(10, 0, 10), x=95 * 10**7), M.MAV_MISSION_INVALID_PARAM5_X),
            (dict(waypoint(10, 0, 10), z=math.nan), M.MAV_MISSION_INVALID_PARAM7),
            (dict(frame=2, command=M.MAV_CMD_NAV_DELAY, param1=-1.0, x=0, y=0, z=0.0), M.MAV_MISSION_INVALID_PARAM1),
        ]
        for bad, code in cases:
            assert gs.upload(mission_for(flavor, [waypoint(5, 0, 10), bad])) == code
        assert len(gs.download()) == len(good)  # old mission intact
        # a fence is stored apart from the mission: the mission is still the old one
        fence = [dict(frame=0, command=M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, param1=100.0,
                      x=deg_e7(PX4_SITL_HOME.lat), y=deg_e7(PX4_SITL_HOME.lon), z=0.0)]
        assert gs.upload(fence, mission_type=M.MAV_MISSION_TYPE_FENCE) == M.MAV_MISSION_ACCEPTED
        assert len(gs.download(mission_type=M.MAV_MISSION_TYPE_FENCE)) == 1
        assert len(gs.download()) == len(good)
        # a mission-only clear keeps the fence
        gs.send(M.MAVLink_mission_clear_all_message(1, 1, 0))
        assert gs.wait("MISSION_ACK", 2).type == M.MAV_MISSION_ACCEPTED
        assert len(gs.download()) == (1 if flavor == "ardupilot" else 0)
        assert ap.probe.snapshot().mission_state == 1  # NO_MISSION
        assert len(gs.download(mission_type=M.MAV_MISSION_TYPE_FENCE)) == 1


def test_vehicle_rerequests_missing_items_then_cancels():
    settings = dict(mission=TransferSettings(request_timeout=0.1, max_retries=3))
    with vehicle_and_gcs(**settings) as (ap, gs):
        gs.send(M.MAVLink_mission_count_message(1, 1, 2, 0))
        requests = []
        ack = None
        end = time.monotonic() + 3.0
        while ack is None and time.monotonic() < end:
            m = gs.recv(0.5)
            if m is None:
                continue
            if m.get_type() == "MISSION_REQUEST_INT":
                requests.append((time.monotonic(), m.seq))
            elif m.get_type() == "MISSION_ACK":
                ack = m
        assert [seq for _, seq in requests] == [0, 0, 0, 0]  # first request + 3 re-requests
        assert all(b - a >= 0.09 for (a, _), (b, _) in zip(requests, requests[1:]))
        assert ack is not None and ack.type == M.MAV_MISSION_OPERATION_CANCELLED
        assert ap.probe.events("mission_upload_timeout")
        # a gap: item 1 before item 0 is ignored and item 0 asked for again
        gs.send(M.MAVLink_mission_count_message(1, 1, 2, 0))
        assert gs.wait("MISSION_REQUEST_INT", 1).seq == 0
        gs._send_item(waypoint(10, 0, 10), 1, True, 0)
        assert gs.wait("MISSION_REQUEST_INT", 1).seq == 0
        gs._send_item(waypoint(10, 0, 10), 0, True, 0)
        assert gs.wait("MISSION_REQUEST_INT", 1).seq == 1
        gs._send_item(waypoint(20, 0, 10), 1, True, 0)
        assert gs.wait("MISSION_ACK", 1).type == M.MAV_MISSION_ACCEPTED
        gs._send_item(waypoint(20, 0, 10), 1, True, 0)  # as if our ACK had been lost
        assert gs.wait("MISSION_ACK", 1).type == M.MAV_MISSION_ACCEPTED


def test_set_current_answers_with_mission_current():
    with vehicle_and_gcs() as (ap, gs):
        assert gs.upload([waypoint(10, 0, 10), waypoint(20, 0, 10), waypoint(30, 0, 10)]) == 0
        gs.send(M.MAVLink_mission_set_current_message(1, 1, 2))
        assert gs.wait("MISSION_CURRENT", 2, lambda m: m.seq == 2).total == 3
        gs.send(M.MAVLink_mission_set_current_message(1, 1, 9))  # out of range: unchanged
        assert gs.wait("MISSION_CURRENT", 2).seq == 2
        assert gs.command(M.MAV_CMD_DO_SET_MISSION_CURRENT, 1) == M.MAV_RESULT_ACCEPTED
        assert gs.command(M.MAV_CMD_DO_SET_MISSION_CURRENT, 7) == M.MAV_RESULT_DENIED
        assert ap.probe.snapshot().mission_current == 1


# ---------------------------------------------------------------- flight
@pytest.mark.parametrize("flavor", FLAVORS)
def test_mission_flight_records_user_items_and_applies_speed(flavor):
    items = mission_for(flavor, [
        waypoint(0, 0, 10), speed_item(6.0), user_item(1, 0.75, 1.0, 0.0, 0.0, 9.0),
        waypoint(60, 0, 10), user_item(2, 0.25), speed_item(12.0), waypoint(60, 60, 10),
    ])
    first = 1 if flavor == "ardupilot" else 0
    with vehicle_and_gcs(flavor, speedup=25.0) as (ap, gs):
        assert gs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 100_000) == 0
        assert gs.upload(items) == M.MAV_MISSION_ACCEPTED
        assert gs.arm() == M.MAV_RESULT_ACCEPTED
        assert gs.set_mode(flavor, "AUTO_MISSION" if flavor == "px4" else "AUTO") == M.MAV_RESULT_ACCEPTED
        if flavor == "ardupilot":
            assert gs.command(M.MAV_CMD_MISSION_START, 0, 0) == M.MAV_RESULT_ACCEPTED
        done = gs.wait("MISSION_CURRENT", 20, lambda m: m.mission_state == 5)  # COMPLETE
        assert done.seq == len(items) - 1
        gs.wait("NAMED_VALUE_INT", 2, lambda m: m.name == "MIS_REACH" and m.value == len(items) - 1)
        reached = [m.seq for _, m in gs.log if m.get_type() == "MISSION_ITEM_REACHED"]
        assert reached == list(range(first, len(items)))
        exec_seqs = [m.value for _, m in gs.log if m.get_type() == "NAMED_VALUE_INT" and m.name == "MIS_EXEC"]
        expected = [first + i for i in (1, 2, 4, 5)]
        assert exec_seqs == expected
        executed = ap.probe.executed_commands()
        assert [c.seq for c in executed] == expected
        assert executed[1].command == M.MAV_CMD_USER_1 and executed[1].params[0] == 0.75
        assert executed[1].params[6] == 9.0
        assert executed[3].detail["applied"] == 12.0
        # the legs took length / speed of simulated time
        nv = {m.value: m.time_boot_ms for _, m in gs.log if m.get_type() == "NAMED_VALUE_INT" and m.name == "MIS_REACH"}
        leg1 = (nv[first + 3] - nv[first]) / 1000.0
        leg2 = (nv[first + 6] - nv[first + 3]) / 1000.0
        a = ap.vehicle.limits.a_max
        assert leg1 == pytest.approx(60 / 6.0 + 6.0 / (2 * a), abs=0.5)  # cruise + speed-up loss
        # cruise + speed-up loss + the stop at the last waypoint (braking at a/2)
        assert leg2 == pytest.approx(60 / 12.0 + 6.0 / (2 * a) + 12.0 / a, abs=1.0)

        def top_speed(t0, t1):
            return max(math.hypot(m.vx, m.vy) / 100 for m in gs.track if t0 <= m.time_boot_ms <= t1)
        assert top_speed(nv[first], nv[first + 3]) == pytest.approx(6.0, abs=0.05)
        assert top_speed(nv[first + 3], nv[first + 6]) == pytest.approx(12.0, abs=0.05)
        assert ap.probe.snapshot().energy_j > 0


@pytest.mark.parametrize("flavor", FLAVORS)
def test_takeoff_land_rtl_and_disarm_rules(flavor):
    with vehicle_and_gcs(flavor, speedup=25.0) as (ap, gs):
        assert gs.command(M.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7)) == M.MAV_RESULT_DENIED  # not armed
        assert gs.arm() == M.MAV_RESULT_ACCEPTED
        if flavor == "ardupilot":
            assert gs.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 8.0) == M.MAV_RESULT_DENIED  # not GUIDED
            assert gs.set_mode(flavor, "GUIDED") == M.MAV_RESULT_ACCEPTED
            assert gs.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 8.0) == M.MAV_RESULT_ACCEPTED
            target = 8.0
        else:
            assert gs.command(M.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7)) == M.MAV_RESULT_ACCEPTED
            target = 10.0  # MIS_TAKEOFF_ALT
        ap.probe.wait_until(lambda s: abs(-s.down - target) < 0.5, 10)
        assert gs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0) == M.MAV_RESULT_DENIED  # in the air
        assert gs.set_mode(flavor, "MANUAL" if flavor == "px4" else "ACRO") == M.MAV_RESULT_DENIED
        # reposition 30 m north at 15 m/s, then return home and land
        lat, lon = global_from_ned(30.0, 0.0, PX4_SITL_HOME)
        assert gs.command(M.MAV_CMD_DO_REPOSITION, 15.0, 1, 0, math.nan, deg_e7(lat), deg_e7(lon), target,
                          int_frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT) == M.MAV_RESULT_ACCEPTED
        ap.probe.wait_until(lambda s: abs(s.north - 30.0) < 0.5 and abs(s.vn) < 0.3, 10)
        assert gs.command(M.MAV_CMD_NAV_RETURN_TO_LAUNCH) == M.MAV_RESULT_ACCEPTED
        rtl = (4 << 16) | (5 << 24) if flavor == "px4" else 6
        gs.wait("HEARTBEAT", 2, lambda m: m.custom_mode == rtl)
        snap = ap.probe.wait_until(lambda s: s.landed and not s.armed, 20)
        assert math.hypot(snap.north, snap.east) < 2.0
        assert ap.probe.events("auto_disarm")
        assert gs.arm() == M.MAV_RESULT_DENIED  # arming refused in RTL


def test_px4_offboard_needs_a_stream_and_falls_back_to_hold():
    with vehicle_and_gcs("px4", speedup=20.0) as (ap, gs):
        assert gs.arm() == 0
        assert gs.set_mode("px4", "OFFBOARD") == M.MAV_RESULT_TEMPORARILY_REJECTED  # no setpoints yet
        pos_only = 0b110111111000  # use x, y, z
        stop = time.monotonic() + 1.0

        def stream(n, e, d):
            gs.send(M.MAVLink_set_position_target_local_ned_message(
                0, 1, 1, M.MAV_FRAME_LOCAL_NED, pos_only, n, e, d, 0, 0, 0, 0, 0, 0, 0, 0))

        stream(20.0, 10.0, -8.0)
        assert gs.set_mode("px4", "OFFBOARD") == M.MAV_RESULT_ACCEPTED
        while time.monotonic() < stop + 1.0:
            stream(20.0, 10.0, -8.0)
            time.sleep(0.05)
            if abs(ap.probe.snapshot().north - 20.0) < 0.3:
                break
        snap = ap.probe.snapshot()
        assert snap.mode == "OFFBOARD" and abs(snap.north - 20.0) < 0.5 and abs(snap.east - 10.0) < 0.5
        # stop streaming: after COM_OF_LOSS_T (1 s wall) PX4 leaves OFFBOARD for HOLD
        gs.wait("HEARTBEAT", 3, lambda m: m.custom_mode == (4 << 16) | (3 << 24))
        assert ap.probe.events("failsafe_offboard_timeout")
        assert ap.probe.snapshot().mode == "AUTO_LOITER"


def test_ardupilot_guided_global_setpoint():
    with vehicle_and_gcs("ardupilot", speedup=20.0) as (ap, gs):
        assert gs.arm() == 0 and gs.set_mode("ardupilot", "GUIDED") == 0
        assert gs.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10.0) == 0
        ap.probe.wait_until(lambda s: -s.down > 9.0, 10)
        lat, lon = global_from_ned(-25.0, 15.0, PX4_SITL_HOME)
        for _ in range(60):
            gs.send(M.MAVLink_set_position_target_global_int_message(
                0, 1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 0b110111111000, deg_e7(lat), deg_e7(lon),
                12.0, 0, 0, 0, 0, 0, 0, 0, 0))
            time.sleep(0.05)
            snap = ap.probe.snapshot()
            if abs(snap.north + 25.0) < 0.5 and abs(snap.east - 15.0) < 0.5:
                break
        assert abs(snap.north + 25.0) < 0.5 and abs(snap.east - 15.0) < 0.5 and abs(-snap.down - 12.0) < 0.5
        # without a stream, GUIDED holds (and stays GUIDED)
        gs.drain(1.5)
        assert ap.probe.snapshot().mode == "GUIDED"


def test_telemetry_matches_the_vehicle():
    with vehicle_and_gcs("px4", speedup=20.0) as (ap, gs):
        assert gs.arm() == 0
        assert gs.command(M.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7)) == 0
        ap.probe.wait_until(lambda s: -s.down > 5.0, 10)
        gp = gs.wait("GLOBAL_POSITION_INT", 2)
        ext = gs.wait("EXTENDED_SYS_STATE", 2)
        assert ext.landed_state in (M.MAV_LANDED_STATE_IN_AIR, M.MAV_LANDED_STATE_TAKEOFF)
        assert gp.alt - gp.relative_alt == 488_000
        home = gs.wait("HOME_POSITION", 3)
        assert (home.latitude, home.longitude) == (deg_e7(PX4_SITL_HOME.lat), deg_e7(PX4_SITL_HOME.lon))
        bat = gs.wait("BATTERY_STATUS", 5)
        assert bat.energy_consumed > 0 and 0 < bat.battery_remaining <= 100
        gps = gs.wait("GPS_RAW_INT", 3)
        assert gps.fix_type == 3 and gps.satellites_visible > 0


def test_every_requestable_message_has_the_builder_its_name_gives():
    """REQUEST_MESSAGE builds a message by the method named as it in lower case: each requestable
    id has that method (VFR_HUD, sent only on request, among them)."""
    names = {mavlink.mavlink_map[i].msgname.lower() for i in REQUESTABLE}
    assert "vfr_hud" in names
    assert [n for n in sorted(names) if not callable(getattr(TelemetryBuilder, n, None))] == []
    # negative control: a message the mock does not build has no such method
    assert getattr(TelemetryBuilder, mavlink.mavlink_map[mavlink.MAVLINK_MSG_ID_PARAM_VALUE].msgname.lower(),
                   None) is None
