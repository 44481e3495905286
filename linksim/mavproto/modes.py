"""Flight modes: what the vehicle does (:class:`Behaviour`) and how each flavour spells it.

PX4 packs its mode into HEARTBEAT.custom_mode as ``main << 16 | sub << 24`` (main: MANUAL 1,
ALTCTL 2, POSCTL 3, AUTO 4, ACRO 5, OFFBOARD 6, STABILIZED 7; AUTO sub-modes: READY 1,
TAKEOFF 2, LOITER 3, MISSION 4, RTL 5, LAND 6). ArduCopter uses a plain mode number (STABILIZE 0,
ALT_HOLD 2, AUTO 3, GUIDED 4, LOITER 5, RTL 6, LAND 9, POSHOLD 16, BRAKE 17). These are the
firmware's real encodings, so MAVSDK, QGroundControl and pymavlink name the modes correctly.

The mock has no RC input: modes that need a pilot's sticks (PX4 MANUAL/ACRO/STABILIZED,
ArduCopter ACRO and the like) are refused; the position-holding pilot modes (PX4 POSCTL/ALTCTL,
ArduCopter STABILIZE/ALT_HOLD/LOITER/POSHOLD/BRAKE) behave as a position hold, which is what a
multicopter does with centred sticks.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from linksim.mavproto.dialect import mavlink


class Behaviour(enum.Enum):
    """What the navigator does in a mode."""

    HOLD = "hold"  # hold position (in the air) / stay put (on the ground)
    MISSION = "mission"  # execute the uploaded mission
    RTL = "rtl"  # return to home at the RTL altitude and land
    LAND = "land"  # descend and land where it is
    TAKEOFF = "takeoff"  # climb to the takeoff altitude and hold
    GUIDED = "guided"  # follow streamed setpoints (PX4 OFFBOARD, ArduCopter GUIDED)


class Flavor(str, enum.Enum):
    PX4 = "px4"
    ARDUPILOT = "ardupilot"

    @property
    def autopilot(self) -> int:
        """HEARTBEAT.autopilot for this flavour."""
        if self is Flavor.PX4:
            return mavlink.MAV_AUTOPILOT_PX4
        return mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA


_AUTO = mavlink.MAV_MODE_FLAG_AUTO_ENABLED | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED | \
    mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
_GUIDED = mavlink.MAV_MODE_FLAG_GUIDED_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
_PILOT = mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED


@dataclass(frozen=True)
class Mode:
    """One flavour mode: its name, HEARTBEAT custom_mode, behaviour and base_mode flags."""

    name: str
    custom_mode: int
    behaviour: Behaviour
    base_flags: int


def px4_custom_mode(main: int, sub: int = 0) -> int:
    """PX4's custom_mode word for a main mode and AUTO sub-mode."""
    return (int(main) << 16) | (int(sub) << 24)


PX4_MODES = {m.name: m for m in (
    Mode("ALTCTL", px4_custom_mode(2), Behaviour.HOLD, _PILOT),
    Mode("POSCTL", px4_custom_mode(3), Behaviour.HOLD, _PILOT | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED),
    Mode("AUTO_TAKEOFF", px4_custom_mode(4, 2), Behaviour.TAKEOFF, _AUTO),
    Mode("AUTO_LOITER", px4_custom_mode(4, 3), Behaviour.HOLD, _AUTO),
    Mode("AUTO_MISSION", px4_custom_mode(4, 4), Behaviour.MISSION, _AUTO),
    Mode("AUTO_RTL", px4_custom_mode(4, 5), Behaviour.RTL, _AUTO),
    Mode("AUTO_LAND", px4_custom_mode(4, 6), Behaviour.LAND, _AUTO),
    Mode("OFFBOARD", px4_custom_mode(6), Behaviour.GUIDED, _GUIDED),
)}

ARDUCOPTER_MODES = {m.name: m for m in (
    Mode("STABILIZE", 0, Behaviour.HOLD, _PILOT),
    Mode("ALT_HOLD", 2, Behaviour.HOLD, _PILOT),
    Mode("AUTO", 3, Behaviour.MISSION, _AUTO),
    Mode("GUIDED", 4, Behaviour.GUIDED, _GUIDED),
    Mode("LOITER", 5, Behaviour.HOLD, _PILOT),
    Mode("RTL", 6, Behaviour.RTL, _AUTO),
    Mode("LAND", 9, Behaviour.LAND, _AUTO),
    Mode("POSHOLD", 16, Behaviour.HOLD, _PILOT),
    Mode("BRAKE", 17, Behaviour.HOLD, _GUIDED),
)}


def _small_int(x: float) -> int:
    """A command parameter as a mode number: NaN, infinities and out-of-range values -> 0."""
    return int(x) if x == x and -1 < x < 2**24 else 0


class ModeTable:
    """The modes of one flavour and the conversions between MAVLink requests and modes."""

    def __init__(self, flavor: Flavor):
        self.flavor = Flavor(flavor)
        self.modes = PX4_MODES if self.flavor is Flavor.PX4 else ARDUCOPTER_MODES
        self._by_custom = {m.custom_mode: m for m in self.modes.values()}

    # The mode the vehicle boots in, and the modes the navigator switches to by itself.
    @property
    def boot(self) -> Mode:
        return self.modes["AUTO_LOITER" if self.flavor is Flavor.PX4 else "STABILIZE"]

    def for_behaviour(self, behaviour: Behaviour) -> Mode:
        """The mode a failsafe or the navigator selects for ``behaviour``."""
        names = {
            Flavor.PX4: {Behaviour.HOLD: "AUTO_LOITER", Behaviour.MISSION: "AUTO_MISSION",
                         Behaviour.RTL: "AUTO_RTL", Behaviour.LAND: "AUTO_LAND",
                         Behaviour.TAKEOFF: "AUTO_TAKEOFF", Behaviour.GUIDED: "OFFBOARD"},
            Flavor.ARDUPILOT: {Behaviour.HOLD: "LOITER", Behaviour.MISSION: "AUTO",
                               Behaviour.RTL: "RTL", Behaviour.LAND: "LAND",
                               Behaviour.TAKEOFF: "GUIDED", Behaviour.GUIDED: "GUIDED"},
        }[self.flavor]
        return self.modes[names[behaviour]]

    def from_custom_mode(self, custom_mode: int) -> Mode | None:
        """The mode a HEARTBEAT/SET_MODE custom_mode word names, or None if unsupported."""
        return self._by_custom.get(int(custom_mode))

    def from_do_set_mode(self, base_mode: float, custom_main: float, custom_sub: float) -> Mode | None:
        """Decode MAV_CMD_DO_SET_MODE (param1 base mode, param2 custom main, param3 custom sub)."""
        base, main, sub = _small_int(base_mode), _small_int(custom_main), _small_int(custom_sub)
        if base & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            if self.flavor is Flavor.ARDUPILOT:
                return self.from_custom_mode(main)
            if main == 4 and sub == 0:  # PX4 treats AUTO without a sub-mode as MISSION
                sub = 4
            return self.from_custom_mode(px4_custom_mode(main, sub if main == 4 else 0))
        # Standard base-mode requests, as PX4 maps them.
        if base & mavlink.MAV_MODE_FLAG_AUTO_ENABLED:
            return self.for_behaviour(Behaviour.MISSION)
        if base & mavlink.MAV_MODE_FLAG_GUIDED_ENABLED:
            return self.for_behaviour(Behaviour.HOLD)
        return None

    def base_mode(self, mode: Mode, armed: bool) -> int:
        """HEARTBEAT.base_mode for ``mode`` and the arm state."""
        flags = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mode.base_flags
        if armed:
            flags |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        return flags


def do_set_mode_params(flavor: Flavor, behaviour: Behaviour) -> tuple[int, int, int]:
    """MAV_CMD_DO_SET_MODE param1..3 (base mode, custom main, custom sub) that put a ``flavor``
    vehicle in the mode it uses for ``behaviour``: the inverse of
    :meth:`ModeTable.from_do_set_mode`."""
    table = ModeTable(flavor)
    custom = table.for_behaviour(behaviour).custom_mode
    base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if table.flavor is Flavor.ARDUPILOT:
        return base, custom, 0
    return base, (custom >> 16) & 0xFF, (custom >> 24) & 0xFF
