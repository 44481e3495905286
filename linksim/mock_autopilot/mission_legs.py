"""Flying one navigation item of a mission: where it goes (:func:`item_target`), and the
setpoint of each physics step until it completes (:class:`MissionLeg`).

Items (:mod:`linksim.mavproto.mission_items`): NAV_WAYPOINT (hold time param1 s, acceptance
radius param2 m or NAV_ACC_RAD; a fly-through waypoint also counts as reached once the vehicle
has passed the plane through it normal to the leg), NAV_TAKEOFF, NAV_LAND, NAV_LOITER_TIME,
NAV_LOITER_UNLIM and NAV_DELAY. A leg started on the ground first climbs to its altitude (PX4's
mission takeoff). NAV_RETURN_TO_LAUNCH is the navigator's: it ends the mission in RTL.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from linksim.mavproto import mission_items as mi
from linksim.mavproto.dialect import mavlink
from linksim.mavproto.local_frame import Origin, ned_from_global
from linksim.mock_autopilot.vehicle import Setpoint, Vehicle

if TYPE_CHECKING:
    from linksim.mock_autopilot.navigator import NavParameters

#: Items that never start with the mission's own takeoff climb.
NO_MISSION_TAKEOFF = (mi.NAV_TAKEOFF, mi.NAV_LAND, mi.NAV_RETURN_TO_LAUNCH)


def item_target(item: mi.MissionItem, origin: Origin) -> tuple[float | None, float | None, float | None]:
    """NED target (m from ``origin``) of a positioned item; None where the item keeps the
    current value (NaN, or lat/lon both 0)."""
    north = east = down = None
    if item.frame in mi.GLOBAL_FRAMES:
        lat, lon = item.x_float(), item.y_float()
        if math.isfinite(lat) and math.isfinite(lon) and not (item.x_int() == 0 and item.y_int() == 0):
            north, east = ned_from_global(lat, lon, origin)
        if math.isfinite(item.z):
            down = -(item.z - origin.alt) if item.frame in mi.GLOBAL_FRAMES_AMSL else -item.z
    elif item.frame in mi.LOCAL_FRAMES:
        north, east = item.x_float(), item.y_float()
        if math.isfinite(item.z):
            down = item.z
    elif item.frame == mavlink.MAV_FRAME_MISSION and math.isfinite(item.z) and item.command == mi.NAV_TAKEOFF:
        down = -item.z
    return north, east, down


def descent_setpoint(v: Vehicle, north: float, east: float, cruise_speed: float) -> Setpoint:
    """Descend over (north, east): the descent rate, then the landing speed near the ground."""
    lim = v.limits
    rate = lim.land_speed if -v.down <= lim.land_slow_alt else lim.descent_rate
    return Setpoint("goto", north, east, None, vd=rate, speed=cruise_speed, stop=True)


@dataclass
class MissionLeg:
    """The navigation item being flown. ``target`` NED (None for RTL); ``leg_start`` where the
    leg began (north, east); ``hold_until`` the simulated time a hold ends (None: not holding);
    ``last_nav``: no navigation item follows; ``takeoff_point``: the mission's own takeoff
    climb still to do (None: none)."""

    item: mi.MissionItem
    target: tuple | None
    leg_start: tuple
    hold_until: float | None = None
    last_nav: bool = False
    takeoff_point: tuple | None = None

    @classmethod
    def start(cls, item: mi.MissionItem, v: Vehicle, origin: Origin, takeoff_alt: float,
              last_nav: bool) -> "MissionLeg":
        """The leg from the vehicle's state now; ``takeoff_alt`` m above home is the climb of a
        takeoff without an altitude."""
        n, e, d = item_target(item, origin)
        leg = cls(item, None, (v.north, v.east), last_nav=last_nav)
        if item.command == mi.NAV_TAKEOFF:
            leg.target = (v.north, v.east, d if d is not None and d < -0.5 else -takeoff_alt)
        elif item.command == mi.NAV_DELAY:
            leg.target = (v.north, v.east, v.down)
            leg.hold_until = v.t + item.param1
        elif item.command != mi.NAV_RETURN_TO_LAUNCH:
            leg.target = (v.north if n is None else n, v.east if e is None else e, v.down if d is None else d)
        # Started on the ground: climb first (PX4's mission takeoff), then fly the leg.
        if v.landed and item.command not in NO_MISSION_TAKEOFF and leg.target is not None:
            alt_d = leg.target[2] if leg.target[2] < -0.5 else -takeoff_alt
            leg.target = (leg.target[0], leg.target[1], alt_d)
            leg.takeoff_point = (v.north, v.east, alt_d)
        return leg

    def setpoint(self, v: Vehicle, p: NavParameters) -> Setpoint | None:
        """The setpoint towards the item, or None once the item completed."""
        climb = p.mission_climb_rate
        cmd = self.item.command
        tn, te, td = self.target
        if self.takeoff_point is not None:
            if abs(v.down - self.takeoff_point[2]) >= p.alt_acceptance:
                n0, e0, d0 = self.takeoff_point
                return Setpoint("goto", n0, e0, d0, speed=0.0, climb_rate=climb)
            self.takeoff_point = None
            self.leg_start = (v.north, v.east)
        if cmd == mi.NAV_TAKEOFF:
            if abs(v.down - td) < p.alt_acceptance:
                return None
            return Setpoint("goto", tn, te, td, speed=0.0, climb_rate=climb)
        if cmd == mi.NAV_LAND:
            dist = math.hypot(tn - v.north, te - v.east)
            if dist > p.acceptance_radius and not v.landed:
                return Setpoint("goto", tn, te, v.down, speed=p.cruise_speed, stop=True)
            if v.landed:
                return None
            return descent_setpoint(v, tn, te, p.cruise_speed)
        if cmd == mi.NAV_DELAY:
            if v.t >= self.hold_until:
                return None
            return Setpoint("goto", tn, te, td, speed=v.limits.v_max, stop=True)
        return self._waypoint_setpoint(v, p)

    def _waypoint_setpoint(self, v: Vehicle, p: NavParameters) -> Setpoint | None:
        """NAV_WAYPOINT, NAV_LOITER_TIME, NAV_LOITER_UNLIM: fly to the target, hold, complete."""
        item, cmd = self.item, self.item.command
        tn, te, td = self.target
        hold = item.param1 if cmd in (mi.NAV_WAYPOINT, mi.NAV_LOITER_TIME) and math.isfinite(item.param1) else 0.0
        stop = cmd != mi.NAV_WAYPOINT or hold > 0 or self.last_nav
        if self.hold_until is None:
            radius = item.param2 if cmd == mi.NAV_WAYPOINT and math.isfinite(item.param2) and item.param2 > 0 \
                else p.acceptance_radius
            dn, de = tn - v.north, te - v.east
            close = math.hypot(dn, de) <= radius
            ln, le = tn - self.leg_start[0], te - self.leg_start[1]
            passed = not stop and (ln * dn + le * de) <= 0.0 and (ln or le)
            if (close or passed) and abs(v.down - td) < p.alt_acceptance:
                if cmd == mi.NAV_LOITER_UNLIM:
                    self.hold_until = math.inf
                elif hold > 0:
                    self.hold_until = v.t + hold
                else:
                    return None
        elif v.t >= self.hold_until:
            return None
        return Setpoint("goto", tn, te, td, speed=p.cruise_speed, stop=stop,
                        climb_rate=p.mission_climb_rate, descent_rate=p.mission_descent_rate)
