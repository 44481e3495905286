"""The navigator: turns the flight mode, the mission and streamed setpoints into one
:class:`~linksim.mock_autopilot.vehicle.Setpoint` per physics step, and reports mission progress.

Runs entirely on simulated time (it is called once per physics step). Behaviour per mode
(:class:`~linksim.mavproto.modes.Behaviour`):

- HOLD: brake to the stopping point and hold it (or a DO_REPOSITION target); on the ground:
  stay.
- TAKEOFF: climb vertically to the takeoff altitude, then hold (PX4 switches to AUTO_LOITER).
- MISSION: fly the mission from the current item. Navigation items: NAV_WAYPOINT (hold time
  param1 s, acceptance radius param2 m or NAV_ACC_RAD; a fly-through waypoint also counts as
  reached once the vehicle has passed the plane through it normal to the leg), NAV_TAKEOFF,
  NAV_LAND, NAV_LOITER_TIME, NAV_LOITER_UNLIM, NAV_DELAY, NAV_RETURN_TO_LAUNCH (switches to
  RTL). Immediate items (DO_CHANGE_SPEED, MAV_CMD_USER_1..5) execute the instant the mission
  reaches them and are *recorded* with their simulated time (``on_executed``). Started on the
  ground, the vehicle first climbs to the first waypoint's altitude (PX4's mission takeoff).
  Every completed item, immediate ones included, is reported by ``on_reached`` (MAVSDK decides
  "finished" from the last reached item); after the last one the mission is COMPLETE and the
  vehicle holds there (or lands/returns if the last item says so).
- RTL: climb to the RTL altitude, fly at cruise speed to the destination ``rtl_destination``
  chooses when RTL starts (home, or a rally point: :mod:`.geofence`), descend, land.
- LAND: descend where it is (descent rate, then land_speed near the ground) and land.
- GUIDED: track the last streamed setpoint (``set_guided``); none yet: hold.

After touchdown in any mode the vehicle disarms after ``land_disarm_delay`` s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

from linksim.mavproto import mission_items as mi
from linksim.mavproto.dialect import mavlink
from linksim.mavproto.local_frame import Origin, ned_from_global
from linksim.mavproto.modes import Behaviour, Mode, ModeTable
from linksim.mock_autopilot.mission_server import MissionStore
from linksim.mock_autopilot.vehicle import Setpoint, Vehicle

# MISSION_STATE values (MAVLink common)
NO_MISSION, NOT_STARTED, ACTIVE, PAUSED, COMPLETE = 1, 2, 3, 4, 5


@dataclass
class NavParameters:
    """Navigation settings that parameters and commands change while flying (SI units)."""

    cruise_speed: float = 10.0  # m/s, mission/RTL/reposition horizontal speed
    takeoff_alt: float = 75.0  # m above home
    rtl_alt: float = 75.0  # m above home
    acceptance_radius: float = 2.0  # m, default waypoint acceptance radius
    alt_acceptance: float = 1.0  # m, altitude error at which a waypoint altitude counts as reached
    land_disarm_delay: float = 2.0  # s after touchdown
    mission_climb_rate: float | None = None  # m/s, DO_CHANGE_SPEED type 2 (None: vehicle limit)
    mission_descent_rate: float | None = None  # m/s, DO_CHANGE_SPEED type 3


@dataclass(frozen=True)
class ExecutedCommand:
    """An immediate mission item as executed: its seq, command, param1..7 and the sim time."""

    seq: int
    command: int
    params: tuple
    sim_time: float
    detail: dict

    def to_dict(self) -> dict:
        return {"seq": self.seq, "command": self.command, "params": list(self.params),
                "sim_time": self.sim_time, "detail": dict(self.detail)}


class Navigator:
    """Owned by the autopilot loop; not thread-safe."""

    def __init__(self, vehicle: Vehicle, modes: ModeTable, store: MissionStore, origin: Origin,
                 params: NavParameters, *,
                 home_seq0: bool = False,
                 on_mode: Callable[[Mode, str], None] = lambda mode, reason: None,
                 on_current: Callable[[int], None] = lambda seq: None,
                 on_reached: Callable[[int], None] = lambda seq: None,
                 on_executed: Callable[[ExecutedCommand], None] = lambda cmd: None,
                 on_event: Callable[..., None] = lambda kind, **detail: None):
        self.vehicle, self.modes, self.store, self.origin, self.params = vehicle, modes, store, origin, params
        self.home_seq0 = home_seq0  # ArduPilot: seq 0 is home and never flown
        self.on_mode, self.on_current, self.on_reached = on_mode, on_current, on_reached
        self.on_executed, self.on_event = on_executed, on_event
        self.mode: Mode = modes.boot
        self.home = (0.0, 0.0, 0.0)  # NED of home (set at arming)
        self.mission_state = NO_MISSION
        self.current = self.first_seq
        self._item_started = False
        self._leg_start = (0.0, 0.0)
        self._hold_until: float | None = None
        self._phase = None  # per-behaviour sub-state
        self._hold_point: tuple | None = None
        self._hold_speed: float | None = None
        self._guided: Setpoint | None = None
        self._landed_since: float | None = None
        self._was_airborne = False  # auto-disarm only after a flight, not after arming on the ground
        self._target: tuple | None = None
        self._last_nav = False
        self._mission_takeoff = False
        self._takeoff_point: tuple | None = None
        self.executed: list[ExecutedCommand] = []
        #: (north, east) -> (north, east, rally index or None): where RTL goes; default home
        self.rtl_destination: Callable[[float, float], tuple] = lambda n, e: (*self.home[:2], None)
        self._rtl_target = (0.0, 0.0)

    # ------------------------------------------------------------------ mission bookkeeping
    @property
    def first_seq(self) -> int:
        return 1 if self.home_seq0 else 0

    @property
    def mission_count(self) -> int:
        """Items that are flown (ArduPilot's home item excluded)."""
        return max(0, len(self.store) - self.first_seq)

    def mission_replaced(self) -> None:
        """A new mission was stored (upload or clear)."""
        self.current = self.first_seq
        self._item_started = False
        self._hold_until = None
        if self.mission_count == 0:
            self.mission_state = NO_MISSION
        elif self.mode.behaviour is Behaviour.MISSION and self.vehicle.armed:
            self.mission_state = ACTIVE
        else:
            self.mission_state = NOT_STARTED
        self.on_current(self.current)

    def set_current(self, seq: int) -> bool:
        """MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT: jump to item ``seq``."""
        if not self.first_seq <= seq < len(self.store):
            return False
        self.current = seq
        self._item_started = False
        self._hold_until = None
        if self.mission_state == COMPLETE:
            self.mission_state = ACTIVE if self.mode.behaviour is Behaviour.MISSION else PAUSED
        self.on_current(seq)
        return True

    # ------------------------------------------------------------------ modes
    def set_mode(self, mode: Mode, reason: str) -> None:
        """Switch to ``mode``. Asking for the mode already active changes nothing (a repeated
        RTL must not restart the climb, a repeated MISSION must not restart the leg)."""
        previous = self.mode
        if mode is previous:
            return
        self.mode = mode
        self._phase = None
        if mode.behaviour is Behaviour.HOLD:
            self._hold_point = None
            self._hold_speed = None
        if mode.behaviour is Behaviour.MISSION:
            if self.mission_state == COMPLETE:
                self.current = self.first_seq  # a finished mission restarts from the beginning
                self.on_current(self.current)
            self._item_started = False
            if self.mission_count and self.vehicle.armed:
                self.mission_state = ACTIVE
        elif previous.behaviour is Behaviour.MISSION and self.mission_state == ACTIVE:
            self.mission_state = PAUSED
        if mode.behaviour is Behaviour.GUIDED:
            self._guided = None
        self.on_mode(mode, reason)

    def switch(self, behaviour: Behaviour, reason: str) -> None:
        self.set_mode(self.modes.for_behaviour(behaviour), reason)

    def armed_changed(self) -> None:
        v = self.vehicle
        if v.armed:
            self.home = (v.north, v.east, 0.0)
            self._landed_since = None
            if self.mode.behaviour is Behaviour.MISSION and self.mission_count:
                if self.mission_state == COMPLETE:
                    self.current = self.first_seq
                    self.on_current(self.current)
                self.mission_state = ACTIVE
                self._item_started = False
        elif self.mission_state == ACTIVE:
            self.mission_state = PAUSED

    def reposition(self, north: float | None, east: float | None, down: float | None,
                   speed: float | None) -> None:
        """DO_REPOSITION: hold at a new point (PX4 AUTO_LOITER / ArduCopter GUIDED)."""
        v = self.vehicle
        point = (v.north if north is None else north, v.east if east is None else east,
                 v.down if down is None else down)
        if self.modes.flavor.value == "ardupilot":
            self.switch(Behaviour.GUIDED, "reposition")
            self._guided = Setpoint("goto", point[0], point[1], point[2],
                                    speed=speed or self.params.cruise_speed)
        else:
            self.switch(Behaviour.HOLD, "reposition")
            self._hold_point = point
            self._hold_speed = speed

    def stop_here(self, reason: str, mode: Mode | None = None) -> None:
        """Hold (in ``mode``, a holding mode; default the flavour's hold) where braking from here
        ends, even if already holding: a failsafe's hold must not keep flying to an earlier
        reposition target."""
        self.set_mode(mode or self.modes.for_behaviour(Behaviour.HOLD), reason)
        self._hold_point = None
        self._hold_speed = None

    def set_guided(self, sp: Setpoint) -> None:
        self._guided = sp

    def guided_timeout(self) -> None:
        """The setpoint stream stopped: PX4 leaves OFFBOARD for HOLD; ArduCopter stops in GUIDED."""
        if self.mode.behaviour is not Behaviour.GUIDED:
            return
        if self.modes.flavor.value == "px4":
            self.switch(Behaviour.HOLD, "offboard setpoint timeout")
        else:
            self._guided = None  # hold where it is

    # ------------------------------------------------------------------ per-step update
    def update(self) -> Setpoint:
        """The setpoint for the next physics step."""
        v = self.vehicle
        if v.armed and v.landed:
            if self._landed_since is None:
                self._landed_since = v.t
        else:
            self._landed_since = None
        if not v.armed:
            return Setpoint()
        b = self.mode.behaviour
        if b is Behaviour.MISSION:
            sp = self._mission_setpoint()
        elif b is Behaviour.RTL:
            sp = self._rtl_setpoint()
        elif b is Behaviour.LAND:
            sp = self._land_setpoint()
        elif b is Behaviour.TAKEOFF:
            sp = self._takeoff_setpoint()
        elif b is Behaviour.GUIDED:
            sp = self._guided if self._guided is not None else self._hold_setpoint()
        else:
            sp = self._hold_setpoint()
        # auto-disarm after touchdown unless the setpoint is about to climb out
        if v.landed and self._landed_since is not None and not _climbs(sp) \
                and v.t - self._landed_since >= self.params.land_disarm_delay \
                and self._was_airborne:
            self._disarm_after_landing()
            return Setpoint()
        if not v.landed:
            self._was_airborne = True
        return sp

    def _disarm_after_landing(self) -> None:
        v = self.vehicle
        v.armed = False
        self._was_airborne = False
        self._landed_since = None
        self.armed_changed()
        self.on_event("auto_disarm", reason="landed")

    # -- hold ----------------------------------------------------------------------
    def _hold_setpoint(self) -> Setpoint:
        v = self.vehicle
        if v.landed:
            return Setpoint()
        if self._hold_point is None:
            # the point where braking at half the acceleration limit stops the vehicle
            speed = math.hypot(v.vn, v.ve)
            reach = speed * speed / v.limits.a_max if speed > 0 else 0.0
            if speed > 0:
                self._hold_point = (v.north + v.vn / speed * reach, v.east + v.ve / speed * reach, v.down)
            else:
                self._hold_point = (v.north, v.east, v.down)
        n, e, d = self._hold_point
        return Setpoint("goto", n, e, d, speed=self._hold_speed or v.limits.v_max, stop=True)

    # -- takeoff -------------------------------------------------------------------
    def _takeoff_setpoint(self) -> Setpoint:
        v = self.vehicle
        if self._phase is None:
            self._phase = (v.north, v.east, -self.params.takeoff_alt)
        n, e, d = self._phase
        if abs(v.down - d) < self.params.alt_acceptance:
            if self.modes.flavor.value == "px4":
                self.switch(Behaviour.HOLD, "takeoff complete")
            else:
                self._guided = Setpoint("goto", n, e, d, speed=v.limits.v_max)
            self.on_event("takeoff_complete", altitude=-v.down)
        return Setpoint("goto", n, e, d, speed=v.limits.v_max)

    def takeoff(self, altitude: float) -> None:
        """Start a takeoff to ``altitude`` m above home (NAV_TAKEOFF command)."""
        if self.modes.flavor.value == "px4":
            self.switch(Behaviour.TAKEOFF, "takeoff command")
            self._phase = (self.vehicle.north, self.vehicle.east, -altitude)
        else:  # ArduCopter: NAV_TAKEOFF in GUIDED climbs and then holds in GUIDED
            v = self.vehicle
            self._guided = Setpoint("goto", v.north, v.east, -altitude, speed=v.limits.v_max)

    # -- land / rtl ----------------------------------------------------------------
    def _descent(self, n: float, e: float) -> Setpoint:
        v, lim = self.vehicle, self.vehicle.limits
        rate = lim.land_speed if -v.down <= lim.land_slow_alt else lim.descent_rate
        return Setpoint("goto", n, e, None, vd=rate, speed=self.params.cruise_speed, stop=True)

    def _land_setpoint(self) -> Setpoint:
        v = self.vehicle
        if v.landed:
            return Setpoint()
        if self._phase is None:
            self._phase = (v.north, v.east)
        return self._descent(*self._phase)

    def _rtl_setpoint(self) -> Setpoint:
        v, p = self.vehicle, self.params
        if v.landed:
            return Setpoint()
        if self._phase is None:
            n, e, rally = self.rtl_destination(v.north, v.east)
            self._rtl_target = (n, e)
            self.on_event("rtl_destination", north=n, east=e, rally_point=rally)
            self._phase = ("climb", min(v.down, -p.rtl_alt))
        hn, he = self._rtl_target
        stage, alt_d = self._phase
        if stage == "climb":
            if abs(v.down - alt_d) < p.alt_acceptance:
                self._phase = ("return", alt_d)
            return Setpoint("goto", v.north, v.east, alt_d, speed=0.0)
        if stage == "return":
            if math.hypot(v.north - hn, v.east - he) < p.acceptance_radius and math.hypot(v.vn, v.ve) < 0.5:
                self._phase = ("land", alt_d)
            return Setpoint("goto", hn, he, alt_d, speed=p.cruise_speed, stop=True)
        return self._descent(hn, he)

    # -- mission -------------------------------------------------------------------
    def _mission_setpoint(self) -> Setpoint:
        if self.mission_count == 0:
            return self._hold_setpoint()
        if self.mission_state in (NOT_STARTED, PAUSED):
            self.mission_state = ACTIVE
        # Items that complete at once (immediate items, a waypoint already reached) are passed
        # in the same step, in order.
        for _ in range(len(self.store) + 1):
            if self.mission_state != ACTIVE:
                break
            if self.current >= len(self.store):
                self._finish_mission()
                break
            item = self.store.items[self.current]
            if not item.is_nav:
                self._execute(item)
                self._advance()
                continue
            if not self._item_started:
                self._start_nav(item)
            sp = self._nav_setpoint(item)
            if sp is not None:
                return sp
        if self.mode.behaviour is Behaviour.RTL:
            return self._rtl_setpoint()
        return self._hold_setpoint()

    def _advance(self) -> None:
        reached = self.current
        self.current += 1
        self._item_started = False
        self._hold_until = None
        if self.current < len(self.store):
            self.on_reached(reached)
            self.on_current(self.current)
        else:
            # COMPLETE goes out before the last MISSION_ITEM_REACHED, so a client that reacts
            # to the last "reached" already sees the mission finished.
            self._finish_mission()
            self.on_reached(reached)

    def _finish_mission(self) -> None:
        self.current = len(self.store) - 1
        if self.mission_state != COMPLETE:
            self.mission_state = COMPLETE
            self.on_event("mission_complete", items=self.mission_count)
            self.on_current(self.current)
        self._hold_point = None

    def _execute(self, item: mi.MissionItem) -> None:
        v, p = self.vehicle, self.params
        detail: dict = {}
        if item.command == mi.DO_CHANGE_SPEED:
            kind, speed = int(item.param1) if math.isfinite(item.param1) else 1, item.param2
            if speed == -2:
                detail["reset"] = True
            elif speed >= 0 and kind in (0, 1):
                applied = min(speed, v.limits.v_max)
                p.cruise_speed = applied
                detail.update(kind="ground" if kind == 1 else "air", requested=speed, applied=applied)
                if applied < speed:
                    detail["clamped_to_v_max"] = True
                    self.on_event("speed_clamped", seq=item.seq, requested=speed, applied=applied)
            elif speed >= 0 and kind == 2:
                p.mission_climb_rate = speed or None
                detail.update(kind="climb", requested=speed)
            elif speed >= 0 and kind == 3:
                p.mission_descent_rate = speed or None
                detail.update(kind="descent", requested=speed)
            else:
                detail["unchanged"] = True
        else:
            detail["user"] = item.command - mavlink.MAV_CMD_USER_1 + 1
        cmd = ExecutedCommand(item.seq, item.command, item.params(), v.t, detail)
        self.executed.append(cmd)
        self.on_executed(cmd)

    def target_of(self, item: mi.MissionItem) -> tuple[float | None, float | None, float | None]:
        """NED target of a positioned item; None where the item keeps the current value."""
        north = east = down = None
        if item.frame in mi.GLOBAL_FRAMES:
            lat, lon = item.x_float(), item.y_float()
            if math.isfinite(lat) and math.isfinite(lon) and not (item.x_int() == 0 and item.y_int() == 0):
                north, east = ned_from_global(lat, lon, self.origin)
            if math.isfinite(item.z):
                down = -(item.z - self.origin.alt) if item.frame in mi.GLOBAL_FRAMES_AMSL else -item.z
        elif item.frame in mi.LOCAL_FRAMES:
            north, east = item.x_float(), item.y_float()
            if math.isfinite(item.z):
                down = item.z
        elif item.frame == mavlink.MAV_FRAME_MISSION and math.isfinite(item.z) and item.command == mi.NAV_TAKEOFF:
            down = -item.z
        return north, east, down

    def _start_nav(self, item: mi.MissionItem) -> None:
        v = self.vehicle
        self._item_started = True
        self._leg_start = (v.north, v.east)
        self._hold_until = None
        self._last_nav = not any(it.is_nav for it in self.store.items[self.current + 1:])
        n, e, d = self.target_of(item)
        if item.command == mi.NAV_TAKEOFF:
            d = d if d is not None and d < -0.5 else -self.params.takeoff_alt
            self._target = (v.north, v.east, d)
        elif item.command == mi.NAV_RETURN_TO_LAUNCH:
            self._target = None
        elif item.command == mi.NAV_DELAY:
            self._target = (v.north, v.east, v.down)
            self._hold_until = v.t + item.param1
        else:
            self._target = (v.north if n is None else n, v.east if e is None else e,
                            v.down if d is None else d)
        # Started on the ground: climb first (PX4's mission takeoff), then fly the leg.
        self._mission_takeoff = v.landed and item.command not in (mi.NAV_TAKEOFF, mi.NAV_LAND,
                                                                  mi.NAV_RETURN_TO_LAUNCH)
        if self._mission_takeoff and self._target is not None:
            alt_d = self._target[2] if self._target[2] < -0.5 else -self.params.takeoff_alt
            self._target = (self._target[0], self._target[1], alt_d)
            self._takeoff_point = (v.north, v.east, alt_d)

    def _nav_setpoint(self, item: mi.MissionItem) -> Setpoint | None:
        """The setpoint towards a navigation item, or None if the item completed this step."""
        v, p = self.vehicle, self.params
        climb = p.mission_climb_rate
        cmd = item.command
        if cmd == mi.NAV_RETURN_TO_LAUNCH:
            # Completing the mission by returning: no MISSION_ITEM_REACHED for this item
            # (MAVSDK counts an RTL tail as never reached).
            self.current = len(self.store) - 1
            self.mission_state = COMPLETE
            self.on_event("mission_complete", items=self.mission_count, ending="rtl")
            self.switch(Behaviour.RTL, "mission RTL item")
            return self._rtl_setpoint()
        tn, te, td = self._target
        if self._mission_takeoff:
            if abs(v.down - self._takeoff_point[2]) >= p.alt_acceptance:
                n0, e0, d0 = self._takeoff_point
                return Setpoint("goto", n0, e0, d0, speed=0.0, climb_rate=climb)
            self._mission_takeoff = False
            self._leg_start = (v.north, v.east)
        if cmd == mi.NAV_TAKEOFF:
            if abs(v.down - td) < p.alt_acceptance:
                self._advance()
                return None
            return Setpoint("goto", tn, te, td, speed=0.0, climb_rate=climb)
        if cmd == mi.NAV_LAND:
            dist = math.hypot(tn - v.north, te - v.east)
            if dist > p.acceptance_radius and not v.landed:
                return Setpoint("goto", tn, te, v.down, speed=p.cruise_speed, stop=True)
            if v.landed:
                self._advance()
                return None
            return self._descent(tn, te)
        if cmd == mi.NAV_DELAY:
            if v.t >= self._hold_until:
                self._advance()
                return None
            return Setpoint("goto", tn, te, td, speed=v.limits.v_max, stop=True)
        return self._waypoint_setpoint(item)

    def _waypoint_setpoint(self, item: mi.MissionItem) -> Setpoint | None:
        """NAV_WAYPOINT, NAV_LOITER_TIME, NAV_LOITER_UNLIM: fly to the target, hold, complete."""
        v, p = self.vehicle, self.params
        climb, descent = p.mission_climb_rate, p.mission_descent_rate
        cmd = item.command
        tn, te, td = self._target
        hold = item.param1 if cmd in (mi.NAV_WAYPOINT, mi.NAV_LOITER_TIME) and math.isfinite(item.param1) else 0.0
        stop = cmd != mi.NAV_WAYPOINT or hold > 0 or self._last_nav
        if self._hold_until is None:
            radius = item.param2 if cmd == mi.NAV_WAYPOINT and math.isfinite(item.param2) and item.param2 > 0 \
                else p.acceptance_radius
            dn, de = tn - v.north, te - v.east
            close = math.hypot(dn, de) <= radius
            ln, le = tn - self._leg_start[0], te - self._leg_start[1]
            passed = not stop and (ln * dn + le * de) <= 0.0 and (ln or le)
            if (close or passed) and abs(v.down - td) < p.alt_acceptance:
                if cmd == mi.NAV_LOITER_UNLIM:
                    self._hold_until = math.inf
                elif hold > 0:
                    self._hold_until = v.t + hold
                else:
                    self._advance()
                    return None
        elif v.t >= self._hold_until:
            self._advance()
            return None
        return Setpoint("goto", tn, te, td, speed=p.cruise_speed, stop=stop,
                        climb_rate=climb, descent_rate=descent)


def _climbs(sp: Setpoint) -> bool:
    if sp.down is not None:
        return sp.down < -0.05
    return sp.vd is not None and sp.vd < 0
