"""A covert-relay mission read back: the slot schedule a vehicle would fly, decoded from the
items :func:`linksim.flight.mission_builder.build_mission` writes (layout in that module's
docstring). An item the decoder would skip is refused, never ignored."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from linksim.flight.geodesy import PlanFrame
from linksim.flight.mission_builder import (MAV_CMD_DO_CHANGE_SPEED, MAV_CMD_NAV_WAYPOINT, MAV_CMD_USER_1,
                                            MAV_CMD_USER_2, PHASE_FORWARD, PHASE_RECEIVE_AND_JAM,
                                            RELAY_MISSION_COMMANDS, MissionBuildError)
from linksim.mavproto.dialect import mavlink
from linksim.mavproto.local_frame import from_degE7


@dataclass(frozen=True)
class MissionSchedule:
    """What a mission carries back, decoded: the slot schedule a vehicle would fly.

    Positions are plan coordinates (x east, y north, m) through the plan frame; everything else is
    read from the USER_1 / USER_2 / DO_CHANGE_SPEED items. The fields are in the order
    ``import-qgc`` writes them.
    """

    alpha: float
    N1: int
    N2: int
    slot_lengths: tuple[float, float]  # (δ1, δ2), s
    altitude: float  # m above home
    waypoints: np.ndarray  # (N+1, 2) q[0..N], m
    speeds: np.ndarray  # (N,) commanded ground speed of segment n, m/s
    phases: np.ndarray  # (N,) 1 or 2
    P_S: np.ndarray  # (N1,) W
    P_R: np.ndarray  # (N2,) W
    P_J_max: float  # W
    runup_start: np.ndarray  # (2,) m

    def segment_durations(self) -> np.ndarray:
        """|q[n] - q[n-1]| / v_n: how long each segment takes at its commanded speed, s."""
        lengths = np.linalg.norm(np.diff(self.waypoints, axis=0), axis=1)
        return lengths / self.speeds


def _refuse_foreign_items(items) -> None:
    """MissionBuildError naming the first item whose command no covert-relay mission holds."""
    for it in items:
        if it.command not in RELAY_MISSION_COMMANDS:
            known = mavlink.enums["MAV_CMD"].get(it.command)
            name = f" ({known.name})" if known is not None else " (unknown to MAVLink)"
            raise MissionBuildError(f"item {it.seq}: command {it.command}{name} is not one a covert-relay "
                                    f"mission holds (NAV_TAKEOFF, NAV_WAYPOINT, DO_CHANGE_SPEED, USER_1, "
                                    f"USER_2, NAV_LAND)")


def _plan_point(frame: PlanFrame, it) -> np.ndarray:
    return frame.to_plan(from_degE7(it.x), from_degE7(it.y), it.z)


def _read_slots(items, frame: PlanFrame, q0) -> tuple[list, list, list, list]:
    """The schedule part of a mission (from its first USER_2 item on), in seq order: the waypoints
    q[0..N] (``q0`` first), the commanded speed of each segment, the USER_1 items in slot order
    and the USER_2 items."""
    q, speeds, slots, phase_items, speed = [q0], [], [], [], None
    for it in items:
        if it.command == MAV_CMD_USER_2:
            phase_items.append(it)
        elif it.command == MAV_CMD_USER_1:
            if int(it.param1) != len(speeds) + 1:
                raise MissionBuildError(f"item {it.seq}: USER_1 slot {int(it.param1)}, expected {len(speeds) + 1}")
            if int(it.param2) not in (PHASE_RECEIVE_AND_JAM, PHASE_FORWARD):
                raise MissionBuildError(f"item {it.seq}: USER_1 phase {int(it.param2)}, expected 1 or 2")
            slots.append(it)
        elif it.command == MAV_CMD_DO_CHANGE_SPEED:
            speed = it.param2
        elif it.command == MAV_CMD_NAV_WAYPOINT:
            if len(slots) != len(speeds) + 1 or speed is None:
                raise MissionBuildError(f"item {it.seq}: waypoint without its USER_1 / speed items")
            q.append(_plan_point(frame, it)[:2])
            speeds.append(speed)
    return q, speeds, slots, phase_items


def schedule_from_mission(items, frame: PlanFrame) -> MissionSchedule:
    """Decode a mission built by :func:`~linksim.flight.mission_builder.build_mission` (raises
    :class:`~linksim.flight.mission_builder.MissionBuildError`)."""
    items = sorted(items, key=lambda it: it.seq)
    cmds = [it.command for it in items]
    _refuse_foreign_items(items)
    if MAV_CMD_USER_2 not in cmds:
        raise MissionBuildError("mission has no MAV_CMD_USER_2 phase item: not a covert-relay mission")
    first_phase = cmds.index(MAV_CMD_USER_2)
    nav_before = [it for it in items[:first_phase] if it.command == MAV_CMD_NAV_WAYPOINT
                  and it.frame == mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT]
    if len(nav_before) < 2:
        raise MissionBuildError("mission lacks the run-up and q[0] waypoints before the first phase item")
    q, speeds, slots, phase_items = _read_slots(items[first_phase:], frame, _plan_point(frame, nav_before[-1])[:2])
    if len(phase_items) != 2:
        raise MissionBuildError(f"mission has {len(phase_items)} USER_2 phase items, expected 2")
    N1, N2 = int(phase_items[0].param4), int(phase_items[1].param4)
    if len(slots) != N1 + N2 or len(q) != N1 + N2 + 1:
        raise MissionBuildError(f"mission has {len(slots)} slots and {len(q)} waypoints for "
                                f"N1 = {N1}, N2 = {N2}")
    jam = [it for it in slots if int(it.param2) == PHASE_RECEIVE_AND_JAM]
    return MissionSchedule(
        waypoints=np.array(q), altitude=float(nav_before[-1].z), speeds=np.array(speeds, dtype=float),
        phases=np.array([int(it.param2) for it in slots]), P_S=np.array([it.param3 for it in jam], dtype=float),
        P_R=np.array([it.param4 for it in slots if int(it.param2) == PHASE_FORWARD], dtype=float),
        P_J_max=float(jam[-1].z if jam else 0.0), alpha=float(phase_items[0].z),
        slot_lengths=(float(phase_items[0].param3), float(phase_items[1].param3)),
        N1=N1, N2=N2, runup_start=np.asarray(_plan_point(frame, nav_before[-2])[:2]))
