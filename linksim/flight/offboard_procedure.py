"""The ``offboard`` procedure (:mod:`linksim.flight.procedures`).

NAV_TAKEOFF to H as a command, then SET_POSITION_TARGET_GLOBAL_INT setpoints
(position + velocity feed-forward) at ``setpoint_hz`` of the vehicle's clock along a
reference: transit to the run-up point at ``transit_speed``, a hold, the run-up, the plan's
slots — the plan's own path where it has no velocity jump (straight at constant speed), otherwise the closest feasible
reference of :func:`~linksim.flight.reference.shape_reference` — and a hold at q_F until the
vehicle rests there; then NAV_LAND.
Each setpoint targets the reference half a period ahead (the vehicle holds it until the next
one). The schedule clock t0 is the bridge's: the instant its reference passes q_I. At each
slot start the bridge sends the USER_1 (and at a phase start USER_2) layout as COMMAND_LONG.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from linksim.flight.bridge import MavlinkBridge
from linksim.flight.bridge.connection import BridgeError, result_name
from linksim.flight.mission_builder import (MAV_CMD_USER_1, MAV_CMD_USER_2, phase_command_params,
                                            reference_state, slot_command_params)
from linksim.flight.procedures import (BreachResponse, FlownSchedule, flight_deadlines, pump_until,
                                       wait_landed_and_disarmed)
from linksim.mavproto.dialect import mavlink


@dataclass(frozen=True)
class OffboardTimeline:
    """The offboard reference on the vehicle clock: transit, hold, run-up, slots, final hold."""

    start: float  # s, vehicle time the transit begins
    origin_xy: np.ndarray  # where the transit begins (plan coordinates)
    transit_s: float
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
    ardupilot = bridge.flavor == "ardupilot"
    if ardupilot:
        bridge.set_mode("guided")
    bridge.arm()
    altitude = H if ardupilot else home[2] + H  # PX4: param7 is AMSL
    bridge.command_ok(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, altitude,
                      what="take off")


def _climb_to(bridge: MavlinkBridge, H: float, deadlines: tuple[float, float], check) -> None:
    """Wait until the vehicle is within 1 m below H (bounded by the flight's deadlines)."""
    altitudes = bridge.telemetry.position_rel_alt
    pump_until(bridge, lambda: bool(altitudes) and altitudes[-1] >= H - 1.0, deadlines, check,
               f"the vehicle did not climb to {H:g} m")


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
        sends = [(MAV_CMD_USER_1, slot_command_params(profile, n))]
        if n in (1, profile.N1 + 1):
            sends.insert(0, (MAV_CMD_USER_2, phase_command_params(profile, 1 if n == 1 else 2)))
        for command, p in sends:
            bridge.send("command_long_send", bridge.target_system, 1, command, 0, *p)
            commands.append({"command": command, "params": list(p), "vehicle_time": now,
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


def fly_offboard(bridge: MavlinkBridge, profile, frame, settings, home, check=None,
                 shaped=None) -> FlownSchedule:
    """Take off, stream the reference on the slot clock, land; the schedule as the bridge flew it.

    ``shaped`` is the dynamically feasible reference of :func:`linksim.flight.reference.shape_reference`
    (None: stream the plan's piecewise-linear path itself)."""
    H = profile.altitude
    _take_off(bridge, home, H)
    deadlines = flight_deadlines(bridge, settings)
    _climb_to(bridge, H, deadlines, check)
    here = _current_xy(bridge, frame)
    transit_s = float(np.linalg.norm(profile.runup_start - here)) / settings.transit_speed
    lead = 1.0  # s of vehicle time for the mode switch before the reference starts moving
    start = bridge.now() + lead
    timeline = OffboardTimeline(start=start, origin_xy=here, transit_s=transit_s,
                                t0=start + transit_s + settings.runup_hold_s + profile.runup_duration,
                                shaped=shaped)
    stream = _SetpointStream(bridge, profile, frame, timeline, 1.0 / settings.setpoint_hz)
    stream.prime()
    bridge.set_mode("offboard", retries_when_rejected=10, before_retry=stream.prime)
    stream.restart()
    end = timeline.t0 + profile.T + settings.offboard_final_hold_s
    commands = _stream_schedule(bridge, profile, stream, end, deadlines, check)
    response = BreachResponse(bridge, check)
    if not response.breached:
        _settle_over(bridge, frame, profile.waypoints[-1], stream, settings, check)
        bridge.command_ok(mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan, math.nan, math.nan, math.nan,
                          what="land")
    wait_landed_and_disarmed(bridge, settings, deadlines, "the landing", response)
    return FlownSchedule(t0=timeline.t0, t0_hint=None,
                         t0_source="the bridge's slot clock (offboard reference at q_I)", commands=commands,
                         acks=ack_summary(bridge, (MAV_CMD_USER_1, MAV_CMD_USER_2)))


def ack_summary(bridge: MavlinkBridge, commands) -> dict:
    """How the vehicle answered each of ``commands``: {command: {MAV_RESULT name: count}}."""
    out: dict = {}
    for _, command, result in bridge.telemetry.acks:
        if command in commands:
            name = str(result_name("MAV_RESULT", result))
            out.setdefault(str(command), {}).setdefault(name, 0)
            out[str(command)][name] += 1
    return out
