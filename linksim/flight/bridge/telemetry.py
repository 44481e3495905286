"""The telemetry service: what the vehicle reports, recorded on its own clock, and the requests
that shape it (message intervals, the home position)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from linksim.flight.bridge.connection import Connection
from linksim.mavproto.dialect import mavlink
from linksim.mavproto.local_frame import from_degE7


@dataclass
class Telemetry:
    """What the vehicle reported, on its own clock (s)."""

    position_t: list = field(default_factory=list)  # GLOBAL_POSITION_INT time, s
    position_lat: list = field(default_factory=list)  # deg
    position_lon: list = field(default_factory=list)  # deg
    position_rel_alt: list = field(default_factory=list)  # m above home
    position_v_ne: list = field(default_factory=list)  # (north, east) ground velocity, m/s
    gps: list = field(default_factory=list)  # (t, lat, lon, alt AMSL) 3-D fixes, one per fix time
    battery_t: list = field(default_factory=list)  # s (latest vehicle time at reception)
    battery_energy_J: list = field(default_factory=list)  # from energy_consumed (hJ)
    reached: list = field(default_factory=list)  # (t, seq) MISSION_ITEM_REACHED
    statustext: list = field(default_factory=list)  # (t, severity, text)
    acks: list = field(default_factory=list)  # (t, command, result) every COMMAND_ACK
    fence_breaches: list = field(default_factory=list)  # (t, breach_count, breach_type) new FENCE_STATUS breaches
    counts: dict = field(default_factory=dict)  # message type -> count

    def positions(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return (np.asarray(self.position_t, dtype=float), np.asarray(self.position_lat, dtype=float),
                np.asarray(self.position_lon, dtype=float), np.asarray(self.position_rel_alt, dtype=float))


class TelemetryService(Connection):
    """Records every message from the target vehicle into :attr:`telemetry` and keeps the latest
    home, landed state and mission progress."""

    def __init__(self, url: str, **kwargs):
        super().__init__(url, **kwargs)
        self.telemetry = Telemetry()
        self.home: tuple[float, float, float] | None = None
        self.landed: int | None = None
        self.mission_state: int | None = None

    def _count(self, mtype: str) -> None:
        counts = self.telemetry.counts
        counts[mtype] = counts.get(mtype, 0) + 1

    def _record(self, msg, mtype: str, t: float) -> None:
        tel = self.telemetry
        if mtype == "GLOBAL_POSITION_INT":
            tel.position_t.append(msg.time_boot_ms / 1000.0)
            tel.position_lat.append(msg.lat * 1e-7)
            tel.position_lon.append(msg.lon * 1e-7)
            tel.position_rel_alt.append(msg.relative_alt / 1000.0)
            tel.position_v_ne.append((msg.vx / 100.0, msg.vy / 100.0))
        elif mtype == "GPS_RAW_INT":
            fix_t = msg.time_usec / 1e6
            if msg.fix_type >= 3 and not (tel.gps and tel.gps[-1][0] == fix_t):
                tel.gps.append((fix_t, msg.lat * 1e-7, msg.lon * 1e-7, msg.alt / 1000.0))
        elif mtype == "BATTERY_STATUS":
            if msg.energy_consumed >= 0:
                tel.battery_t.append(t)
                tel.battery_energy_J.append(msg.energy_consumed * 100.0)
        elif mtype == "EXTENDED_SYS_STATE":
            self.landed = msg.landed_state
        elif mtype == "MISSION_CURRENT":
            self.mission_state = getattr(msg, "mission_state", 0)
        elif mtype == "MISSION_ITEM_REACHED":
            tel.reached.append((t, msg.seq))
        elif mtype == "STATUSTEXT":
            tel.statustext.append((t, msg.severity, msg.text))
        elif mtype == "HOME_POSITION":
            self.home = (float(from_degE7(msg.latitude)), float(from_degE7(msg.longitude)),
                         msg.altitude / 1000.0)
        elif mtype == "COMMAND_ACK":
            tel.acks.append((t, msg.command, msg.result))
        elif mtype == "FENCE_STATUS":
            last = tel.fence_breaches[-1][1] if tel.fence_breaches else 0
            if msg.breach_status and msg.breach_count > last:
                tel.fence_breaches.append((t, int(msg.breach_count), int(msg.breach_type)))

    def set_message_interval(self, msg_id: int, rate_hz: float) -> None:
        self.command_ok(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / rate_hz,
                        what=f"stream message {msg_id} at {rate_hz:g} Hz")

    def disable_stream(self, msg_id: int) -> None:
        """SET_MESSAGE_INTERVAL -1; a vehicle that refuses keeps sending, which is harmless."""
        self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, -1)

    def request_home(self, timeout_s: float) -> tuple[float, float, float]:
        self.home = None
        self.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HOME_POSITION)
        return self.wait_until(lambda: self.home, timeout_s, "HOME_POSITION")
