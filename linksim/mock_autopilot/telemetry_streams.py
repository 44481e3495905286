"""Telemetry: the vehicle state as MAVLink messages, and per-link stream rates.

Default rates are PX4's "normal" MAVLink mode (the GCS link of PX4 SITL), in Hz of *simulated*
time, so a flight run ``--speedup K`` times faster carries the same samples per simulated
second (as PX4 SITL in lockstep does):

=====================  =====  ==================================================
message                 Hz     content
=====================  =====  ==================================================
SYS_STATUS              1      battery, sensor health, link errors (see below)
GPS_RAW_INT             1      the last GPS fix, with the configured noise
ATTITUDE                15     roll/pitch from acceleration, yaw along velocity
LOCAL_POSITION_NED      1      true position/velocity, NED from the origin
GLOBAL_POSITION_INT     5      true position (perfect estimator), degE7 and mm
MISSION_CURRENT         1      seq, total, mission_state, mission_mode
BATTERY_STATUS          0.5    energy drawn by the propulsion model
EXTENDED_SYS_STATE      1      landed state
HOME_POSITION           0.5    home (also sent on change and on request)
=====================  =====  ==================================================

``SET_MESSAGE_INTERVAL`` changes a rate on the link it arrives on (interval in µs of simulated
time; 0 restores the default, -1 disables). HEARTBEAT is not a stream: it is sent once per
second of *wall* time on every link, because link liveness is judged in real time.

SYS_STATUS ``errors_comm`` counts every frame the mock dropped (bad data, MAVLink 1, signing
rejections); ``errors_count1..3`` are the signing rejections (unsigned, bad signature,
replayed) and ``errors_count4`` the undecodable frames, so a client can watch them over MAVLink.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable

from linksim.mavproto.dialect import mavlink as M
from linksim.mavproto.local_frame import Origin, deg_e7, global_from_ned
from linksim.mavproto.modes import Behaviour, Flavor, ModeTable

if TYPE_CHECKING:
    from linksim.mock_autopilot.failsafe import GcsLinkFailsafe
    from linksim.mock_autopilot.geofence import FenceService
    from linksim.mock_autopilot.navigator import Navigator
    from linksim.mock_autopilot.vehicle import Vehicle

UINT16_MAX = 65535
INT16_MAX = 32767

DEFAULT_RATES_HZ = {
    M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: 1.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 15.0,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 1.0,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
    M.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: 0.5,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    M.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    M.MAVLINK_MSG_ID_VFR_HUD: 0.0,  # available on request
}
#: The default rates as intervals, s of simulated time (None: sent only on request).
DEFAULT_INTERVALS_S = {msg_id: (1.0 / rate if rate > 0 else None)
                       for msg_id, rate in DEFAULT_RATES_HZ.items()}

#: The messages REQUEST_MESSAGE may ask for: every stream, and AUTOPILOT_VERSION.
REQUESTABLE = frozenset(DEFAULT_RATES_HZ) | {M.MAVLINK_MSG_ID_AUTOPILOT_VERSION}

#: Smallest interval a stream may be set to, s of simulated time.
MIN_INTERVAL_S = 0.001

_SENSORS = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
            | M.MAV_SYS_STATUS_SENSOR_3D_MAG | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
            | M.MAV_SYS_STATUS_SENSOR_GPS | M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
            | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION | M.MAV_SYS_STATUS_SENSOR_YAW_POSITION
            | M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
            | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | M.MAV_SYS_STATUS_SENSOR_BATTERY
            | M.MAV_SYS_STATUS_PREARM_CHECK)


@dataclass
class StreamSchedule:
    """Stream intervals of one link (s of simulated time; None: disabled) and their due times."""

    intervals: dict = field(default_factory=lambda: dict(DEFAULT_INTERVALS_S))
    due: dict = field(default_factory=dict)

    def set_interval_us(self, msg_id: int, interval_us: float, now: float) -> bool:
        """Apply SET_MESSAGE_INTERVAL; False if ``msg_id`` is not a stream of the mock."""
        if msg_id not in DEFAULT_RATES_HZ:
            return False
        if interval_us == 0:
            self.intervals[msg_id] = DEFAULT_INTERVALS_S[msg_id]
        elif interval_us < 0:
            self.intervals[msg_id] = None
        else:
            self.intervals[msg_id] = max(interval_us * 1e-6, MIN_INTERVAL_S)
        self.due[msg_id] = now
        return True

    def interval_us(self, msg_id: int) -> int:
        """The GET_MESSAGE_INTERVAL answer: µs, -1 disabled, 0 not a stream."""
        if msg_id not in self.intervals:
            return 0
        interval = self.intervals[msg_id]
        return -1 if interval is None else min(2**31 - 1, int(round(interval * 1e6)))

    def pop_due(self, now: float) -> list[int]:
        """Streams due at simulated time ``now``; their next due times are advanced."""
        out = []
        for msg_id, interval in self.intervals.items():
            if interval is None:
                continue
            due = self.due.get(msg_id, 0.0)
            if now + 1e-9 >= due:
                out.append(msg_id)
                due += interval
                self.due[msg_id] = due if due > now else now + interval
        return out

    def next_due(self) -> float:
        times = [self.due.get(k, 0.0) for k, v in self.intervals.items() if v is not None]
        return min(times) if times else math.inf


class StreamTable:
    """The stream schedules of every link, and the simulated time the next stream is due."""

    def __init__(self):
        self._schedules: dict[int, StreamSchedule] = {}
        self.next_due = 0.0

    def add(self, link) -> None:
        self._schedules[id(link)] = StreamSchedule()

    def of(self, link) -> StreamSchedule:
        return self._schedules[id(link)]

    def changed(self) -> None:
        """Recompute :attr:`next_due` after a rate change."""
        self.next_due = min((s.next_due() for s in self._schedules.values()), default=math.inf)

    def emit_due(self, now: float, links, build: Callable[[int], object]) -> None:
        """Send every stream due at simulated time ``now``; each message is built once."""
        built: dict = {}
        for link in links:
            for msg_id in self._schedules[id(link)].pop_due(now):
                msg = built.get(msg_id)
                if msg is None:
                    msg = built[msg_id] = build(msg_id)
                link.send(msg)
        self.changed()


@dataclass(eq=False)
class TelemetryBuilder:
    """Builds messages from what the telemetry reads (its fields; the links' counters and the
    loop's busy fraction are callables)."""

    vehicle: Vehicle
    nav: Navigator
    modes: ModeTable
    origin: Origin
    fence: FenceService
    gcs_failsafe: GcsLinkFailsafe
    link_counters: Callable[[], dict]
    loop_load: Callable[[], float]
    uid: int

    def build(self, msg_id: int):
        """Message ``msg_id`` (one of :data:`REQUESTABLE`) from the state now, by the method named
        as the message in lower case."""
        return getattr(self, M.mavlink_map[msg_id].msgname.lower())()

    # ------------------------------------------------------------------ helpers
    @property
    def _ms(self) -> int:
        return int(self.vehicle.t * 1000.0) & 0xFFFFFFFF

    # ------------------------------------------------------------------ messages
    def heartbeat(self):
        mode = self.nav.mode
        if self.gcs_failsafe.active:
            status = M.MAV_STATE_CRITICAL
        elif self.vehicle.armed:
            status = M.MAV_STATE_ACTIVE
        else:
            status = M.MAV_STATE_STANDBY
        return M.MAVLink_heartbeat_message(
            M.MAV_TYPE_QUADROTOR, self.modes.flavor.autopilot,
            self.modes.base_mode(mode, self.vehicle.armed), mode.custom_mode, status, 3)

    def sys_status(self):
        v = self.vehicle
        v.settle_energy()
        c = self.link_counters()
        received = max(1, c["received"])
        dropped = c["dropped"]
        # the geofence as a "sensor": present, enabled while it is checked, unhealthy while breached
        fence = self.fence
        present = _SENSORS | M.MAV_SYS_STATUS_GEOFENCE
        enabled = _SENSORS | (M.MAV_SYS_STATUS_GEOFENCE if fence.active else 0)
        health = _SENSORS | (0 if fence.breached else M.MAV_SYS_STATUS_GEOFENCE)
        return M.MAVLink_sys_status_message(
            present, enabled, health, int(min(1000, self.loop_load() * 1000)),
            int(v.battery_voltage * 1000), int(min(32767, v.battery_current * 100)),
            int(round(100 * v.battery.remaining(v.energy_j))),
            int(min(10000, 10000 * dropped / received)), min(UINT16_MAX, dropped),
            min(UINT16_MAX, c["rejected_unsigned"]), min(UINT16_MAX, c["rejected_bad_signature"]),
            min(UINT16_MAX, c["rejected_replayed"]), min(UINT16_MAX, c["bad_data"]))

    def gps_raw_int(self):
        v = self.vehicle
        fix, env = v.gps, v.env
        lat, lon = global_from_ned(fix.north, fix.east, self.origin)
        alt_mm = int(round((self.origin.alt - fix.down) * 1000))
        vel = math.hypot(fix.vn, fix.ve)
        cog = int(round(math.degrees(math.atan2(fix.ve, fix.vn)) * 100)) % 36000 if vel > 0.1 else UINT16_MAX
        return M.MAVLink_gps_raw_int_message(
            int(fix.t * 1e6), M.GPS_FIX_TYPE_3D_FIX, deg_e7(lat), deg_e7(lon), alt_mm, 80, 120,
            int(round(vel * 100)), cog, 12, alt_mm,
            int(max(env.gps_noise_h, 0.01) * 1000), int(max(env.gps_noise_v, 0.01) * 1000), 100, 0, 0)

    def attitude(self):
        v = self.vehicle
        return M.MAVLink_attitude_message(self._ms, v.roll, v.pitch, v.yaw, v.roll_rate,
                                          v.pitch_rate, v.yaw_rate)

    def local_position_ned(self):
        v = self.vehicle
        return M.MAVLink_local_position_ned_message(self._ms, v.north, v.east, v.down,
                                                    v.ground_vn, v.ground_ve, v.vd)

    def global_position_int(self):
        v = self.vehicle
        lat, lon = global_from_ned(v.north, v.east, self.origin)
        hdg = int(round(math.degrees(v.yaw) * 100)) % 36000
        return M.MAVLink_global_position_int_message(
            self._ms, deg_e7(lat), deg_e7(lon), int(round((self.origin.alt - v.down) * 1000)),
            int(round(-v.down * 1000)), int(round(v.ground_vn * 100)), int(round(v.ground_ve * 100)),
            int(round(v.vd * 100)), hdg)

    def mission_current(self):
        nav = self.nav
        in_mission = nav.mode.behaviour is Behaviour.MISSION
        return M.MAVLink_mission_current_message(nav.current, nav.mission_count, nav.mission_state,
                                                 1 if in_mission else 2)

    def battery_status(self):
        v = self.vehicle
        v.settle_energy()
        b = v.battery
        cell_mv = int(v.battery_voltage / b.cells * 1000)
        voltages = [cell_mv if i < min(b.cells, 10) else UINT16_MAX for i in range(10)]
        return M.MAVLink_battery_status_message(
            0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, INT16_MAX, voltages,
            int(min(32767, v.battery_current * 100)), int(round(v.charge_c / 3.6)),
            int(round(v.energy_j / 100.0)), int(round(100 * b.remaining(v.energy_j))), 0,
            M.MAV_BATTERY_CHARGE_STATE_OK, [0, 0, 0, 0], 0, 0)

    def extended_sys_state(self):
        v = self.vehicle
        if v.landed:
            landed = M.MAV_LANDED_STATE_ON_GROUND
        elif v.vd > 0.3 and self.nav.mode.behaviour in (Behaviour.LAND, Behaviour.RTL):
            landed = M.MAV_LANDED_STATE_LANDING
        elif v.vd < -0.3 and -v.down < 2.0:
            landed = M.MAV_LANDED_STATE_TAKEOFF
        else:
            landed = M.MAV_LANDED_STATE_IN_AIR
        return M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED, landed)

    def home_position(self):
        hn, he, hd = self.nav.home
        lat, lon = global_from_ned(hn, he, self.origin)
        return M.MAVLink_home_position_message(
            deg_e7(lat), deg_e7(lon), int(round((self.origin.alt - hd) * 1000)), hn, he, hd,
            [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(self.vehicle.t * 1e6))

    def vfr_hud(self):
        v = self.vehicle
        heading = int(round(math.degrees(v.yaw))) % 360
        throttle = 0 if v.landed else 50
        return M.MAVLink_vfr_hud_message(v.airspeed, v.ground_speed, heading, throttle,
                                         self.origin.alt - v.down, -v.vd)

    def autopilot_version(self):
        caps = (M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
                | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2)
        if self.modes.flavor is Flavor.PX4:
            caps |= M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
            version = (1 << 24) | (15 << 16) | (0 << 8) | 255  # 1.15.0 official
        else:
            caps |= M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
            version = (4 << 24) | (5 << 16) | (0 << 8) | 255  # 4.5.0 official
        return M.MAVLink_autopilot_version_message(
            caps, version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, self.uid, [0] * 18)

    def mission_item_reached(self, seq: int):
        return M.MAVLink_mission_item_reached_message(seq)

    def statustext(self, severity: int, text: str):
        return M.MAVLink_statustext_message(severity, text[:50].encode("ascii", "replace"), 0, 0)

    def named_value_int(self, name: str, value: int):
        return M.MAVLink_named_value_int_message(self._ms, name[:10].encode("ascii"), int(value))
