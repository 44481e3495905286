"""Flying a plan: the two procedures (timed mission, offboard setpoints) over a
:class:`~linksim.flight.bridge.MavlinkBridge`, and what they hand to the verification.

Both procedures: wait for the autopilot, set the telemetry rates, read HOME_POSITION (the
plan's q_I must be the vehicle's home, within ``tolerances.endpoint_m``), upload the timed
mission of :mod:`linksim.flight.mission_builder` and verify it by download, item by item (a
mission that differs is not flown), arm, fly, land, wait for the disarm.

- ``mission``: the vehicle flies the mission (NAV_TAKEOFF to H, the run-up, the slots, NAV_LAND).
  The schedule clock t0 is the passage of q_I on the estimated track (refining the
  MISSION_ITEM_REACHED of the q[0] waypoint). The vehicle reports each executed USER_1/USER_2
  item (``NAMED_VALUE_INT "MIS_EXEC"`` with its seq, or MISSION_ITEM_REACHED), which gives the
  time each slot's powers took effect.
- ``offboard``: NAV_TAKEOFF to H as a command, then SET_POSITION_TARGET_GLOBAL_INT setpoints
  (position + velocity feed-forward) at ``setpoint_hz`` of the vehicle's clock along a
  reference: transit to the run-up point at ``transit_speed``, a hold, the run-up, the plan's
  slots — the plan's own path where it has no velocity jump (straight at constant speed), otherwise the closest feasible
  reference of :func:`~linksim.flight.reference.shape_reference` — and a hold at q_F until the
  vehicle rests there; then NAV_LAND.
  Each setpoint targets the reference half a period ahead (the vehicle holds it until the next
  one). The schedule clock t0 is the bridge's: the instant its reference passes q_I. At each
  slot start the bridge sends the USER_1 (and at a phase start USER_2) layout as COMMAND_LONG.

**Operating-area fence** (``settings.geofence``, default on): after the mission, the inclusion
polygon of :func:`linksim.flight.operating_area.flight_operating_area` is uploaded with ``mission_type`` FENCE and
verified by download; on ArduPilot the bridge sets ``FENCE_TYPE`` 4 (the uploaded zones only:
the default 300 m circle around home would cut plans that reach farther) and ``FENCE_ENABLE``
1, leaving ``FENCE_ACTION`` as the vehicle has it; PX4 checks an uploaded fence by itself
(``GF_ACTION``). When the vehicle reports a breach (FENCE_STATUS) the bridge stops flying the
plan and lets the vehicle's own action happen; a vehicle still holding (or in OFFBOARD/GUIDED,
or its mission) ``BREACH_GRACE_S`` of its time later is told to land.

The vehicle's position record for the Kalman filter is GPS_RAW_INT (the raw, noisy fixes: a
ground station's independent view, not the autopilot's own estimate), deduplicated by fix time,
or GLOBAL_POSITION_INT when ``position_source`` says so.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from linksim.flight.bridge import BridgeError, MavlinkBridge
from linksim.flight.mission_builder import (
    MAV_CMD_USER_1,
    MAV_CMD_USER_2,
    MissionLayout,
    build_mission,
    compare_missions,
    phase_command_params,
    reference_state,
    slot_command_params,
)
from linksim.flight.operating_area import OperatingArea, flight_operating_area
from linksim.mavproto.dialect import mavlink
from linksim.mavproto.fence import MISSION_TYPE_FENCE, fence_items
from linksim.mavproto.modes import Behaviour

#: Vehicle seconds the bridge leaves a vehicle after a fence breach before it asks a vehicle that
#: is merely holding (or still flying the plan) to land.
BREACH_GRACE_S = 3.0

@dataclass
class FlightRecord:
    """What one flight produced, before estimation and verification."""

    flavor: str
    system_id: int
    home: tuple[float, float, float]  # lat deg, lon deg, alt m AMSL
    layout: MissionLayout
    upload_s: float
    download_s: float
    differences: list
    mode: str
    t0: float | None  # schedule start on the vehicle clock, s (mission mode: refined later)
    t0_source: str
    t0_hint: float | None  # mission mode: vehicle time of MISSION_ITEM_REACHED(q[0])
    slot_commands: list = field(default_factory=list)
    command_acks: dict = field(default_factory=dict)  # offboard: answers to the USER_1/2 commands
    gps: list = field(default_factory=list)  # (t, lat, lon, alt AMSL)
    sim_start: float = 0.0
    sim_end: float = 0.0
    clock_rate: float = 1.0
    landing: tuple | None = None  # (lat, lon, rel alt) after touchdown
    fence: "FenceUpload | None" = None  # the operating-area fence as uploaded
    fence_breaches: list = field(default_factory=list)  # (t, count, breach_type) FENCE_STATUS reports


class _GpsRecorder:
    """Collects GPS_RAW_INT fixes (one per fix time) through a bridge message hook."""

    def __init__(self):
        self.fixes: list[tuple[float, float, float, float]] = []
        self._last_t = None

    def __call__(self, msg) -> None:
        if msg.get_type() != "GPS_RAW_INT" or msg.fix_type < 3:
            return
        t = msg.time_usec / 1e6
        if t == self._last_t:
            return
        self._last_t = t
        self.fixes.append((t, msg.lat * 1e-7, msg.lon * 1e-7, msg.alt / 1000.0))


class _ExecutedRecorder:
    """Collects the vehicle's reports of executed immediate mission items: NAMED_VALUE_INT
    "MIS_EXEC" (value = seq, time_boot_ms) and, should that datagram be lost, the STATUSTEXT
    "MIS_EXEC seq=S cmd=C t=T" sent with it."""

    def __init__(self):
        self.executed: dict[int, float] = {}
        self.reached: dict[int, float] = {}  # NAMED_VALUE_INT "MIS_REACH" (completed items)

    def __call__(self, msg) -> None:
        mtype = msg.get_type()
        if mtype == "NAMED_VALUE_INT":
            name = msg.name.decode("ascii", "replace") if isinstance(msg.name, bytes) else str(msg.name)
            name = name.rstrip("\x00")
            if name == "MIS_EXEC":
                self.executed.setdefault(int(msg.value), msg.time_boot_ms / 1000.0)
            elif name == "MIS_REACH":
                self.reached.setdefault(int(msg.value), msg.time_boot_ms / 1000.0)
        elif mtype == "STATUSTEXT":
            text = msg.text.decode("ascii", "replace") if isinstance(msg.text, bytes) else str(msg.text)
            fields = dict(part.split("=", 1) for part in text.split()[1:] if "=" in part) \
                if text.startswith("MIS_EXEC ") else {}
            try:
                self.executed.setdefault(int(fields["seq"]), float(fields["t"]))
            except (KeyError, ValueError):
                pass


def _home_distance(frame, home, q_I) -> float:
    xy = frame.to_plan(home[0], home[1], 0.0)[:2]
    return float(np.linalg.norm(xy - np.asarray(q_I, dtype=float)))


def flight_mission(profile, frame, settings, *, home_item: bool) -> MissionLayout:
    """The timed mission a flight with ``settings`` uploads (``home_item``: ArduPilot's seq-0
    home); the file exports write the same items."""
    return build_mission(profile, frame, home_item=home_item, transit_speed=settings.transit_speed,
                         runup_hold_s=settings.runup_hold_s, acceptance_radius_m=settings.acceptance_radius_m)


def prepare(bridge: MavlinkBridge, profile, frame, settings, q_I) -> tuple:
    """Connect, set rates, read home, build + upload + verify the mission.

    Returns (layout, upload_s, download_s, differences, home).
    """
    bridge.connect(settings.connect_timeout_s)
    rates = {mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: settings.telemetry_hz,
             mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: settings.telemetry_hz,
             mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: 5.0,
             mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0,
             mavlink.MAVLINK_MSG_ID_MISSION_CURRENT: 5.0}
    for msg_id, hz in rates.items():
        bridge.set_message_interval(msg_id, hz)
    # streams the flight does not read only cost the bridge time (K times more at speed-up K)
    for msg_id in (mavlink.MAVLINK_MSG_ID_ATTITUDE, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED):
        bridge.disable_stream(msg_id)
    home = bridge.request_home(settings.command_timeout_s)
    dist = _home_distance(frame, home, q_I)
    if dist > settings.tolerances.endpoint_m:
        raise BridgeError(f"the vehicle's home is {dist:.1f} m from the plan's q_I: pass --origin so "
                          f"that q_I lies at the vehicle's home")
    layout = flight_mission(profile, frame, settings, home_item=bridge.flavor == "ardupilot")
    upload_s = bridge.upload_mission(layout.items)
    received, download_s = bridge.download_mission()
    differences = compare_missions(layout.items, received, skip_seq=(0,) if layout.home_item else ())
    return layout, upload_s, download_s, differences, home


@dataclass
class FenceUpload:
    """The operating-area fence as uploaded: the area, its items, how long the upload took, how
    the downloaded fence differs (empty: verified) and the parameters the bridge set."""

    area: OperatingArea
    items: list
    upload_s: float
    differences: list
    params: dict


def prepare_fence(bridge: MavlinkBridge, profile, frame, settings) -> FenceUpload | None:
    """Upload, verify and (ArduPilot) enable the operating-area fence; None when disabled."""
    if not settings.geofence:
        return None
    area = flight_operating_area(profile, frame, settings)
    items = fence_items(area.geofence)
    upload_s = bridge.upload_mission(items, mission_type=MISSION_TYPE_FENCE)
    received, _ = bridge.download_mission(mission_type=MISSION_TYPE_FENCE)
    differences = compare_missions(items, received)
    params = {}
    if bridge.flavor == "ardupilot" and not differences:
        params = {"FENCE_TYPE": bridge.set_param("FENCE_TYPE", 4), "FENCE_ENABLE": bridge.set_param("FENCE_ENABLE", 1)}
    return FenceUpload(area, items, upload_s, differences, params)


class _BreachResponse:
    """Called in the bridge's waiting loops: once the vehicle has reported a fence breach and
    had ``BREACH_GRACE_S`` to act, a vehicle that is not returning or landing is told to land."""

    def __init__(self, bridge: MavlinkBridge, check=None):
        self.bridge, self.check = bridge, check
        self.landing_commanded = False

    @property
    def breached(self) -> bool:
        return bool(self.bridge.telemetry.fence_breaches)

    def __call__(self) -> None:
        if self.check is not None:
            self.check()
        bridge = self.bridge
        if self.landing_commanded or not self.breached or not bridge.armed:
            return
        if bridge.now() - bridge.telemetry.fence_breaches[0][0] < BREACH_GRACE_S:
            return
        if bridge.behaviour not in (Behaviour.RTL, Behaviour.LAND) \
                and bridge.landed != mavlink.MAV_LANDED_STATE_ON_GROUND:
            self.landing_commanded = True
            bridge.set_mode("land")


def _wait_landed_and_disarmed(bridge: MavlinkBridge, settings, sim_deadline: float, wall_deadline: float,
                              what: str, check=None) -> None:
    while True:
        bridge.pump(wait_s=0.005)
        if check is not None:
            check()
        if not bridge.armed and bridge.landed == mavlink.MAV_LANDED_STATE_ON_GROUND:
            return
        if bridge.now() > sim_deadline or time.monotonic() > wall_deadline:
            raise BridgeError(f"{what} did not end with the vehicle landed and disarmed within "
                              f"{settings.flight_timeout_s:g} s of flight")


def _deadlines(bridge: MavlinkBridge, settings) -> tuple[float, float]:
    rate = max(bridge.clock_rate, 1e-3)
    return bridge.now() + settings.flight_timeout_s, time.monotonic() + settings.flight_timeout_s / rate + 30.0


def fly_mission(bridge: MavlinkBridge, layout: MissionLayout, settings, check=None) -> dict:
    """Arm and fly the uploaded mission to the end; returns timing facts of the flight."""
    executed = _ExecutedRecorder()
    bridge.add_listener(executed)
    response = _BreachResponse(bridge, check)
    try:
        start = bridge.now()
        bridge.arm(True)
        bridge.set_mode("mission")
        sim_deadline, wall_deadline = _deadlines(bridge, settings)
        q0_seq = layout.waypoint_seq[0]
        _wait_landed_and_disarmed(bridge, settings, sim_deadline, wall_deadline, "the mission", response)
        # q_I reached: MIS_REACH (vehicle time), else MISSION_ITEM_REACHED (time of reception),
        # else the execution of the phase-1 USER_2 item right after it (any one may be lost)
        hints = [executed.reached.get(q0_seq)]
        hints += [t for t, seq in bridge.telemetry.reached if seq == q0_seq][:1]
        hints.append(executed.executed.get(layout.phase_seq[0]))
        reached = [t for t in hints if t is not None]
        if not reached and response.breached:
            # a breach stopped the flight before q_I: no schedule was flown (every slot check
            # finds no telemetry over it), and the geofence check still has the whole flight
            reached = [bridge.now()]
        if not reached:
            raise BridgeError(f"the vehicle never reported reaching q_I (mission item {q0_seq})")
        if bridge.mission_state is not None and bridge.mission_state not in (0, 5) and not response.breached:
            raise BridgeError(f"the vehicle landed with the mission in state {bridge.mission_state}, "
                              f"not COMPLETE")
    finally:
        bridge.remove_listener(executed)
    by_seq = dict(executed.executed)
    reached_at = {seq: t for t, seq in bridge.telemetry.reached}
    commands = []
    items = {it.seq: it for it in layout.items}
    for seq in list(layout.phase_seq) + list(layout.slot_seq):
        it = items[seq]
        t_exec = by_seq.get(seq, reached_at.get(seq))
        commands.append({"seq": seq, "command": it.command, "params": [it.param1, it.param2, it.param3,
                                                                       it.param4, it.x, it.y, it.z],
                         "vehicle_time": t_exec,
                         "reported_by": "MIS_EXEC" if seq in by_seq else
                         ("MISSION_ITEM_REACHED" if seq in reached_at else None)})
    commands.sort(key=lambda c: c["seq"])
    return {"t0_hint": reached[0], "start": start, "commands": commands, "breached": response.breached}


@dataclass
class OffboardTimeline:
    """The offboard reference on the vehicle clock: transit, hold, run-up, slots, final hold."""

    start: float  # s, vehicle time the transit begins
    origin_xy: np.ndarray  # where the transit begins (plan coordinates)
    transit_s: float
    hold_s: float
    t0: float  # s, vehicle time the reference passes q[0]
    shaped: object = None  # ShapedReference over [0, T], or None: the plan's own path

    def state(self, profile, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Reference position (3,) and velocity (3,) at vehicle time ``t``."""
        tau = t - self.t0
        if self.shaped is not None and 0.0 <= tau <= profile.T:
            pos, vel = self.shaped.state(tau)
            return np.array([*pos, profile.altitude]), np.array([*vel, 0.0])
        if tau >= -profile.runup_duration:
            pos, vel = reference_state(profile, np.array([tau]))
            return pos[0], vel[0]
        H = profile.altitude
        if t >= self.start + self.transit_s:
            return np.array([*profile.runup_start, H]), np.zeros(3)
        frac = max(0.0, (t - self.start) / self.transit_s) if self.transit_s > 0 else 1.0
        delta = profile.runup_start - self.origin_xy
        pos = self.origin_xy + frac * delta
        vel = delta / self.transit_s if self.transit_s > 0 and t >= self.start else np.zeros(2)
        return np.array([*pos, H]), np.array([*vel, 0.0])


def _current_xy(bridge: MavlinkBridge, frame) -> np.ndarray:
    tel = bridge.telemetry
    if not tel.position_t:
        raise BridgeError("no GLOBAL_POSITION_INT received from the vehicle")
    return frame.to_plan(tel.position_lat[-1], tel.position_lon[-1], 0.0)[:2]


def _take_off(bridge: MavlinkBridge, home, H: float) -> None:
    """Arm and take off to H as a command (ArduPilot: in GUIDED, param7 relative; PX4: AMSL)."""
    if bridge.flavor == "ardupilot":
        bridge.set_mode("guided")
        bridge.arm(True)
        bridge.command_ok(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, H,
                          what="take off")
    else:
        bridge.arm(True)
        bridge.command_ok(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan,
                          home[2] + H, what="take off")  # PX4: param7 is AMSL


def _climb_to(bridge: MavlinkBridge, H: float, deadlines: tuple[float, float], check) -> None:
    """Wait until the vehicle is within 1 m below H (bounded by the flight's deadlines)."""
    sim_deadline, wall_deadline = deadlines

    def rel_alt():
        tel = bridge.telemetry
        return tel.position_rel_alt[-1] if tel.position_rel_alt else -math.inf

    while rel_alt() < H - 1.0:
        bridge.pump(wait_s=0.005)
        if check is not None:
            check()
        if bridge.now() > sim_deadline or time.monotonic() > wall_deadline:
            raise BridgeError(f"the vehicle did not climb to {H:g} m")


class _SetpointStream:
    """Position setpoints along the offboard timeline at a fixed period of the vehicle's clock."""

    def __init__(self, bridge: MavlinkBridge, profile, frame, timeline: OffboardTimeline, period: float):
        self.bridge, self.profile, self.frame, self.timeline = bridge, profile, frame, timeline
        self.period = period
        self.next_send = bridge.now()

    def send(self, t: float) -> None:
        """The reference half a period ahead (the vehicle holds a setpoint until the next one)."""
        pos, vel = self.timeline.state(self.profile, t + self.period / 2)
        lat, lon, alt = self.frame.to_geodetic(pos[:2], pos[2])
        # plan (east, north, up) -> NED velocity
        self.bridge.send_position_target(float(lat), float(lon), float(alt), vel[1], vel[0], -vel[2])

    def prime(self) -> None:
        """A few setpoints at once: PX4 refuses OFFBOARD (TEMPORARILY_REJECTED) before setpoints
        arrive, and on a lossy link the first ones may all be lost."""
        for _ in range(5):
            self.send(self.bridge.now())
            self.bridge.pump(wait_s=0.002)

    def restart(self) -> None:
        self.next_send = self.bridge.now()

    def when_due(self, now: float) -> None:
        """Send if the period has elapsed; never burst to catch up."""
        if now >= self.next_send:
            self.send(now)
            self.next_send = max(self.next_send + self.period, now)


def _send_slot_commands(bridge: MavlinkBridge, profile, t0: float, next_slot: int, now: float,
                        commands: list[dict]) -> int:
    """USER_1 (and at a phase start USER_2) for every slot that has started; the next slot index."""
    slot_starts = profile.arrival_times[:-1]
    while next_slot < profile.N and now - t0 >= slot_starts[next_slot]:
        n = next_slot + 1
        planned = float(t0 + slot_starts[next_slot])
        if n in (1, profile.N1 + 1):
            p = phase_command_params(profile, 1 if n == 1 else 2)
            bridge.send("command_long_send", bridge.target_system, 1, MAV_CMD_USER_2, 0, *p)
            commands.append({"command": MAV_CMD_USER_2, "params": list(p), "vehicle_time": now,
                             "planned_time": planned})
        p = slot_command_params(profile, n)
        bridge.send("command_long_send", bridge.target_system, 1, MAV_CMD_USER_1, 0, *p)
        commands.append({"command": MAV_CMD_USER_1, "params": list(p), "vehicle_time": now,
                         "planned_time": planned})
        next_slot += 1
    return next_slot


def _stream_schedule(bridge: MavlinkBridge, profile, stream: _SetpointStream, end: float,
                     deadlines: tuple[float, float], check) -> list[dict]:
    """Setpoints and slot commands on the slot clock until ``end``; the commands sent."""
    sim_deadline, wall_deadline = deadlines
    t0 = stream.timeline.t0
    commands: list[dict] = []
    next_slot = 0
    while True:
        # sends first: a backlog of telemetry must not delay the slot clock
        now = bridge.now()
        stream.when_due(now)
        next_slot = _send_slot_commands(bridge, profile, t0, next_slot, now, commands)
        bridge.pump(max_messages=32)
        if check is not None:
            check()
        if now >= end or bridge.telemetry.fence_breaches:  # a breach: the vehicle's failsafe flies now
            return commands
        if now > sim_deadline or time.monotonic() > wall_deadline:
            raise BridgeError("the offboard flight did not finish in time")
        wait_vehicle = min(stream.next_send - bridge.now(), 0.05)
        if wait_vehicle > 0:
            bridge.conn.select(wait_vehicle / max(bridge.clock_rate, 1e-3))


def _settle_over(bridge: MavlinkBridge, frame, q_F, stream: _SetpointStream, settings, check) -> None:
    """Hold q_F until the vehicle has come to rest over it (bounded by ``offboard_settle_timeout_s``)."""
    settle_end = bridge.now() + settings.offboard_settle_timeout_s
    while bridge.now() < settle_end:
        bridge.pump()
        if check is not None:
            check()
        now = bridge.now()
        stream.when_due(now)
        tel = bridge.telemetry
        if tel.position_t:
            dist = float(np.linalg.norm(_current_xy(bridge, frame) - q_F))
            speed = math.hypot(*tel.position_v_ne[-1])
            if dist < max(1.0, settings.acceptance_radius_m) and speed < 0.3:
                break
        bridge.conn.select(max(0.0, min(stream.next_send - now, 0.05) / max(bridge.clock_rate, 1e-3)))


def fly_offboard(bridge: MavlinkBridge, profile, frame, settings, home, check=None, shaped=None) -> dict:
    """Take off, stream the reference on the slot clock, land; returns timing facts.

    ``shaped`` is the dynamically feasible reference of :func:`linksim.flight.reference.shape_reference`
    (None: stream the plan's piecewise-linear path itself)."""
    H = profile.altitude
    start = bridge.now()
    _take_off(bridge, home, H)
    deadlines = _deadlines(bridge, settings)
    _climb_to(bridge, H, deadlines, check)
    here = _current_xy(bridge, frame)
    transit_s = float(np.linalg.norm(profile.runup_start - here)) / settings.transit_speed
    lead = 1.0  # s of vehicle time for the mode switch before the reference starts moving
    timeline = OffboardTimeline(start=bridge.now() + lead, origin_xy=here, transit_s=transit_s,
                                hold_s=settings.runup_hold_s, t0=0.0, shaped=shaped)
    timeline.t0 = timeline.start + transit_s + settings.runup_hold_s + profile.runup_duration
    stream = _SetpointStream(bridge, profile, frame, timeline, 1.0 / settings.setpoint_hz)
    stream.prime()
    bridge.set_mode("offboard", retries_when_rejected=10, before_retry=stream.prime)
    stream.restart()
    end = timeline.t0 + profile.T + settings.offboard_final_hold_s
    commands = _stream_schedule(bridge, profile, stream, end, deadlines, check)
    response = _BreachResponse(bridge, check)
    if not response.breached:
        _settle_over(bridge, frame, profile.waypoints[-1], stream, settings, check)
        bridge.command_ok(mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan, math.nan, math.nan, math.nan,
                          what="land")
    _wait_landed_and_disarmed(bridge, settings, *deadlines, "the landing", response)
    return {"t0": timeline.t0, "start": start, "commands": commands,
            "acks": ack_summary(bridge, (MAV_CMD_USER_1, MAV_CMD_USER_2)), "breached": response.breached}


def ack_summary(bridge: MavlinkBridge, commands) -> dict:
    """How the vehicle answered each of ``commands``: {command: {MAV_RESULT name: count}}."""
    names = mavlink.enums["MAV_RESULT"]
    out: dict = {}
    for _, command, result in bridge.telemetry.acks:
        if command in commands:
            name = names[result].name if result in names else str(result)
            out.setdefault(str(command), {}).setdefault(name, 0)
            out[str(command)][name] += 1
    return out
