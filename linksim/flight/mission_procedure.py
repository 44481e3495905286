"""The ``mission`` procedure (:mod:`linksim.flight.procedures`).

The vehicle flies the mission (NAV_TAKEOFF to H, the run-up, the slots, NAV_LAND).
The schedule clock t0 is the passage of q_I on the estimated track (refining the
MISSION_ITEM_REACHED of the q[0] waypoint). The vehicle reports each executed USER_1/USER_2
item (``NAMED_VALUE_INT "MIS_EXEC"`` with its seq, or MISSION_ITEM_REACHED), which gives the
time each slot's powers took effect.
"""

from __future__ import annotations

from linksim.flight.bridge import MavlinkBridge
from linksim.flight.bridge.connection import BridgeError
from linksim.flight.mission_builder import MissionLayout
from linksim.flight.procedures import BreachResponse, FlownSchedule, flight_deadlines, wait_landed_and_disarmed
from linksim.mavproto.dialect import mavlink

#: NAMED_VALUE_INT names of our mock's item reports (value = seq): an immediate item executed,
#: a navigation item completed. The execution report is also sent as a STATUSTEXT
#: ``"MIS_EXEC seq=S cmd=C t=T"``.
EXECUTION_REPORT, COMPLETION_REPORT = "MIS_EXEC", "MIS_REACH"
#: Mission states (MISSION_CURRENT.mission_state) a vehicle may land in after a flown mission.
LANDED_MISSION_STATES = (mavlink.MISSION_STATE_UNKNOWN, mavlink.MISSION_STATE_COMPLETE)


def _text(value) -> str:
    """A MAVLink char[] field as text (pymavlink gives bytes or str)."""
    return value.decode("ascii", "replace") if isinstance(value, bytes) else str(value)


def is_execution_report(text: str) -> bool:
    """Whether a STATUSTEXT is an item execution report (which the document lists apart)."""
    return str(text).startswith(EXECUTION_REPORT)


def execution_statustext(text: str) -> tuple[int, float] | None:
    """(seq, vehicle time s) of a STATUSTEXT ``"MIS_EXEC seq=S cmd=C t=T"``; None for any other
    text or a malformed report."""
    if not text.startswith(EXECUTION_REPORT + " "):
        return None
    fields = dict(part.split("=", 1) for part in text.split()[1:] if "=" in part)
    try:
        return int(fields["seq"]), float(fields["t"])
    except (KeyError, ValueError):
        return None


class ExecutedRecorder:
    """Collects the vehicle's reports of executed immediate mission items: NAMED_VALUE_INT
    "MIS_EXEC" (value = seq, time_boot_ms) and, should that datagram be lost, the STATUSTEXT
    sent with it; and of completed items (NAMED_VALUE_INT "MIS_REACH")."""

    def __init__(self):
        self.executed: dict[int, float] = {}
        self.reached: dict[int, float] = {}

    def __call__(self, msg) -> None:
        mtype = msg.get_type()
        if mtype == "NAMED_VALUE_INT":
            reports = {EXECUTION_REPORT: self.executed, COMPLETION_REPORT: self.reached}
            found = reports.get(_text(msg.name).rstrip("\x00"))
            if found is not None:
                found.setdefault(int(msg.value), msg.time_boot_ms / 1000.0)
        elif mtype == "STATUSTEXT":
            report = execution_statustext(_text(msg.text))
            if report is not None:
                self.executed.setdefault(*report)


def _q_I_reached(bridge: MavlinkBridge, layout: MissionLayout, executed: ExecutedRecorder,
                 breached: bool) -> float:
    """Vehicle time the vehicle reported reaching q_I: MIS_REACH (vehicle time), else
    MISSION_ITEM_REACHED (time of reception), else the execution of the phase-1 USER_2 item right
    after it (any one may be lost)."""
    q0_seq = layout.waypoint_seq[0]
    hints = [executed.reached.get(q0_seq)]
    hints += [t for t, seq in bridge.telemetry.reached if seq == q0_seq][:1]
    hints.append(executed.executed.get(layout.phase_seq[0]))
    reached = [t for t in hints if t is not None]
    if reached:
        return reached[0]
    if breached:
        # a breach stopped the flight before q_I: no schedule was flown (every slot check
        # finds no telemetry over it), and the geofence check still has the whole flight
        return bridge.now()
    raise BridgeError(f"the vehicle never reported reaching q_I (mission item {q0_seq})")


def _executed_commands(bridge: MavlinkBridge, layout: MissionLayout, executed: ExecutedRecorder) -> list[dict]:
    """The phase and slot items by seq, with when (and by which report) the vehicle executed them."""
    by_seq = dict(executed.executed)
    reached_at = {seq: t for t, seq in bridge.telemetry.reached}
    commands = []
    for seq in sorted(list(layout.phase_seq) + list(layout.slot_seq)):
        it = layout.items[seq]  # a built mission's seq is its index
        commands.append({"seq": seq, "command": it.command, "params": [it.param1, it.param2, it.param3,
                                                                       it.param4, it.x, it.y, it.z],
                         "vehicle_time": by_seq.get(seq, reached_at.get(seq)),
                         "reported_by": EXECUTION_REPORT if seq in by_seq else
                         ("MISSION_ITEM_REACHED" if seq in reached_at else None)})
    return commands


def fly_mission(bridge: MavlinkBridge, layout: MissionLayout, settings, check=None) -> FlownSchedule:
    """Arm and fly the uploaded mission to the end; what the vehicle reported of the schedule."""
    executed = ExecutedRecorder()
    bridge.add_listener(executed)
    response = BreachResponse(bridge, check)
    try:
        bridge.arm()
        bridge.set_mode("mission")
        deadlines = flight_deadlines(bridge, settings)
        wait_landed_and_disarmed(bridge, settings, deadlines, "the mission", response)
        t0_hint = _q_I_reached(bridge, layout, executed, response.breached)
        if bridge.mission_state not in (None, *LANDED_MISSION_STATES) and not response.breached:
            raise BridgeError(f"the vehicle landed with the mission in state {bridge.mission_state}, "
                              f"not COMPLETE")
    finally:
        bridge.remove_listener(executed)
    return FlownSchedule(t0=None, t0_hint=t0_hint, t0_source="passage of q_I on the estimated track",
                         commands=_executed_commands(bridge, layout, executed))
