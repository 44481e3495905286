"""A real third-party client: MAVSDK 4.x (PyPI ``mavsdk``, its new ctypes API) connects to the
mock, uploads and downloads a mission, arms, starts it, follows the progress to finished and
reads position telemetry. PX4 flavour with the Mission plugin against the subprocess mock;
ArduPilot flavour with MissionRaw (home at seq 0, as real ArduPilot needs) in-process."""

import asyncio
import math

import pytest

from linksim.mock_autopilot.autopilot import MockAutopilot
from linksim.mock_autopilot.launch import launch_autopilot
from linksim.mock_autopilot.settings import AutopilotSettings
from linksim.mavproto.local_frame import PX4_SITL_HOME, deg_e7, global_from_ned, ned_from_global
from tests.mavlink_fixtures import set_mavsdk_timeout

mavsdk = pytest.importorskip("mavsdk")
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.mission import MissionAsync  # noqa: E402
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync  # noqa: E402
from mavsdk.plugins.mission import MissionItem, MissionPlan  # noqa: E402
from mavsdk.plugins.mission_raw import MissionItem as RawItem  # noqa: E402

LEGS = [(0.0, 40.0), (40.0, 40.0), (40.0, 0.0)]  # north, east (m)
ALT = 10.0


async def _first_autopilot(url):
    m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    set_mavsdk_timeout(m, 2.0)  # per protocol step (default 0.5 s): room for a starved CPU
    await m.add_any_connection(url)
    system = await m.first_autopilot(10.0)
    assert system is not None, "MAVSDK did not discover the mock autopilot"
    return m, system


async def _progress_until_finished(progress_stream, timeout):
    seen = []

    async def follow():
        async for p in progress_stream:
            seen.append((p.current, p.total))
            if p.total and p.current == p.total:
                return

    await asyncio.wait_for(follow(), timeout)
    return seen


@pytest.mark.timeout(90)
def test_mavsdk_px4_mission_plugin_against_the_subprocess_mock():
    async def session(url):
        m, system = await _first_autopilot(url)
        try:
            mission, action, tel = MissionAsync(system), ActionAsync(system), TelemetryAsync(system)
            items = []
            for north, east in LEGS:
                lat, lon = global_from_ned(north, east, PX4_SITL_HOME)
                items.append(MissionItem(latitude_deg=lat, longitude_deg=lon, relative_altitude_m=ALT,
                                         speed_m_s=8.0, is_fly_through=True))
            await mission.upload_mission(MissionPlan(items))
            back = (await mission.download_mission()).mission_items
            assert len(back) == len(items)
            for a, b in zip(items, back):
                assert abs(deg_e7(a.latitude_deg) - deg_e7(b.latitude_deg)) <= 1
                assert abs(deg_e7(a.longitude_deg) - deg_e7(b.longitude_deg)) <= 1
                assert b.relative_altitude_m == pytest.approx(ALT) and b.speed_m_s == pytest.approx(8.0)
            await action.arm()
            assert await tel.armed()
            await mission.start_mission()
            seen = await _progress_until_finished(mission.subscribe_mission_progress(), 40)
            assert seen[-1] == (3, 3) and [c for c, _ in seen] == sorted(c for c, _ in seen)
            assert await mission.is_mission_finished()
            pos = await tel.position()
            north, east = ned_from_global(pos.latitude_deg, pos.longitude_deg, PX4_SITL_HOME)
            assert math.hypot(north - LEGS[-1][0], east - LEGS[-1][1]) < 4.0
            assert pos.relative_altitude_m == pytest.approx(ALT, abs=0.5)
            assert (await tel.flight_mode()).name == "MISSION"
            await action.land()
        finally:
            m.destroy()

    with launch_autopilot(["udpin:127.0.0.1:0"], flavor="px4", speedup=15.0,
                          extra_args=["--takeoff-alt", "10"]) as proc:
        asyncio.run(session(proc.client_url(0, "mavsdk")))
        assert proc.poll() is None  # still running after the session
    assert proc.process.returncode == 0
    assert proc.stopped is not None and proc.stopped["signal"] == "SIGTERM"


@pytest.mark.timeout(90)
def test_mavsdk_ardupilot_mission_raw_with_home_at_seq0():
    lat0, lon0 = PX4_SITL_HOME.lat, PX4_SITL_HOME.lon
    raw = [RawItem(0, 0, 16, 1, 1, 0, 0, 0, 0, deg_e7(lat0), deg_e7(lon0), PX4_SITL_HOME.alt, 0),
           RawItem(1, 3, 22, 0, 1, 0, 0, 0, 0, 0, 0, ALT, 0)]
    for north, east in LEGS:
        lat, lon = global_from_ned(north, east, PX4_SITL_HOME)
        raw.append(RawItem(len(raw), 3, 16, 0, 1, 0, 2.0, 0, 0, deg_e7(lat), deg_e7(lon), ALT, 0))

    async def session(url, ap):
        m, system = await _first_autopilot(url)
        try:
            mission, action, tel = MissionRawAsync(system), ActionAsync(system), TelemetryAsync(system)
            await mission.upload_mission(raw)
            back = await mission.download_mission()
            assert [(b.seq, b.frame, b.command, b.x, b.y) for b in back[1:]] == \
                [(a.seq, a.frame, a.command, a.x, a.y) for a in raw[1:]]
            assert (back[0].frame, back[0].x, back[0].y) == (0, deg_e7(lat0), deg_e7(lon0))  # home
            await action.arm()
            await mission.start_mission()
            seen = await _progress_until_finished(mission.subscribe_mission_progress(), 40)
            assert seen[-1] == (5, 5)
            assert await mission.is_mission_finished()
            pos = await tel.position()
            north, east = ned_from_global(pos.latitude_deg, pos.longitude_deg, PX4_SITL_HOME)
            assert math.hypot(north - LEGS[-1][0], east - LEGS[-1][1]) < 3.0
            await action.return_to_launch()
            await asyncio.to_thread(ap.probe.wait_until, lambda s: s.landed and not s.armed, 30)
        finally:
            m.destroy()

    with MockAutopilot(AutopilotSettings(flavor="ardupilot", urls=("udpin:127.0.0.1:0",), speedup=15.0,
                                         takeoff_alt=ALT)) as ap:
        asyncio.run(session(ap.links[0].client_url("mavsdk"), ap))
        snap = ap.probe.snapshot()
        assert math.hypot(snap.north, snap.east) < 2.0  # RTL brought it home
        assert [e.detail["mode"] for e in ap.probe.events("mode")][:2] == ["AUTO", "RTL"]
    assert ap.error is None


@pytest.mark.timeout(90)
def test_mavsdk_geofence_plugin_round_trip_on_px4():
    """MAVSDK's Geofence plugin uploads an inclusion polygon and an exclusion circle, downloads
    them unchanged and clears them; MissionRaw's rally upload is accepted (PX4 safe points)."""
    from mavsdk.asyncio.plugins.geofence import GeofenceAsync
    from mavsdk.plugins.geofence import Circle, FenceType, GeofenceData, Point, Polygon

    square = [global_from_ned(n, e, PX4_SITL_HOME) for n, e in ((50, -50), (50, 50), (-50, 50), (-50, -50))]
    centre = global_from_ned(10.0, 20.0, PX4_SITL_HOME)

    async def session(url):
        m, system = await _first_autopilot(url)
        try:
            fence = GeofenceAsync(system)
            data = GeofenceData(
                polygons=[Polygon([Point(lat, lon) for lat, lon in square], FenceType.INCLUSION)],
                circles=[Circle(Point(*centre), 8.0, FenceType.EXCLUSION)])
            await fence.upload_geofence(data)
            back = await fence.download_geofence()
            assert len(back.polygons) == 1 and len(back.circles) == 1
            assert back.polygons[0].fence_type == FenceType.INCLUSION
            assert [(deg_e7(p.latitude_deg), deg_e7(p.longitude_deg)) for p in back.polygons[0].points] == \
                [(deg_e7(lat), deg_e7(lon)) for lat, lon in square]
            circle = back.circles[0]
            assert circle.fence_type == FenceType.EXCLUSION and circle.radius == pytest.approx(8.0)
            assert (deg_e7(circle.point.latitude_deg), deg_e7(circle.point.longitude_deg)) == \
                (deg_e7(centre[0]), deg_e7(centre[1]))
            rally = RawItem(0, 3, 5100, 0, 1, 0, 0, 0, 0, deg_e7(centre[0]), deg_e7(centre[1]), 20.0, 2)
            await MissionRawAsync(system).upload_rally_points([rally])
            await fence.clear_geofence()
            cleared = await fence.download_geofence()
            assert not cleared.polygons and not cleared.circles
        finally:
            m.destroy()

    with launch_autopilot(["udpin:127.0.0.1:0"], flavor="px4", speedup=5.0) as proc:
        asyncio.run(session(proc.client_url(0, "mavsdk")))
        assert proc.poll() is None
