"""The command protocol: COMMAND_LONG / COMMAND_INT (and the legacy SET_MODE) -> COMMAND_ACK.

Every command addressed to the vehicle gets exactly one COMMAND_ACK (repeats with a higher
``confirmation`` are executed again, which is harmless because every handler is idempotent).
Supported (result codes follow PX4 where the spec leaves a choice):

================================  ===================================================
command                           behaviour
================================  ===================================================
COMPONENT_ARM_DISARM (400)        arm; disarm on the ground, in the air only forced
                                  (param2 = 21196); arming is DENIED in RTL/LAND
NAV_TAKEOFF (22)                  PX4: param7 AMSL (NaN: MIS_TAKEOFF_ALT); ArduPilot:
                                  param7 above home, only in GUIDED; must be armed
NAV_LAND (21), NAV_RTL (20)       switch to land / return
DO_SET_MODE (176)                 flavour custom modes (see :mod:`.modes`); a mode that
                                  needs RC, MISSION without a mission, or OFFBOARD
                                  without a setpoint stream is refused
MISSION_START (300)               from param1 (if valid), mission mode
DO_SET_MISSION_CURRENT (224)      jump to item param1
DO_PAUSE_CONTINUE (193)           0: hold, 1: continue the mission
DO_CHANGE_SPEED (178)             param2 m/s (ground or air speed), capped at V_max
DO_REPOSITION (192)               hold (PX4) / go to (ArduPilot) at param5/6/7
DO_SET_HOME (179)                 param1 = 1: here; else param5/6/7
REQUEST_MESSAGE (512)             AUTOPILOT_VERSION, HOME_POSITION or any stream
REQUEST_AUTOPILOT_CAPABILITIES    AUTOPILOT_VERSION (legacy form of the above)
SET/GET_MESSAGE_INTERVAL          per link, µs of simulated time
anything else                     UNSUPPORTED
================================  ===================================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable

from foundation.io import finite_or_none
from linksim.mavproto.dialect import mavlink as M
from linksim.mavproto.limits import MAX_ALTITUDE
from linksim.mavproto.local_frame import Origin, ned_from_global
from linksim.mavproto.mission_items import GLOBAL_FRAMES, GLOBAL_FRAMES_AMSL
from linksim.mavproto.modes import Behaviour, Flavor, Mode, ModeTable
from linksim.mock_autopilot.routing import Route
from linksim.mock_autopilot.telemetry_streams import REQUESTABLE, StreamTable, TelemetryBuilder

if TYPE_CHECKING:
    from linksim.mock_autopilot.failsafe import GcsLinkFailsafe
    from linksim.mock_autopilot.navigator import Navigator
    from linksim.mock_autopilot.offboard_setpoints import OffboardInput
    from linksim.mock_autopilot.vehicle import Vehicle

ACCEPTED, DENIED, UNSUPPORTED, TEMPORARILY_REJECTED = (
    M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_DENIED, M.MAV_RESULT_UNSUPPORTED, M.MAV_RESULT_TEMPORARILY_REJECTED)
FORCE_MAGIC = 21196


@dataclass(frozen=True)
class CommandRequest:
    """A command in one form: COMMAND_LONG params, or COMMAND_INT with x/y turned to degrees
    (global frames) and ``frame`` kept. ``p5, p6`` are degrees for positioned commands."""

    command: int
    p: tuple  # param1..param7
    frame: int | None  # None for COMMAND_LONG
    sender: tuple  # (system, component)

    @classmethod
    def from_message(cls, msg) -> "CommandRequest":
        if msg.get_msgId() == M.MAVLINK_MSG_ID_COMMAND_LONG:
            frame, x, y, z = None, msg.param5, msg.param6, msg.param7
        else:
            frame, x, y, z = int(msg.frame), float(msg.x), float(msg.y), msg.z
            if frame in GLOBAL_FRAMES:
                x, y = x * 1e-7, y * 1e-7
        p = (msg.param1, msg.param2, msg.param3, msg.param4, x, y, z)
        return cls(int(msg.command), tuple(float(v) for v in p), frame,
                   (msg.get_srcSystem(), msg.get_srcComponent()))


def _as_int(x: float, low: int, high: int) -> int | None:
    """``x`` as an integer in [low, high], or None (NaN, infinite, fractional junk far out)."""
    if not math.isfinite(x) or not low <= x <= high:
        return None
    return int(x)


@dataclass(eq=False)
class CommandHandler:
    """Executes commands on what they act on and read (its fields): ``broadcast(msg)`` sends to
    every link, ``default_cruise_speed`` (m/s) is what DO_CHANGE_SPEED -2 restores. Targets
    above MAX_ALTITUDE m are refused."""

    vehicle: Vehicle
    nav: Navigator
    modes: ModeTable
    origin: Origin
    telemetry: TelemetryBuilder
    streams: StreamTable
    gcs_failsafe: GcsLinkFailsafe
    offboard: OffboardInput
    record: Callable[..., None]
    broadcast: Callable[[object], None]
    default_cruise_speed: float

    def __post_init__(self):
        self._table = {
            M.MAV_CMD_COMPONENT_ARM_DISARM: self._arm_disarm,
            M.MAV_CMD_NAV_TAKEOFF: self._takeoff,
            M.MAV_CMD_NAV_LAND: lambda req, link: self._enter_behaviour(Behaviour.LAND),
            M.MAV_CMD_NAV_RETURN_TO_LAUNCH: lambda req, link: self._enter_behaviour(Behaviour.RTL),
            M.MAV_CMD_DO_SET_MODE: self._set_mode,
            M.MAV_CMD_MISSION_START: self._mission_start,
            M.MAV_CMD_DO_SET_MISSION_CURRENT: self._set_mission_current,
            M.MAV_CMD_DO_PAUSE_CONTINUE: self._pause_continue,
            M.MAV_CMD_DO_CHANGE_SPEED: self._change_speed,
            M.MAV_CMD_DO_REPOSITION: self._reposition,
            M.MAV_CMD_DO_SET_HOME: self._set_home,
            M.MAV_CMD_REQUEST_MESSAGE: self._request_message,
            M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: self._request_capabilities,
            M.MAV_CMD_SET_MESSAGE_INTERVAL: self._set_message_interval,
            M.MAV_CMD_GET_MESSAGE_INTERVAL: self._get_message_interval,
        }

    def routes(self) -> dict[int, Route]:
        """COMMAND_LONG and COMMAND_INT (to our component), and the legacy SET_MODE."""
        return {M.MAVLINK_MSG_ID_COMMAND_LONG: Route(self.handle),
                M.MAVLINK_MSG_ID_COMMAND_INT: Route(self.handle),
                M.MAVLINK_MSG_ID_SET_MODE: Route(self.handle_set_mode, to_component=False)}

    # ------------------------------------------------------------------ entry points
    def handle(self, msg, link, now: float) -> None:
        """COMMAND_LONG or COMMAND_INT addressed to us."""
        req = CommandRequest.from_message(msg)
        handler = self._table.get(req.command)
        follow_up = None
        if handler is None:
            result = UNSUPPORTED
        else:
            out = handler(req, link)
            result, follow_up = out if isinstance(out, tuple) else (out, None)
        link.send(M.MAVLink_command_ack_message(req.command, result, 0, 0, req.sender[0], req.sender[1]))
        self.record("command", command=req.command, result=int(result),
                    params=[finite_or_none(p) for p in req.p], link=link.index)
        if follow_up is not None:  # e.g. the message a REQUEST_MESSAGE asked for, after the ACK
            link.send(follow_up)

    def handle_set_mode(self, msg, link, now: float) -> None:
        """The legacy SET_MODE message (acknowledged as COMMAND_ACK for command id 11)."""
        mode = None
        if msg.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            mode = self.modes.from_custom_mode(msg.custom_mode)
        result = self._enter_mode(mode) if mode is not None else DENIED
        link.send(M.MAVLink_command_ack_message(M.MAVLINK_MSG_ID_SET_MODE, result, 0, 0,
                                                msg.get_srcSystem(), msg.get_srcComponent()))

    # ------------------------------------------------------------------ state changes
    def set_armed(self, armed: bool, reason: str) -> None:
        """Arm or disarm; clients hear the new state (and, on arming, the home position) at once."""
        self.vehicle.armed = armed
        self.nav.armed_changed()
        self.record("armed" if armed else "disarmed", reason=reason)
        if armed:
            self.broadcast(self.telemetry.home_position())
        self.broadcast(self.telemetry.heartbeat())

    def _user_mode_change(self, mode: Mode) -> None:
        """A mode change by command: it also ends a pending link-loss escalation."""
        self.gcs_failsafe.mode_commanded()
        self.nav.set_mode(mode, "command")
        self.offboard.mode_commanded(mode.behaviour)

    def _enter_mode(self, mode) -> int:
        nav = self.nav
        b = mode.behaviour
        if b is Behaviour.MISSION and nav.mission_count == 0:
            self.record("mode_refused", mode=mode.name, reason="no mission")
            return DENIED
        if b is Behaviour.GUIDED and self.modes.flavor is Flavor.PX4 and not self.offboard.stream_alive():
            self.record("mode_refused", mode=mode.name, reason="no offboard setpoint stream")
            return TEMPORARILY_REJECTED
        if b is Behaviour.TAKEOFF and not self.vehicle.armed:
            self.record("mode_refused", mode=mode.name, reason="not armed")
            return DENIED
        self._user_mode_change(mode)
        return ACCEPTED

    def _enter_behaviour(self, behaviour: Behaviour) -> int:
        """Enter the flavour's mode of ``behaviour`` (LAND, RTL, HOLD, MISSION)."""
        return self._enter_mode(self.modes.for_behaviour(behaviour))

    # ------------------------------------------------------------------ commands
    def _arm_disarm(self, req: CommandRequest, link) -> int:
        v, nav = self.vehicle, self.nav
        if req.p[0] >= 0.5:
            if v.armed:
                return ACCEPTED
            if nav.mode.behaviour in (Behaviour.RTL, Behaviour.LAND) \
                    or v.battery.remaining(v.energy_j) <= 0.0:
                return DENIED
            self.set_armed(True, "command")
            return ACCEPTED
        if not v.armed:
            return ACCEPTED
        if not v.landed and req.p[1] != FORCE_MAGIC:
            return DENIED
        self.set_armed(False, "command" if v.landed else "forced in air")
        return ACCEPTED

    def _takeoff(self, req: CommandRequest, link) -> int:
        if not self.vehicle.armed:
            return DENIED
        p7 = req.p[6]
        if self.modes.flavor is Flavor.PX4:
            if math.isfinite(p7) and req.frame not in (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
                altitude = p7 - self.origin.alt  # PX4: AMSL
            elif math.isfinite(p7):
                altitude = p7
            else:
                altitude = self.nav.params.takeoff_alt
        else:
            if self.nav.mode.behaviour is not Behaviour.GUIDED:
                return DENIED
            altitude = p7 if math.isfinite(p7) and p7 > 0 else self.nav.params.takeoff_alt
        if not 0.0 < altitude <= MAX_ALTITUDE:
            return DENIED
        self.nav.takeoff(altitude)
        self.record("takeoff", altitude=altitude)
        return ACCEPTED

    def _set_mode(self, req: CommandRequest, link) -> int:
        mode = self.modes.from_do_set_mode(req.p[0], req.p[1], req.p[2])
        if mode is None:
            self.record("mode_refused", request=list(req.p[:3]), reason="not a mode of the mock")
            return DENIED
        return self._enter_mode(mode)

    def _mission_start(self, req: CommandRequest, link) -> int:
        nav = self.nav
        if nav.mission_count == 0:
            return DENIED
        first = _as_int(req.p[0], 1, len(nav.store) - 1)
        if first is not None and first >= nav.first_seq:
            nav.set_current(first)
        return self._enter_behaviour(Behaviour.MISSION)

    def _set_mission_current(self, req: CommandRequest, link):
        nav = self.nav
        seq = _as_int(req.p[0], 0, 65535)
        if seq is None or not nav.set_current(seq):
            return DENIED
        return ACCEPTED, self.telemetry.mission_current()

    def _pause_continue(self, req: CommandRequest, link) -> int:
        if req.p[0] == 0:
            return self._enter_behaviour(Behaviour.HOLD)
        if req.p[0] == 1:
            return self._enter_behaviour(Behaviour.MISSION)
        return DENIED

    def _change_speed(self, req: CommandRequest, link) -> int:
        kind, speed = req.p[0], req.p[1]
        if not math.isfinite(speed) or (speed < 0 and speed not in (-1.0, -2.0)):
            return DENIED
        if speed == -1.0:
            return ACCEPTED
        if speed == -2.0:
            self.nav.params.cruise_speed = self.default_cruise_speed
            return ACCEPTED
        if kind in (0.0, 1.0) or not math.isfinite(kind):
            self.nav.params.cruise_speed = min(speed, self.vehicle.limits.v_max)
        elif kind == 2.0:
            self.nav.params.mission_climb_rate = speed or None
        elif kind == 3.0:
            self.nav.params.mission_descent_rate = speed or None
        else:
            return DENIED
        return ACCEPTED

    def _target_ned(self, req: CommandRequest):
        """NED target of a positioned command (p5 lat, p6 lon, p7 alt); None where NaN.
        Raises ValueError for coordinates out of range."""
        lat, lon, alt = req.p[4], req.p[5], req.p[6]
        if (math.isfinite(lat) and abs(lat) > 90) or (math.isfinite(lon) and abs(lon) > 180) \
                or (math.isfinite(alt) and abs(alt) > MAX_ALTITUDE) or math.isinf(lat) or math.isinf(lon):
            raise ValueError("position out of range")
        north = east = down = None
        if math.isfinite(lat) and math.isfinite(lon) and not (lat == 0 and lon == 0):
            north, east = ned_from_global(lat, lon, self.origin)
        if math.isfinite(alt):
            relative = req.frame is not None and req.frame in GLOBAL_FRAMES and req.frame not in GLOBAL_FRAMES_AMSL
            down = -alt if relative else -(alt - self.origin.alt)
        return north, east, down

    def _reposition(self, req: CommandRequest, link) -> int:
        if not self.vehicle.armed:
            return DENIED
        if req.frame is not None and req.frame not in GLOBAL_FRAMES:
            return UNSUPPORTED
        try:
            north, east, down = self._target_ned(req)
        except ValueError:
            return DENIED
        wanted = req.p[0] if math.isfinite(req.p[0]) and req.p[0] > 0 else None
        speed = None if wanted is None else min(wanted, self.vehicle.limits.v_max)
        self.nav.reposition(north, east, down, speed)
        return ACCEPTED

    def _set_home(self, req: CommandRequest, link):
        v = self.vehicle
        if req.p[0] == 1:
            self.nav.home = (v.north, v.east, v.down if not v.landed else 0.0)
        else:
            try:
                north, east, down = self._target_ned(req)
            except ValueError:
                return DENIED
            if north is None:
                return DENIED
            self.nav.home = (north, east, down if down is not None else 0.0)
        self.record("home_set", home=list(self.nav.home))
        return ACCEPTED, self.telemetry.home_position()

    def _request_message(self, req: CommandRequest, link):
        msg_id = _as_int(req.p[0], 0, 2**24 - 1)
        if msg_id is None:
            return DENIED
        if msg_id not in REQUESTABLE:  # HEARTBEAT included: it runs on the wall clock
            return UNSUPPORTED
        return ACCEPTED, self.telemetry.build(msg_id)

    def _request_capabilities(self, req: CommandRequest, link):
        if req.p[0] != 1:
            return ACCEPTED  # param1 = 0: "do not send" per the spec
        return ACCEPTED, self.telemetry.autopilot_version()

    def _set_message_interval(self, req: CommandRequest, link) -> int:
        msg_id, interval = _as_int(req.p[0], 0, 2**24 - 1), req.p[1]
        if msg_id is None or not math.isfinite(interval) or interval > 2**31 - 1:
            return DENIED
        if msg_id == M.MAVLINK_MSG_ID_HEARTBEAT:
            return DENIED  # heartbeat runs on the wall clock at 1 Hz
        if not self.streams.of(link).set_interval_us(msg_id, interval, self.vehicle.t):
            return UNSUPPORTED
        self.streams.changed()
        return ACCEPTED

    def _get_message_interval(self, req: CommandRequest, link):
        msg_id = _as_int(req.p[0], 0, 65535)  # MESSAGE_INTERVAL.message_id is uint16
        if msg_id is None:
            return DENIED
        heartbeat = msg_id == M.MAVLINK_MSG_ID_HEARTBEAT  # 1 Hz of wall time, not a stream
        interval = 1_000_000 if heartbeat else self.streams.of(link).interval_us(msg_id)
        return ACCEPTED, M.MAVLink_message_interval_message(msg_id, interval)
