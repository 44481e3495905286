"""Faults: 30 % loss both ways still uploads and flies; duplicated, reordered and corrupted
datagrams, random bytes and random well-formed messages never crash the mock (and it keeps
answering); losing the ground link triggers HOLD then RTL (and does not without a loss)."""

import asyncio
import math
import random
import socket
import time

import pytest

from linksim.mavproto.dialect import mavlink
from linksim.mock_autopilot.autopilot import MockAutopilot
from linksim.mock_autopilot.mission_server import TransferSettings
from linksim.mock_autopilot.settings import AutopilotSettings
from tests.mavlink_fixtures import (FaultModel, FaultyRelay, GroundStation, home_item, load_factor,
                                   set_mavsdk_timeout, speed_item, user_item, waypoint)

M = mavlink


def start(flavor="px4", speedup=20.0, **kw):
    kw.setdefault("takeoff_alt", 10.0)
    return MockAutopilot(AutopilotSettings(flavor=flavor, urls=("udpin:127.0.0.1:0",), speedup=speedup,
                                           **kw)).start()


def mission(flavor, n_legs=8):
    items = [home_item()] if flavor == "ardupilot" else []
    items += [waypoint(0, 0, 10), speed_item(10.0)]
    for k in range(1, n_legs + 1):
        items.append(user_item(1, 0.1 * k))
        items.append(waypoint(10.0 * k, 10.0 * (k % 2), 10))
    return items


@pytest.mark.timeout(120)
@pytest.mark.parametrize("flavor", ("px4", "ardupilot"))
def test_thirty_percent_loss_both_ways_still_uploads_and_flies(flavor):
    ap = start(flavor, speedup=20.0, mission=TransferSettings(request_timeout=0.1, max_retries=50))
    relay = FaultyRelay(ap.links[0].port, uplink=FaultModel(drop=0.3), downlink=FaultModel(drop=0.3), seed=11)
    gs = GroundStation(relay.client_url)
    try:
        gs.wait_heartbeat(10)
        items = mission(flavor)
        assert gs.upload(items, timeout=60, item_timeout=0.1) == M.MAV_MISSION_ACCEPTED
        back = gs.download(timeout=60, item_timeout=0.1)
        first = 1 if flavor == "ardupilot" else 0
        assert [(m.command, m.x, m.y) for m in back[first:]] == [(i["command"], i["x"], i["y"]) for i in items[first:]]
        assert gs.arm(timeout=10, retries=20) == M.MAV_RESULT_ACCEPTED
        mode = "AUTO_MISSION" if flavor == "px4" else "AUTO"
        assert gs.set_mode(flavor, mode, timeout=10, retries=20) == M.MAV_RESULT_ACCEPTED
        snap = ap.probe.wait_until(lambda s: s.mission_state == 5, 30)  # COMPLETE
        assert math.hypot(snap.north - 80.0, snap.east - 0.0) < 3.0
        # the client sees it too, despite the loss (MISSION_CURRENT is streamed)
        gs.wait("MISSION_CURRENT", 10, lambda m: m.mission_state == 5)
        assert [c.seq for c in ap.probe.executed_commands()] == [first + 1] + [first + 2 * k + 2 for k in range(8)]
        assert not ap.probe.events("failsafe_gcs_link_lost")  # 30 % loss is not a lost link
    finally:
        gs.close()
        relay.close()
        ap.stop()
    assert ap.error is None
    # the relay really lost about 30 % each way (seeded draws; the uplink carries only ~100
    # datagrams, hence the wider band there)
    up, down = relay.up, relay.down
    assert up["dropped"] + up["forwarded"] > 50
    assert 0.15 < up["dropped"] / (up["dropped"] + up["forwarded"]) < 0.45
    assert 0.27 < down["dropped"] / (down["dropped"] + down["forwarded"]) < 0.33


@pytest.mark.timeout(120)
def test_duplicated_reordered_corrupted_datagrams_and_garbage_never_crash_it():
    ap = start("px4", speedup=20.0, mission=TransferSettings(request_timeout=0.1, max_retries=50))
    faults = FaultModel(drop=0.05, duplicate=0.2, corrupt=0.2, reorder=0.2)
    relay = FaultyRelay(ap.links[0].port, uplink=faults, downlink=faults, seed=3)
    gs = GroundStation(relay.client_url)
    rng = random.Random(7)
    junk = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        gs.wait_heartbeat(10)
        items = mission("px4", n_legs=6)
        assert gs.upload(items, timeout=60, item_timeout=0.1) == M.MAV_MISSION_ACCEPTED
        # corrupted items never get in: what is stored is exactly what was sent
        stored = ap.probe.mission_items()
        assert [(it.command, it.x_int(), it.y_int(), it.param1) for it in stored] == \
            [(i["command"], i["x"], i["y"], pytest.approx(i.get("param1", 0.0))) for i in items]
        # random bytes, truncated and oversized frames, MAVLink 1, valid frames with random fields
        target = ("127.0.0.1", ap.links[0].port)
        sender = M.MAVLink(None, srcSystem=200, srcComponent=1)
        v1 = M.MAVLink(None, srcSystem=201, srcComponent=1)
        frames = []
        for _ in range(300):
            frames.append(bytes(rng.getrandbits(8) for _ in range(rng.randrange(1, 300))))
        good = bytes(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(sender))
        for _ in range(100):
            frames.append(good[: rng.randrange(1, len(good))])  # truncated
            frames.append(good * rng.randrange(2, 40))  # several frames in one datagram
        frames.append(b"\xfd" * 60000)
        frames.append(bytes(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(v1, force_mavlink1=True)))
        weird = [math.nan, math.inf, -math.inf, 1e38, -1e38, 0.0, -1.0, 21196.0]
        for _ in range(400):
            p = [rng.choice(weird + [rng.uniform(-1e6, 1e6)]) for _ in range(7)]
            cmd = rng.choice([16, 20, 21, 22, 176, 178, 179, 192, 224, 300, 400, 510, 511, 512, 520, 193])
            frames.append(bytes(M.MAVLink_command_long_message(1, 1, cmd, 0, *p).pack(sender)))
            frames.append(bytes(M.MAVLink_command_int_message(
                1, 1, rng.randrange(0, 20), cmd, 0, 0, p[0], p[1], p[2], p[3],
                rng.randrange(-2**31, 2**31), rng.randrange(-2**31, 2**31), p[6]).pack(sender)))
            frames.append(bytes(M.MAVLink_set_position_target_local_ned_message(
                0, 1, 1, rng.choice([1, 7, 8, 9]), rng.randrange(0, 4096), *p[:6], *p[:3], p[0], p[1]).pack(sender)))
            frames.append(bytes(M.MAVLink_mission_item_int_message(
                1, 1, rng.randrange(0, 5), rng.randrange(0, 20), rng.choice([16, 17, 19, 21, 22, 93, 178, 31010, 5]),
                0, 1, *p[:4], rng.randrange(-2**31, 2**31), rng.randrange(-2**31, 2**31), p[6]).pack(sender)))
            frames.append(bytes(M.MAVLink_param_set_message(
                1, 1, rng.choice([b"MPC_XY_CRUISE", b"MPC_ACC_HOR", b"NAV_ACC_RAD", b"x" * 16]),
                p[0], rng.choice([6, 9])).pack(sender)))
        rng.shuffle(frames)
        for k, frame in enumerate(frames):
            junk.sendto(frame, target)
            if k % 50 == 49:
                time.sleep(0.005)  # bursts, not a flood the kernel would drop
        # and the valid client meanwhile flies its mission through the faulty relay
        assert gs.command(M.MAV_CMD_MISSION_START, 0, 0, timeout=10, retries=20) in (0, 2)
        time.sleep(1.0)
        assert ap.error is None and ap._thread.is_alive()
        gs.send(M.MAVLink_ping_message(99, 77, 0, 0))
        for _ in range(20):  # it still answers (through the faulty relay)
            try:
                gs.wait("PING", 0.3, lambda m: m.seq == 77)
                break
            except TimeoutError:
                gs.send(M.MAVLink_ping_message(99, 77, 0, 0))
        else:
            pytest.fail("the mock stopped answering")
        snap = ap.probe.snapshot()
        assert all(math.isfinite(x) for x in (snap.north, snap.east, snap.down, snap.vn, snap.energy_j))
        stats = ap.probe.link_stats()[0]
        assert stats["bad_data"] > 30 and stats["mavlink1"] >= 1
        assert not ap.probe.events("handler_error"), ap.probe.events("handler_error")[:3]
    finally:
        junk.close()
        gs.close()
        relay.close()
        ap.stop()
    assert ap.error is None
    assert relay.up["corrupted"] > 0 and relay.up["duplicated"] > 0 and relay.up["reordered"] > 0


@pytest.mark.timeout(60)
@pytest.mark.parametrize("flavor", ("px4", "ardupilot"))
def test_ground_link_loss_holds_then_returns(flavor):
    # the link timeout is judged in wall time: on a starved machine the test's heartbeat thread
    # and the vehicle's loop get the CPU later, so the timeout and the bounds scale with the load
    slow = load_factor()
    gcs_timeout = 1.0 * slow
    ap = start(flavor, speedup=10.0, gcs_timeout=gcs_timeout, failsafe_hold=3.0)
    gs = GroundStation(ap.links[0].client_url(), heartbeat_period=0.25)  # well inside gcs_timeout
    hold = (4 << 16) | (3 << 24) if flavor == "px4" else 5
    rtl = (4 << 16) | (5 << 24) if flavor == "px4" else 6
    try:
        gs.wait_heartbeat()
        items = ([home_item()] if flavor == "ardupilot" else []) + [waypoint(0, 0, 10), waypoint(300, 0, 10)]
        assert gs.upload(items) == 0 and gs.arm() == 0
        assert gs.set_mode(flavor, "AUTO_MISSION" if flavor == "px4" else "AUTO") == 0
        ap.probe.wait_until(lambda s: s.north > 20.0, 10)
        # control: with heartbeats flowing for longer than the timeout, nothing happens
        gs.drain(1.5 * gcs_timeout)
        assert not ap.probe.events("failsafe_gcs_link_lost")
        gs.pause_heartbeat()
        t_lost = time.monotonic()
        gs.wait("HEARTBEAT", 3 * slow, lambda m: m.get_srcComponent() == 1 and m.custom_mode == hold)
        held_after = time.monotonic() - t_lost
        # gcs_timeout is wall time, counted from the last heartbeat (up to 0.25 s before the pause)
        assert gcs_timeout - 0.3 < held_after < gcs_timeout + 1.5 * slow
        assert ap.probe.events("failsafe_gcs_link_lost")[0].detail["silent_for"] >= round(gcs_timeout, 3) - 1e-3  # never early
        gs.wait("HEARTBEAT", 3 * slow, lambda m: m.get_srcComponent() == 1 and m.custom_mode == rtl)
        texts = [m.text for _, m in gs.log if m.get_type() == "STATUSTEXT"]
        assert any("failsafe gcs link lost" in t for t in texts)
        lost, to_rtl = ap.probe.events("failsafe_gcs_link_lost")[0], ap.probe.events("failsafe_gcs_rtl")[0]
        assert to_rtl.sim_time - lost.sim_time == pytest.approx(3.0, abs=0.1)  # failsafe_hold, sim time
        snap = ap.probe.wait_until(lambda s: s.landed, 30)
        assert math.hypot(snap.north, snap.east) < 2.0  # home
        gs.resume_heartbeat()
        gs.drain(0.3)
        assert ap.probe.events("gcs_link_regained")
    finally:
        gs.close()
        ap.stop()
    assert ap.error is None


MAVSDK_STEP_TIMEOUT_S = 2.0


def lossy_px4(re_requests: int):
    """A PX4 mock behind a relay losing 30 % each way (seeded); the vehicle re-requests a
    missing mission item after 0.1 s, up to ``re_requests`` times."""
    ap = start("px4", speedup=15.0, mission=TransferSettings(request_timeout=0.1, max_retries=re_requests))
    relay = FaultyRelay(ap.links[0].port, uplink=FaultModel(drop=0.3), downlink=FaultModel(drop=0.3), seed=5)
    return ap, relay


async def mavsdk_mission(ap, relay, tries: int) -> bool:
    """MAVSDK uploads a 10-waypoint mission, arms, starts it and follows it to the end (True);
    each operation is retried ``tries`` times in all, as applications do, then what MAVSDK
    raised is raised."""
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.mission import MissionAsync
    from mavsdk.plugins.mission import MissionItem, MissionPlan

    from linksim.mavproto.local_frame import PX4_SITL_HOME, global_from_ned

    async def retried(op):
        for k in range(tries):
            try:
                return await op()
            except Exception:  # MissionError / ActionError after MAVSDK's own retries
                if k == tries - 1:
                    raise

    m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    # MAVSDK's 0.5 s per protocol step races a starved CPU (this process also runs the vehicle
    # and the relay); a lossy link needs patience per step, not more steps
    set_mavsdk_timeout(m, MAVSDK_STEP_TIMEOUT_S)
    try:
        await m.add_any_connection(relay.mavsdk_url)
        system = await m.first_autopilot(15.0)
        assert system is not None
        mission, action = MissionAsync(system), ActionAsync(system)
        items = []
        for k in range(10):
            lat, lon = global_from_ned(10.0 * k, 0.0, PX4_SITL_HOME)
            items.append(MissionItem(latitude_deg=lat, longitude_deg=lon, relative_altitude_m=10.0,
                                     speed_m_s=8.0, is_fly_through=True))
        await retried(lambda: mission.upload_mission(MissionPlan(items)))
        await retried(action.arm)
        await retried(mission.start_mission)
        # the flight is simulated: wait on the vehicle's clock (60 s is 3x the mission)
        sim_end = ap.probe.snapshot().sim_time + 60.0
        while ap.probe.snapshot().sim_time < sim_end:
            if await mission.is_mission_finished():
                return True
            await asyncio.sleep(0.1)
        return False
    finally:
        m.destroy()


@pytest.mark.timeout(120)
def test_mavsdk_through_thirty_percent_loss_uploads_and_finishes():
    """The real client too: MAVSDK's own retries plus the vehicle's re-requests get a mission
    through 30 % loss each way (a client retrying a whole operation, as applications do)."""
    ap, relay = lossy_px4(re_requests=50)
    try:
        assert asyncio.run(mavsdk_mission(ap, relay, tries=5))
        assert len(ap.probe.mission_items()) == 20  # MAVSDK sends a waypoint and a DO_CHANGE_SPEED per item
    finally:
        relay.close()
        ap.stop()
    assert ap.error is None and ap.probe.snapshot().mission_state == 5
    assert relay.down["dropped"] > 0.25 * (relay.down["dropped"] + relay.down["forwarded"])


@pytest.mark.timeout(120)
def test_mavsdk_upload_through_loss_fails_without_the_vehicles_re_requests():
    """Negative control: MAVSDK never resends an item by itself, so with the vehicle's
    re-requests disabled the same lossy upload fails, and nothing is stored."""
    from mavsdk.plugins.mission import MissionError

    ap, relay = lossy_px4(re_requests=0)
    try:
        with pytest.raises(MissionError, match="upload_mission"):
            asyncio.run(mavsdk_mission(ap, relay, tries=2))
        assert ap.probe.mission_items() == [] and ap.mission.uploads_cancelled >= 1
    finally:
        relay.close()
        ap.stop()
    assert ap.error is None


@pytest.mark.timeout(60)
def test_pymavlink_upload_through_loss_fails_without_the_vehicles_re_requests():
    """Negative control of the 30 %-loss test: the vehicle cancels at the first missing item
    when it may not re-request, so the same lossy upload is not accepted and nothing is stored."""
    ap = start("px4", mission=TransferSettings(request_timeout=0.1, max_retries=0))
    relay = FaultyRelay(ap.links[0].port, uplink=FaultModel(drop=0.3), downlink=FaultModel(drop=0.3), seed=11)
    gs = GroundStation(relay.client_url)
    try:
        gs.wait_heartbeat(10)
        try:
            result = gs.upload(mission("px4"), timeout=5, item_timeout=0.1)
        except TimeoutError:
            result = None  # the vehicle's MISSION_ACK(CANCELLED) was lost as well
        assert result in (M.MAV_MISSION_OPERATION_CANCELLED, None)
        assert ap.probe.mission_items() == [] and ap.mission.uploads_cancelled >= 1
    finally:
        gs.close()
        relay.close()
        ap.stop()
    assert ap.error is None
