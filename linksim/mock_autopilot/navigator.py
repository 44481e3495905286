"""The navigator: turns the flight mode, the mission and streamed setpoints into one
:class:`~linksim.mock_autopilot.vehicle.Setpoint` per physics step, and reports mission progress.

Runs entirely on simulated time (it is called once per physics step). Behaviour per mode
(:class:`~linksim.mavproto.modes.Behaviour`):

- HOLD: brake to the stopping point and hold it (or a DO_REPOSITION target); on the ground:
  stay.
- TAKEOFF: climb vertically to the takeoff altitude, then hold (PX4 switches to AUTO_LOITER).
- MISSION: fly the mission from the current item, each navigation item as a
  :class:`~.mission_legs.MissionLeg` (NAV_RETURN_TO_LAUNCH switches to RTL). Immediate items
  (DO_CHANGE_SPEED, MAV_CMD_USER_1..5) execute the instant the mission reaches them and are
  *recorded* with their simulated time (``on_executed``). Every completed item, immediate ones
  included, is reported by ``on_reached`` (MAVSDK decides "finished" from the last reached
  item); after the last one the mission is COMPLETE and the vehicle holds there (or
  lands/returns if the last item says so).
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
from linksim.mavproto.local_frame import Origin
from linksim.mavproto.modes import Behaviour, Flavor, Mode, ModeTable
from linksim.mock_autopilot.mission_legs import MissionLeg, descent_setpoint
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
        self._leg: MissionLeg | None = None  # the navigation item being flown
        self._phase = None  # per-behaviour sub-state
        self._hold_point: tuple | None = None
        self._hold_speed: float | None = None
        self._guided: Setpoint | None = None
        self._landed_since: float | None = None
        self._was_airborne = False  # auto-disarm only after a flight, not after arming on the ground
        self.executed: list[ExecutedCommand] = []
        #: (north, east) -> (north, east, rally index or None): where RTL goes; default home
        self.rtl_destination: Callable[[float, float], tuple] = lambda n, e: (*self.home[:2], None)
        self._rtl_target = (0.0, 0.0)
        self._setpoint_of = {  # the setpoint law of each behaviour but HOLD and GUIDED
            Behaviour.MISSION: self._mission_setpoint, Behaviour.RTL: self._rtl_setpoint,
            Behaviour.LAND: self._land_setpoint, Behaviour.TAKEOFF: self._takeoff_setpoint}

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
        self._leg = None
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
        self._leg = None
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
            self._leg = None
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
                self._leg = None
        elif self.mission_state == ACTIVE:
            self.mission_state = PAUSED

    def reposition(self, north: float | None, east: float | None, down: float | None,
                   speed: float | None) -> None:
        """DO_REPOSITION: hold at a new point (PX4 AUTO_LOITER / ArduCopter GUIDED)."""
        v = self.vehicle
        point = (v.north if north is None else north, v.east if east is None else east,
                 v.down if down is None else down)
        if self.modes.flavor is Flavor.ARDUPILOT:
            self.switch(Behaviour.GUIDED, "reposition")
            self._guided = Setpoint("goto", *point, speed=speed or self.params.cruise_speed)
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
        if self.modes.flavor is Flavor.PX4:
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
        if self.mode.behaviour is Behaviour.GUIDED and self._guided is not None:
            sp = self._guided
        else:  # HOLD, and GUIDED without a setpoint yet: hold
            sp = self._setpoint_of.get(self.mode.behaviour, self._hold_setpoint)()
        # auto-disarm after touchdown unless the setpoint is about to climb out
        if v.landed and self._landed_since is not None and not sp.climbs \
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
            if self.modes.flavor is Flavor.PX4:
                self.switch(Behaviour.HOLD, "takeoff complete")
            else:
                self._guided = Setpoint("goto", n, e, d, speed=v.limits.v_max)
            self.on_event("takeoff_complete", altitude=-v.down)
        return Setpoint("goto", n, e, d, speed=v.limits.v_max)

    def takeoff(self, altitude: float) -> None:
        """Start a takeoff to ``altitude`` m above home (NAV_TAKEOFF command)."""
        if self.modes.flavor is Flavor.PX4:
            self.switch(Behaviour.TAKEOFF, "takeoff command")
            self._phase = (self.vehicle.north, self.vehicle.east, -altitude)
        else:  # ArduCopter: NAV_TAKEOFF in GUIDED climbs and then holds in GUIDED
            v = self.vehicle
            self._guided = Setpoint("goto", v.north, v.east, -altitude, speed=v.limits.v_max)

    # -- land / rtl ----------------------------------------------------------------
    def _land_setpoint(self) -> Setpoint:
        v = self.vehicle
        if v.landed:
            return Setpoint()
        if self._phase is None:
            self._phase = (v.north, v.east)
        return descent_setpoint(v, *self._phase, self.params.cruise_speed)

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
        return descent_setpoint(v, hn, he, p.cruise_speed)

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
            if self._leg is None:
                last_nav = not any(it.is_nav for it in self.store.items[self.current + 1:])
                self._leg = MissionLeg.start(item, self.vehicle, self.origin, self.params.takeoff_alt, last_nav)
            if item.command == mi.NAV_RETURN_TO_LAUNCH:
                return self._return_ending_mission()
            sp = self._leg.setpoint(self.vehicle, self.params)
            if sp is not None:
                return sp
            self._advance()
        if self.mode.behaviour is Behaviour.RTL:
            return self._rtl_setpoint()
        return self._hold_setpoint()

    def _advance(self) -> None:
        reached = self.current
        self.current += 1
        self._leg = None
        if self.current < len(self.store):
            self.on_reached(reached)
            self.on_current(self.current)
        else:
            # COMPLETE goes out before the last MISSION_ITEM_REACHED, so a client that reacts
            # to the last "reached" already sees the mission finished.
            self._finish_mission()
            self.on_reached(reached)

    def _return_ending_mission(self) -> Setpoint:
        """A NAV_RETURN_TO_LAUNCH item: the mission is complete, without MISSION_ITEM_REACHED for
        it (MAVSDK counts an RTL tail as never reached), and the vehicle returns."""
        self.current = len(self.store) - 1
        self.mission_state = COMPLETE
        self.on_event("mission_complete", items=self.mission_count, ending="rtl")
        self.switch(Behaviour.RTL, "mission RTL item")
        return self._rtl_setpoint()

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
