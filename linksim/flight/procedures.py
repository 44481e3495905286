"""Flying a plan: what the two procedures (:mod:`~linksim.flight.mission_procedure`, timed
mission; :mod:`~linksim.flight.offboard_procedure`, offboard setpoints) over a
:class:`~linksim.flight.bridge.MavlinkBridge` share, and what they hand to the verification.

Both procedures: :func:`prepare` — wait for the autopilot, set the telemetry rates, read
HOME_POSITION (the plan's q_I must be the vehicle's home, within ``tolerances.endpoint_m``),
upload the timed mission of :mod:`linksim.flight.mission_builder` and verify it by download,
item by item (a mission that differs is not flown) — then arm, fly, land, wait for the disarm.

**Operating-area fence** (``settings.geofence``, default on): after the mission, the inclusion
polygon of :func:`linksim.flight.operating_area.flight_operating_area` is uploaded with
``mission_type`` FENCE and verified by download; on ArduPilot the bridge sets ``FENCE_TYPE`` 4 (the uploaded zones only:
the default 300 m circle around home would cut plans that reach farther) and ``FENCE_ENABLE``
1, leaving ``FENCE_ACTION`` as the vehicle has it; PX4 checks an uploaded fence by itself
(``GF_ACTION``). When the vehicle reports a breach (FENCE_STATUS) the bridge stops flying
the plan and lets the vehicle's own action happen; a vehicle still holding (or in
OFFBOARD/GUIDED, or its mission) ``BREACH_GRACE_S`` of its time later is told to land.

The vehicle's position record for the Kalman filter is GPS_RAW_INT (the raw, noisy fixes: a
ground station's independent view, not the autopilot's own estimate), deduplicated by fix time,
or GLOBAL_POSITION_INT when ``position_source`` says so.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from linksim.flight.bridge import MavlinkBridge
from linksim.flight.bridge.connection import BridgeError
from linksim.flight.mission_builder import MissionLayout, compare_missions, flight_mission
from linksim.flight.operating_area import OperatingArea, flight_operating_area
from linksim.mavproto.dialect import mavlink
from linksim.mavproto.fence import MISSION_TYPE_FENCE, fence_items
from linksim.mavproto.modes import Behaviour

#: Vehicle seconds after a fence breach before :class:`BreachResponse` steps in.
BREACH_GRACE_S = 3.0


def prepare(bridge: MavlinkBridge, profile, frame, settings, q_I) -> tuple:
    """Connect, set rates, read home, build + upload + verify the mission.

    Returns (layout, upload_s, download_s, differences, home).
    """
    bridge.connect(settings.connect_timeout_s)
    rates = {mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: settings.telemetry_hz,
             mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: settings.telemetry_hz,
             mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: 5.0,
             mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0,
             mavlink.MAVLINK_MSG_ID_MISSION_CURRENT: 5.0}
    for msg_id, hz in rates.items():
        bridge.set_message_interval(msg_id, hz)
    # streams the flight does not read only cost the bridge time (K times more at speed-up K)
    for msg_id in (mavlink.MAVLINK_MSG_ID_ATTITUDE, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED):
        bridge.disable_stream(msg_id)
    home = bridge.request_home(settings.command_timeout_s)
    home_xy = frame.to_plan(home[0], home[1], 0.0)[:2]
    dist = float(np.linalg.norm(home_xy - np.asarray(q_I, dtype=float)))
    if dist > settings.tolerances.endpoint_m:
        raise BridgeError(f"the vehicle's home is {dist:.1f} m from the plan's q_I: pass --origin so "
                          f"that q_I lies at the vehicle's home")
    layout = flight_mission(profile, frame, settings, home_item=bridge.flavor == "ardupilot")
    upload_s = bridge.upload_mission(layout.items)
    received, download_s = bridge.download_mission()
    differences = compare_missions(layout.items, received, skip_seq=(0,) if layout.home_item else ())
    return layout, upload_s, download_s, differences, home


@dataclass
class FenceUpload:
    """The operating-area fence as uploaded: the area, its items, how long the upload took, how
    the downloaded fence differs (empty: verified) and the parameters the bridge set."""

    area: OperatingArea
    items: list
    upload_s: float
    differences: list
    params: dict


def prepare_fence(bridge: MavlinkBridge, profile, frame, settings) -> FenceUpload | None:
    """Upload, verify and (ArduPilot) enable the operating-area fence; None when disabled."""
    if not settings.geofence:
        return None
    area = flight_operating_area(profile, frame, settings)
    items = fence_items(area.geofence)
    upload_s = bridge.upload_mission(items, mission_type=MISSION_TYPE_FENCE)
    received, _ = bridge.download_mission(mission_type=MISSION_TYPE_FENCE)
    differences = compare_missions(items, received)
    params = {}
    if bridge.flavor == "ardupilot" and not differences:
        params = {"FENCE_TYPE": bridge.set_param("FENCE_TYPE", 4), "FENCE_ENABLE": bridge.set_param("FENCE_ENABLE", 1)}
    return FenceUpload(area, items, upload_s, differences, params)


@dataclass(frozen=True)
class FlownSchedule:
    """What a procedure reports of the schedule it flew: its start t0 on the vehicle clock (None
    in mission mode: found on the estimated track near ``t0_hint``) and where t0 comes from, the
    phase and slot commands with when they took effect, and (offboard) the vehicle's answers."""

    t0: float | None
    t0_hint: float | None
    t0_source: str
    commands: list
    acks: dict = field(default_factory=dict)  # {command: {MAV_RESULT name: count}}


@dataclass
class FlightRecord:
    """What one flight produced, before estimation and verification."""

    flavor: str
    system_id: int
    home: tuple[float, float, float]  # lat deg, lon deg, alt m AMSL
    layout: MissionLayout
    upload_s: float
    download_s: float
    differences: list
    schedule: FlownSchedule
    sim_start: float = 0.0
    sim_end: float = 0.0
    fence: "FenceUpload | None" = None  # the operating-area fence as uploaded


class BreachResponse:
    """Called in the bridge's waiting loops: once the vehicle has reported a fence breach and
    had ``BREACH_GRACE_S`` to act, a vehicle that is not returning or landing is told to land."""

    def __init__(self, bridge: MavlinkBridge, check=None):
        self.bridge, self.check = bridge, check
        self.landing_commanded = False

    @property
    def breached(self) -> bool:
        return bool(self.bridge.telemetry.fence_breaches)

    def __call__(self) -> None:
        if self.check is not None:
            self.check()
        bridge = self.bridge
        if self.landing_commanded or not self.breached or not bridge.armed:
            return
        if bridge.now() - bridge.telemetry.fence_breaches[0][0] < BREACH_GRACE_S:
            return
        if bridge.behaviour not in (Behaviour.RTL, Behaviour.LAND) \
                and bridge.landed != mavlink.MAV_LANDED_STATE_ON_GROUND:
            self.landing_commanded = True
            bridge.set_mode("land")


def pump_until(bridge: MavlinkBridge, done, deadlines: tuple[float, float], check,
               failure: str) -> None:
    """Pump the link (calling ``check`` after each pass) until ``done()``; BridgeError ``failure``
    past either of ``deadlines`` (vehicle time, wall time)."""
    sim_deadline, wall_deadline = deadlines
    while True:
        bridge.pump(wait_s=0.005)
        if check is not None:
            check()
        if done():
            return
        if bridge.now() > sim_deadline or time.monotonic() > wall_deadline:
            raise BridgeError(failure)


def wait_landed_and_disarmed(bridge: MavlinkBridge, settings, deadlines: tuple[float, float], what: str,
                             check=None) -> None:
    """Pump the link until the vehicle is on the ground and disarmed; BridgeError naming ``what``
    past either deadline (vehicle time, wall time)."""
    on_ground = mavlink.MAV_LANDED_STATE_ON_GROUND
    pump_until(bridge, lambda: not bridge.armed and bridge.landed == on_ground, deadlines, check,
               f"{what} did not end with the vehicle landed and disarmed within "
               f"{settings.flight_timeout_s:g} s of flight")


def flight_deadlines(bridge: MavlinkBridge, settings) -> tuple[float, float]:
    """(vehicle-time, wall-time) deadlines of a flight starting now: ``flight_timeout_s`` of
    vehicle time, and that at the vehicle's clock rate plus 30 s of wall time."""
    rate = max(bridge.clock_rate, 1e-3)
    return bridge.now() + settings.flight_timeout_s, time.monotonic() + settings.flight_timeout_s / rate + 30.0
