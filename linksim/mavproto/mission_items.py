"""Mission items as MAVLink carries them, and the frame and command sets both sides agree on.

One :class:`MissionItem` serves the ground station (which builds, uploads and downloads them,
:mod:`linksim.flight`) and the mock autopilot (which receives, validates, stores and flies
them, :mod:`linksim.mock_autopilot.mission_server`). ``x, y`` keep the form they travelled in: integers
(degE7 for global frames, metres x 1e4 for local ones) when ``int_form``, else the floats of the
older ``MISSION_ITEM`` (degrees or metres).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from linksim.mavproto.dialect import mavlink

# Frames
GLOBAL_FRAMES_AMSL = (mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_INT)
GLOBAL_FRAMES_RELATIVE = (mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                          # Terrain-relative frames: the mock's terrain is flat at home altitude.
                          mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT, mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT)
GLOBAL_FRAMES = GLOBAL_FRAMES_AMSL + GLOBAL_FRAMES_RELATIVE
LOCAL_FRAMES = (mavlink.MAV_FRAME_LOCAL_NED,)
POSITION_FRAMES = GLOBAL_FRAMES + LOCAL_FRAMES

# Commands
NAV_WAYPOINT = mavlink.MAV_CMD_NAV_WAYPOINT
NAV_LOITER_UNLIM = mavlink.MAV_CMD_NAV_LOITER_UNLIM
NAV_LOITER_TIME = mavlink.MAV_CMD_NAV_LOITER_TIME
NAV_RETURN_TO_LAUNCH = mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH
NAV_LAND = mavlink.MAV_CMD_NAV_LAND
NAV_TAKEOFF = mavlink.MAV_CMD_NAV_TAKEOFF
NAV_DELAY = mavlink.MAV_CMD_NAV_DELAY
DO_CHANGE_SPEED = mavlink.MAV_CMD_DO_CHANGE_SPEED
USER_COMMANDS = tuple(range(mavlink.MAV_CMD_USER_1, mavlink.MAV_CMD_USER_5 + 1))

#: Navigation commands: the vehicle flies (or waits) until they complete.
NAV_COMMANDS = (NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH, NAV_LAND,
                NAV_TAKEOFF, NAV_DELAY)
#: Commands that need a position frame (their x/y/z are a place to go to).
POSITIONED_COMMANDS = (NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TIME)
#: Immediate commands: executed (and recorded) the moment the mission reaches them.
DO_COMMANDS = (DO_CHANGE_SPEED,) + USER_COMMANDS

@dataclass(frozen=True)
class MissionItem:
    """One mission item (``seq`` is its index in the mission). ``x, y`` keep the form they
    arrived in: integers (degE7 for global frames, metres x 1e4 for local ones) when
    ``int_form``, else floats (degrees or metres) from the float ``MISSION_ITEM``; conversions
    happen on demand."""

    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: float = 0
    y: float = 0
    z: float = 0.0
    mission_type: int = mavlink.MAV_MISSION_TYPE_MISSION
    int_form: bool = True

    @classmethod
    def from_message(cls, msg) -> "MissionItem":
        """From a MISSION_ITEM_INT or MISSION_ITEM message."""
        is_int = msg.get_msgId() == mavlink.MAVLINK_MSG_ID_MISSION_ITEM_INT
        return cls(int(msg.seq), int(msg.frame), int(msg.command), int(msg.current),
                   int(msg.autocontinue), float(msg.param1), float(msg.param2), float(msg.param3),
                   float(msg.param4), msg.x, msg.y, float(msg.z),
                   int(getattr(msg, "mission_type", 0)), is_int)

    # -- coordinate views -------------------------------------------------------------
    def _scale(self) -> float:
        if self.frame in GLOBAL_FRAMES:
            return 1e7
        if self.frame in LOCAL_FRAMES:
            return 1e4
        return 1.0

    def x_int(self) -> int:
        """x as MISSION_ITEM_INT carries it."""
        if self.int_form:
            return int(self.x)
        return 0 if not math.isfinite(self.x) else int(round(self.x * self._scale()))

    def y_int(self) -> int:
        if self.int_form:
            return int(self.y)
        return 0 if not math.isfinite(self.y) else int(round(self.y * self._scale()))

    def x_float(self) -> float:
        """x as MISSION_ITEM carries it (degrees or metres)."""
        return float(self.x) / self._scale() if self.int_form else float(self.x)

    def y_float(self) -> float:
        return float(self.y) / self._scale() if self.int_form else float(self.y)

    def as_int_message(self, target_system: int, target_component: int, seq: int | None = None):
        return mavlink.MAVLink_mission_item_int_message(
            target_system, target_component, self.seq if seq is None else seq, self.frame,
            self.command, self.current, self.autocontinue, self.param1, self.param2, self.param3,
            self.param4, self.x_int(), self.y_int(), self.z, self.mission_type)

    def as_float_message(self, target_system: int, target_component: int, seq: int | None = None):
        return mavlink.MAVLink_mission_item_message(
            target_system, target_component, self.seq if seq is None else seq, self.frame,
            self.command, self.current, self.autocontinue, self.param1, self.param2, self.param3,
            self.param4, self.x_float(), self.y_float(), self.z, self.mission_type)

    def params(self) -> tuple[float, ...]:
        """param1..param7, with x/y in their float (degree or metre) form."""
        return (self.param1, self.param2, self.param3, self.param4, self.x_float(), self.y_float(),
                self.z)

    @property
    def is_nav(self) -> bool:
        return self.command in NAV_COMMANDS
