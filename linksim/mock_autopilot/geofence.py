"""The mock's geofence and rally points: what each flavour stores, when a breach counts, what
the vehicle does about it, and where RTL goes.

**Stored** through the mission protocol (:mod:`.mission_server`, ``mission_type`` FENCE and RALLY;
items and geometry in :mod:`linksim.mavproto.fence`): polygon and circle zones, inclusion and
exclusion, and rally ("safe") points, on both flavours (PX4 calls rally points safe points and
stores them as MAV_MISSION_TYPE_RALLY too).

**Enabled** as the firmware enables it:

- PX4: an uploaded fence is always checked; ``GF_ACTION`` says what a breach does
  (0 none, 1 warning, 2 hold — the default —, 3 return, 5 land; 4, flight termination, is
  refused: PX4 keeps it behind a circuit breaker). Several inclusion zones: inside any one.
- ArduPilot (Copter): nothing is checked unless ``FENCE_ENABLE`` = 1 (default 0).
  ``FENCE_TYPE`` (bitmask, default 7) selects the maximum altitude ``FENCE_ALT_MAX`` above
  home (1, default 100 m), the circle ``FENCE_RADIUS`` around home (2, default 300 m) and the
  uploaded zones (4; inside every inclusion zone). ``FENCE_ACTION`` (default 1): 0 report only,
  1 RTL (land instead when more than 100 m outside, Copter's "give up" distance), 2 land,
  3 SmartRTL or RTL (RTL: the mock has no SmartRTL), 4 brake (BRAKE mode), 5 SmartRTL or land
  (land).

**Checked** at ``CHECK_RATE_HZ`` of simulated time while armed and in the air. A breach (the
vehicle outside by any amount) is latched until the vehicle is back inside; each new one is an
event ``failsafe_geofence_breach`` (a log line, a STATUSTEXT and a line of the events file),
a FENCE_STATUS message to every link, and the action's mode change; SYS_STATUS shows the
geofence "sensor" enabled while checked and unhealthy while breached (:mod:`.telemetry_streams`). Returning inside records
``geofence_cleared`` and another FENCE_STATUS.

**RTL destination** (:meth:`FenceService.rtl_destination`): PX4 (``RTL_TYPE`` 0, its default)
returns to the closest of home and the rally points; ArduPilot to the closest rally point, or
home if home is closer and either ``RALLY_INCL_HOME`` = 1 (default) or the closest rally point
is farther than ``RALLY_LIMIT_KM`` (default 0.3; 0 = no limit).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from linksim.mock_autopilot.mission_server import MissionKind, MissionStore
from linksim.mavproto import fence as fz
from linksim.mavproto.dialect import mavlink
from linksim.mavproto.local_frame import Origin, ned_from_global
from linksim.mavproto.modes import Behaviour, Flavor, ModeTable

CHECK_RATE_HZ = 10.0  # breach checks per simulated second
GIVE_UP_DISTANCE_M = 100.0  # ArduCopter lands instead of returning when this far outside

# ArduPilot FENCE_TYPE bits
FENCE_TYPE_ALT_MAX, FENCE_TYPE_CIRCLE, FENCE_TYPE_POLYGON = 1, 2, 4


class BreachAction(enum.Enum):
    """What a breach makes the vehicle do."""

    NONE = "none"  # not even reported (PX4 GF_ACTION 0)
    REPORT = "report"  # reported, no mode change
    HOLD = "hold"
    RTL = "rtl"
    LAND = "land"


#: The navigator behaviour a breach action that changes the mode switches to (HOLD stops in
#: place, braking on ArduPilot, instead).
BREACH_BEHAVIOUR = {BreachAction.RTL: Behaviour.RTL, BreachAction.LAND: Behaviour.LAND}


#: Each flavour's action parameter values (PX4 GF_ACTION, ArduPilot FENCE_ACTION).
ACTIONS = {
    Flavor.PX4: {0: BreachAction.NONE, 1: BreachAction.REPORT, 2: BreachAction.HOLD,
                 3: BreachAction.RTL, 5: BreachAction.LAND},
    Flavor.ARDUPILOT: {0: BreachAction.REPORT, 1: BreachAction.RTL, 2: BreachAction.LAND,
                       3: BreachAction.RTL, 4: BreachAction.HOLD, 5: BreachAction.LAND},
}


@dataclass
class FenceParameters:
    """Live fence and rally settings (parameters change them); defaults are each firmware's."""

    action_code: int  # PX4 GF_ACTION (2 = hold) / ArduPilot FENCE_ACTION (1 = RTL or land)
    enable: int = 0  # ArduPilot FENCE_ENABLE
    fence_type: int = FENCE_TYPE_ALT_MAX | FENCE_TYPE_CIRCLE | FENCE_TYPE_POLYGON  # ArduPilot FENCE_TYPE
    radius_m: float = 300.0  # ArduPilot FENCE_RADIUS
    alt_max_m: float = 100.0  # ArduPilot FENCE_ALT_MAX
    rally_include_home: int = 1  # ArduPilot RALLY_INCL_HOME
    rally_limit_km: float = 0.3  # ArduPilot RALLY_LIMIT_KM

    @classmethod
    def defaults(cls, flavor: Flavor) -> "FenceParameters":
        return cls(action_code=2 if flavor is Flavor.PX4 else 1)


@dataclass(frozen=True)
class Breach:
    """The fence state at one check: how far inside (positive) or outside, and what kind."""

    clearance_m: float
    breach_type: int  # FENCE_BREACH_*: BOUNDARY (3), MAXALT (2) or NONE (0)


class FenceService:
    """The stored fence and rally points of one mock, the breach watch and the RTL destination.

    ``nav`` is the :class:`~linksim.mock_autopilot.navigator.Navigator`, ``vehicle`` its vehicle,
    ``record(kind, **detail)`` the autopilot's event log, ``broadcast(msg)`` sends to every
    link and ``now_ms()`` gives the simulated ``time_boot_ms``.
    """

    def __init__(self, flavor: Flavor, origin: Origin, params: FenceParameters, vehicle, nav,
                 modes: ModeTable, *, record: Callable[..., None], broadcast: Callable[[object], None],
                 now_ms: Callable[[], int]):
        self.flavor, self.origin, self.params = Flavor(flavor), origin, params
        self.vehicle, self.nav, self.modes = vehicle, nav, modes
        self.record, self.broadcast, self.now_ms = record, broadcast, now_ms
        self.fence_store, self.rally_store = MissionStore(), MissionStore()
        self.fence = fz.Geofence()
        self._inclusion_rule = fz.INCLUSION_ANY if self.flavor is Flavor.PX4 else fz.INCLUSION_ALL
        self._local = self.fence.local(self._to_local, self._inclusion_rule)
        self._rally_ned: list[tuple[float, float]] = []
        self.breached = False
        self.breach_count = 0
        self.last_breach_time_ms = 0
        self._next_check = 0.0

    # ------------------------------------------------------------------ storage
    def _to_local(self, lat, lon):
        return ned_from_global(lat, lon, self.origin)

    def mission_kinds(self) -> dict[int, MissionKind]:
        """The FENCE and RALLY mission types this mock stores (:class:`~.mission_server.MissionKind`)."""
        return {fz.MISSION_TYPE_FENCE: MissionKind("fence", self.fence_store, fz.fence_item_result,
                                                   _list_result(fz.geofence_from_items), self._fence_replaced),
                fz.MISSION_TYPE_RALLY: MissionKind("rally", self.rally_store, fz.rally_item_result,
                                                   _list_result(fz.rally_points_from_items), self._rally_replaced)}

    def _fence_replaced(self) -> None:
        self.fence = fz.geofence_from_items(self.fence_store.items)
        self._local = self.fence.local(self._to_local, self._inclusion_rule)
        self.record("geofence_stored", polygons=len(self.fence.polygons), circles=len(self.fence.circles))

    def _rally_replaced(self) -> None:
        rally = fz.rally_points_from_items(self.rally_store.items)
        self._rally_ned = [tuple(map(float, self._to_local(p.lat, p.lon))) for p in rally]
        self.record("rally_stored", points=len(rally))

    # ------------------------------------------------------------------ breach watch
    @property
    def active(self) -> bool:
        """Whether breaches are checked at all (the enable rules of the module docstring)."""
        if self.flavor is Flavor.PX4:
            return not self.fence.empty and self.params.action_code != 0
        return bool(self.params.enable) and self.params.fence_type & (
            FENCE_TYPE_ALT_MAX | FENCE_TYPE_CIRCLE | (FENCE_TYPE_POLYGON if not self.fence.empty else 0)) != 0

    def state(self) -> Breach:
        """The fence state at the vehicle's position now."""
        v = self.vehicle
        candidates: list[tuple[float, int]] = []
        uploaded = self.flavor is Flavor.PX4 or self.params.fence_type & FENCE_TYPE_POLYGON
        if uploaded and not self._local.empty:
            candidates.append((float(self._local.clearance([[v.north, v.east]])[0]),
                               mavlink.FENCE_BREACH_BOUNDARY))
        if self.flavor is Flavor.ARDUPILOT:
            hn, he, _ = self.nav.home
            if self.params.fence_type & FENCE_TYPE_CIRCLE:
                candidates.append((self.params.radius_m - math.hypot(v.north - hn, v.east - he),
                                   mavlink.FENCE_BREACH_BOUNDARY))
            if self.params.fence_type & FENCE_TYPE_ALT_MAX:
                candidates.append((self.params.alt_max_m + v.down, mavlink.FENCE_BREACH_MAXALT))
        if not candidates:
            return Breach(math.inf, mavlink.FENCE_BREACH_NONE)
        clearance, kind = min(candidates)
        return Breach(clearance, kind if clearance < 0 else mavlink.FENCE_BREACH_NONE)

    def check(self) -> None:
        """Called every physics step: check at CHECK_RATE_HZ while armed in the air."""
        v = self.vehicle
        if v.t + 1e-9 < self._next_check:
            return
        self._next_check = v.t + 1.0 / CHECK_RATE_HZ
        if not (self.active and v.armed and not v.landed):
            return
        state = self.state()
        if state.clearance_m < 0 and not self.breached:
            self._on_breach(state)
        elif state.clearance_m >= 0 and self.breached:
            self.breached = False
            self.record("geofence_cleared", clearance_m=round(state.clearance_m, 3))
            self.broadcast(self.fence_status(mavlink.FENCE_BREACH_NONE))

    def _on_breach(self, state: Breach) -> None:
        self.breached = True
        self.breach_count += 1
        self.last_breach_time_ms = self.now_ms()
        action = ACTIONS[self.flavor].get(int(self.params.action_code), BreachAction.REPORT)
        if action is BreachAction.RTL and self.flavor is Flavor.ARDUPILOT \
                and -state.clearance_m > GIVE_UP_DISTANCE_M:
            action = BreachAction.LAND
        if action is BreachAction.NONE:
            return
        self.broadcast(self.fence_status(state.breach_type))
        if action is not BreachAction.REPORT and self.nav.mode.behaviour is Behaviour.LAND:
            # a landing is not turned into a hold or a return (ArduCopter changes no mode on a
            # breach while landing): a vehicle set down at the fence edge in gusts would
            # otherwise be stopped again at every re-entry and never land
            self.record("geofence_breach_while_landing", outside_m=round(-state.clearance_m, 3),
                        breach_type=int(state.breach_type), count=self.breach_count)
            return
        self.record("failsafe_geofence_breach", action=action.value, outside_m=round(-state.clearance_m, 3),
                    breach_type=int(state.breach_type), count=self.breach_count, mode=self.nav.mode.name)
        if action is BreachAction.REPORT:
            return
        if action is BreachAction.HOLD:
            brake = self.modes.modes["BRAKE"] if self.flavor is Flavor.ARDUPILOT else None
            self.nav.stop_here("failsafe: geofence breach", brake)
        else:
            self.nav.switch(BREACH_BEHAVIOUR[action], "failsafe: geofence breach")

    def fence_status(self, breach_type: int):
        """FENCE_STATUS as ArduPilot sends it (PX4 reports breaches by STATUSTEXT only; the mock
        sends both for both flavours)."""
        return mavlink.MAVLink_fence_status_message(
            int(self.breached), self.breach_count, breach_type, self.last_breach_time_ms,
            mavlink.FENCE_MITIGATE_UNKNOWN)

    # ------------------------------------------------------------------ RTL
    def rtl_destination(self, north: float, east: float) -> tuple[float, float, int | None]:
        """Where RTL from ``north, east`` goes: (north, east, rally index or None for home)."""
        hn, he, _ = self.nav.home
        if not self._rally_ned:
            return hn, he, None
        dists = [math.hypot(n - north, e - east) for n, e in self._rally_ned]
        k = int(np.argmin(dists))
        d_home = math.hypot(hn - north, he - east)
        closer_home = d_home < dists[k]
        if self.flavor is Flavor.PX4:
            use_home = closer_home
        else:
            limit = self.params.rally_limit_km * 1000.0
            use_home = closer_home and (bool(self.params.rally_include_home) or 0 < limit < dists[k])
        if use_home:
            return hn, he, None
        return self._rally_ned[k][0], self._rally_ned[k][1], k


def _list_result(decode) -> Callable[[list], int]:
    """A whole-list validator from a decoder that raises :class:`~linksim.mavproto.fence.FenceError`."""
    def validate(items) -> int:
        try:
            decode(items)
        except fz.FenceError as err:
            return err.result
        return mavlink.MAV_MISSION_ACCEPTED
    return validate
