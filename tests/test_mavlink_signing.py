"""MAVLink 2 signing: with a key, a forged unsigned disarm, a wrongly signed one and a replayed
signed command are rejected and counted, while a signed client flies normally and an explicitly
unsigned link keeps clients without signing (MAVSDK) usable. Negative control: without a key
the same forged disarm works."""

import asyncio
import os

import pytest

from foundation.keys import MAVLINK_SIGNING, KeyFileError, read_key_file, write_key
from linksim.mavproto.dialect import mavlink
from linksim.mock_autopilot.autopilot import MockAutopilot
from linksim.mock_autopilot.settings import AutopilotSettings
from tests.mavlink_fixtures import GroundStation, waypoint

M = mavlink
KEY = bytes(range(1, 33))
FORCE = 21196


def start(key=KEY, **kw):
    return MockAutopilot(AutopilotSettings(urls=("udpin:127.0.0.1:0",), unsigned_urls=("udpin:127.0.0.1:0",),
                                           speedup=20.0, takeoff_alt=10.0, signing_key=key, **kw)).start()


def no_ack(gs, command, timeout=0.6):
    try:
        gs.wait("COMMAND_ACK", timeout, lambda m: m.command == command)
    except TimeoutError:
        return True
    return False


def test_forged_wrong_key_and_replayed_commands_are_rejected_while_signed_client_flies():
    ap = start()
    signed_url = ap.links[0].client_url()
    gs = GroundStation(signed_url, signing_key=KEY, link_id=3)
    forger = GroundStation(signed_url, system=254, heartbeat=False)  # no key at all
    wrong = GroundStation(signed_url, system=253, signing_key=bytes(32), link_id=4, heartbeat=False)
    try:
        hb = gs.wait_heartbeat()
        assert hb.get_signed()  # the vehicle signs what it sends on this link (and it verifies)
        assert gs.upload([waypoint(0, 0, 10), waypoint(40, 0, 10), waypoint(40, 40, 10)]) == 0
        assert gs.arm() == M.MAV_RESULT_ACCEPTED
        assert gs.set_mode("px4", "AUTO_MISSION") == M.MAV_RESULT_ACCEPTED
        ap.probe.wait_until(lambda s: not s.landed, 5)

        # 1. forged unsigned force-disarm: dropped, no ACK, counted
        before = ap.probe.signing_counters(1)
        forger.send(M.MAVLink_command_long_message(1, 1, 400, 0, 0, FORCE, 0, 0, 0, 0, 0))
        assert no_ack(forger, 400)
        assert ap.probe.snapshot().armed
        after = ap.probe.signing_counters(1)
        assert after.rejected_unsigned == before.rejected_unsigned + 1

        # 2. the same disarm signed with a wrong key
        wrong.send(M.MAVLink_command_long_message(1, 1, 400, 0, 0, FORCE, 0, 0, 0, 0, 0))
        assert no_ack(wrong, 400)
        assert ap.probe.snapshot().armed
        assert ap.probe.signing_counters(1).rejected_bad_signature == before.rejected_bad_signature + 1

        # 3. replay: a signed speed change is accepted once; the same frame again is not
        frame = gs.send_and_capture(
            M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_CHANGE_SPEED, 0, 1, 3.0, -1, 0, 0, 0, 0))
        assert gs.wait("COMMAND_ACK", 2, lambda m: m.command == M.MAV_CMD_DO_CHANGE_SPEED).result == 0
        assert ap.nav.params.cruise_speed == 3.0
        assert gs.command(M.MAV_CMD_DO_CHANGE_SPEED, 1, 12.0, -1) == 0
        forger.write_raw(frame)  # an attacker who recorded it replays it from elsewhere
        gs.write_raw(frame)  # and through the original socket
        assert no_ack(gs, M.MAV_CMD_DO_CHANGE_SPEED)
        assert ap.nav.params.cruise_speed == 12.0
        counters = ap.probe.signing_counters(1)
        assert counters.rejected_replayed == before.rejected_replayed + 2

        # the signed client keeps flying normally: the mission completes
        done = ap.probe.wait_until(lambda s: s.mission_state == 5, 20)
        assert abs(done.north - 40) < 3 and abs(done.east - 40) < 3
        assert ap.probe.events("rejected_unsigned") and ap.probe.events("rejected_bad_signature") and ap.probe.events("rejected_replayed")
        # the counters are visible over MAVLink too (SYS_STATUS errors_count1..3)
        st = gs.wait("SYS_STATUS", 3)
        assert (st.errors_count1, st.errors_count2, st.errors_count3) == (
            counters.rejected_unsigned, counters.rejected_bad_signature, counters.rejected_replayed)
        assert counters.accepted_signed > 5  # the signed client's own traffic got through
        # a signed disarm in the air is accepted when forced: the rejections were about signing
        assert gs.command(400, 0, FORCE) == M.MAV_RESULT_ACCEPTED
        assert not ap.probe.snapshot().armed
    finally:
        for c in (gs, forger, wrong):
            c.close()
        ap.stop()
    assert ap.error is None


def test_without_a_key_the_forged_disarm_works():
    """Negative control: the same unsigned force-disarm disarms a vehicle that does not sign."""
    ap = MockAutopilot(AutopilotSettings(urls=("udpin:127.0.0.1:0",), speedup=20.0, takeoff_alt=10.0)).start()
    gs = GroundStation(ap.links[0].client_url())
    forger = GroundStation(ap.links[0].client_url(), system=254, heartbeat=False)
    try:
        gs.wait_heartbeat()
        assert gs.arm() == 0
        forger.send(M.MAVLink_command_long_message(1, 1, 400, 0, 0, FORCE, 0, 0, 0, 0, 0))
        assert forger.wait("COMMAND_ACK", 2, lambda m: m.command == 400).result == 0
        assert not ap.probe.snapshot().armed
        assert ap.probe.signing_counters().rejected == 0
    finally:
        gs.close()
        forger.close()
        ap.stop()


@pytest.mark.timeout(60)
def test_unsigned_link_keeps_mavsdk_usable():
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

    ap = start()
    unsigned = ap.links[1]
    assert ap.links[0].signing_required and not unsigned.signing_required

    async def session():
        m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        try:
            await m.add_any_connection(unsigned.client_url("mavsdk"))
            system = await m.first_autopilot(10.0)
            assert system is not None
            action, tel = ActionAsync(system), TelemetryAsync(system)
            await action.arm()
            for _ in range(30):  # armed state arrives with the next HEARTBEAT
                if await tel.armed():
                    break
                await asyncio.sleep(0.1)
            assert await tel.armed()
            await action.disarm()
        finally:
            m.destroy()

    try:
        asyncio.run(session())
        assert ap.probe.signing_counters(2).accepted_unsigned > 0 and ap.probe.signing_counters(2).rejected == 0
        assert [e.kind for e in ap.probe.events() if e.kind in ("armed", "disarmed")] == ["armed", "disarmed"]
        # the same unsigned client on the signed link is ignored
        plain = GroundStation(ap.links[0].client_url(), system=250)
        try:
            with pytest.raises(TimeoutError):
                plain.command(400, 1, timeout=1.0, retries=1)
        finally:
            plain.close()
        assert ap.probe.signing_counters(1).rejected_unsigned > 0
    finally:
        ap.stop()


def test_key_files(tmp_path):
    hex_file = write_key(tmp_path / "k.hex", KEY)
    assert read_key_file(hex_file, MAVLINK_SIGNING) == KEY and (os.stat(hex_file).st_mode & 0o777) == 0o600
    raw = tmp_path / "k.bin"
    raw.write_bytes(KEY)
    assert read_key_file(raw, MAVLINK_SIGNING) == KEY
    bad = tmp_path / "bad"
    bad.write_text("abc\n")
    with pytest.raises(KeyFileError, match="32 raw bytes or 64 hex digits"):
        read_key_file(bad, MAVLINK_SIGNING)
    with pytest.raises(KeyFileError, match="no such signing key file"):
        read_key_file(tmp_path / "missing", MAVLINK_SIGNING)
    with pytest.raises(ValueError, match="signing_key"):
        AutopilotSettings(signing_key=b"short")
