"""The mock's offboard input: SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT setpoints and the
stream's timeout.

A setpoint is accepted when it carries at least one usable, finite, in-range position or
velocity field in a supported frame; refusals are logged as ``setpoint_refused`` events. PX4
keeps the latest setpoint in any mode (a live stream is what allows the switch to OFFBOARD);
ArduCopter only takes setpoints in GUIDED. A stream silent for ``offboard_timeout`` s of wall
time is a failsafe: PX4 leaves OFFBOARD for HOLD, ArduCopter stays in GUIDED and holds position
(the navigator's ``guided_timeout``).
"""

from __future__ import annotations

import math
import time

from linksim.mavproto.dialect import mavlink as M
from linksim.mavproto.local_frame import from_degE7, ned_from_global
from linksim.mavproto.modes import Behaviour, Flavor
from linksim.mock_autopilot.routing import Route
from linksim.mock_autopilot.vehicle import Setpoint

MAX_SETPOINT_DISTANCE = 1e6  # m from the origin: farther setpoints are refused as nonsense
MAX_SETPOINT_SPEED = 1e3  # m/s
LOCAL_SETPOINT_FRAMES = (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_OFFSET_NED)
GLOBAL_SETPOINT_FRAMES = (M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                          M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT, M.MAV_FRAME_GLOBAL,
                          M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_TERRAIN_ALT)


class _Refused(Exception):
    """A setpoint message the mock will not follow (the message says why)."""

    def __init__(self, reason: str, **detail):
        super().__init__(reason)
        self.detail = detail


def _local_position(msg, v, use_xy: bool, use_z: bool):
    frame = int(msg.coordinate_frame)
    if frame not in LOCAL_SETPOINT_FRAMES:
        raise _Refused(f"frame {frame} not supported")
    offset = frame == M.MAV_FRAME_LOCAL_OFFSET_NED
    north = east = down = None
    if use_xy:
        north, east = msg.x + (v.north if offset else 0.0), msg.y + (v.east if offset else 0.0)
    if use_z:
        down = msg.z + (v.down if offset else 0.0)
    return north, east, down


def _global_position(msg, origin, use_xy: bool, use_z: bool):
    frame = int(msg.coordinate_frame)
    if frame not in GLOBAL_SETPOINT_FRAMES:
        raise _Refused(f"frame {frame} not supported")
    north = east = down = None
    if use_xy:
        lat, lon = float(from_degE7(msg.lat_int)), float(from_degE7(msg.lon_int))
        if abs(lat) > 90.0 or abs(lon) > 180.0:
            raise _Refused("latitude/longitude out of range")
        north, east = ned_from_global(lat, lon, origin)
    if use_z:
        amsl = frame in (M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL)
        down = -(msg.alt - origin.alt) if amsl else -msg.alt
    return north, east, down


def setpoint_from_message(msg, vehicle, origin) -> Setpoint:
    """The setpoint a SET_POSITION_TARGET_* message asks for; raises :class:`_Refused` if it is
    unusable."""
    mask = int(msg.type_mask)
    use_pos_xy, use_pos_z = not (mask & 0b011), not (mask & 0b100)
    use_vel_xy, use_vel_z = not (mask & 0b011000), not (mask & 0b100000)
    if msg.get_msgId() == M.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED:
        north, east, down = _local_position(msg, vehicle, use_pos_xy, use_pos_z)
    else:
        north, east, down = _global_position(msg, origin, use_pos_xy, use_pos_z)
    vn, ve = (msg.vx, msg.vy) if use_vel_xy else (None, None)
    vd = msg.vz if use_vel_z else None
    positions = [x for x in (north, east, down) if x is not None]
    velocities = [x for x in (vn, ve, vd) if x is not None]
    if not positions + velocities or not all(math.isfinite(x) for x in positions + velocities) \
            or any(abs(x) > MAX_SETPOINT_DISTANCE for x in positions) \
            or any(abs(x) > MAX_SETPOINT_SPEED for x in velocities):
        raise _Refused("no usable, non-finite or out-of-range fields", type_mask=mask)
    return Setpoint("track", north, east, down, vn, ve, vd)


class OffboardInput:
    """The latest streamed setpoint, when it came (wall clock), and the stream's timeout."""

    def __init__(self, flavor: Flavor, vehicle, nav, origin, params, record):
        self.flavor, self.vehicle, self.nav, self.origin = flavor, vehicle, nav, origin
        self.params, self.record = params, record  # params: FailsafeParameters (offboard_timeout)
        self.setpoint: Setpoint | None = None
        self.setpoint_wall: float | None = None

    def routes(self) -> dict[int, Route]:
        """The setpoint messages (taken whatever their target component, as PX4 does)."""
        return {msg_id: Route(self.handle, to_component=False) for msg_id in (
            M.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED, M.MAVLINK_MSG_ID_SET_POSITION_TARGET_GLOBAL_INT)}

    def handle(self, msg, link, now: float) -> None:
        """A SET_POSITION_TARGET_* message at wall time ``now``."""
        try:
            sp = setpoint_from_message(msg, self.vehicle, self.origin)
        except _Refused as why:
            self.record("setpoint_refused", reason=str(why), **why.detail)
            return
        guided = self.nav.mode.behaviour is Behaviour.GUIDED
        if self.flavor is Flavor.ARDUPILOT and not guided:
            return  # ArduCopter only takes setpoints in GUIDED
        self.setpoint, self.setpoint_wall = sp, now
        if guided:
            self.nav.set_guided(sp)

    def stream_alive(self) -> bool:
        return self.setpoint_wall is not None and \
            time.monotonic() - self.setpoint_wall <= self.params.offboard_timeout

    def mode_commanded(self, behaviour: Behaviour) -> None:
        """After a commanded mode change: PX4 applies the stream that allowed OFFBOARD at once."""
        if behaviour is Behaviour.GUIDED and self.stream_alive():
            self.nav.set_guided(self.setpoint)

    def check_timeout(self, now: float) -> None:
        """Wall-clock check: the setpoint stream of a guided vehicle went silent."""
        if (self.nav.mode.behaviour is Behaviour.GUIDED and self.setpoint_wall is not None
                and now - self.setpoint_wall > self.params.offboard_timeout):
            self.setpoint_wall = None
            self.record("failsafe_offboard_timeout", timeout=self.params.offboard_timeout)
            self.nav.guided_timeout()
