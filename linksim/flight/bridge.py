"""The MAVLink bridge: connect to an autopilot, upload and verify a timed mission, fly it (as a
mission or by streamed setpoints), land, and hand back what the vehicle reported.

Everything here speaks plain MAVLink 2 through pymavlink, so it works with PX4 or ArduPilot
SITL as with our mock. The bridge is a ground station (system 255, component 190) and runs a
single-threaded loop: it drains incoming messages, records telemetry, answers the mission
protocol, sends its HEARTBEAT once per second of the *vehicle's* clock (which runs K times
faster than the wall clock in a sped-up simulation, so a link-loss failsafe measured on that
clock never fires) and, in offboard mode, streams setpoints on the slot clock.

**Clock.** All recorded times are the vehicle's ``time_boot_ms`` (s). Messages without one
(BATTERY_STATUS, MISSION_ITEM_REACHED, STATUSTEXT) are stamped with the latest vehicle time
received, which lags by at most one telemetry period. Between messages the vehicle time is
extrapolated at the measured clock rate.

**Mission protocol** (client side, https://mavlink.io/en/services/mission.html): upload with
MISSION_COUNT, answering each MISSION_REQUEST_INT (or MISSION_REQUEST) with MISSION_ITEM_INT
until MISSION_ACK; the vehicle drives re-requests, the bridge repeats MISSION_COUNT if the
first request never comes. Download with MISSION_REQUEST_LIST and one MISSION_REQUEST_INT
per item, re-requesting after ``item_timeout_s``; ends with MISSION_ACK. The downloaded items
are compared item by item with the uploaded ones (:func:`compare_missions`).

**Commands**: COMMAND_LONG re-sent (with ``confirmation`` incremented) until a COMMAND_ACK for
that command arrives or ``command_timeout_s`` passes.

**Recording**: with ``tlog``, every message received and every message sent is written as a
``.tlog`` (big-endian uint64 wall-clock µs + the raw MAVLink frame, what MAVProxy and
QGroundControl write), readable by pymavlink's ``mavlogdump.py``.
"""

from __future__ import annotations

import math
import socket
import struct
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from linksim.mavproto.dialect import mavlink, mavutil

GCS_SYSTEM_ID = 255
GCS_COMPONENT_ID = mavlink.MAV_COMP_ID_MISSIONPLANNER
AUTOPILOT_COMPONENT_ID = 1

# PX4 custom_mode main modes (HEARTBEAT custom_mode = main << 16 | sub << 24)
PX4_MAIN_AUTO, PX4_MAIN_OFFBOARD = 4, 6
PX4_SUB_MISSION, PX4_SUB_LAND = 4, 6
# ArduCopter modes
ARDU_AUTO, ARDU_GUIDED, ARDU_LAND = 3, 4, 9

POSITION_TYPE_MASK = (mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE
                      | mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE
                      | mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)


class BridgeError(RuntimeError):
    """The vehicle did not do what the bridge asked, or the link failed; ``str(err)`` is one line."""


@dataclass
class Telemetry:
    """What the vehicle reported, on its own clock (s)."""

    position_t: list = field(default_factory=list)  # GLOBAL_POSITION_INT time, s
    position_lat: list = field(default_factory=list)  # deg
    position_lon: list = field(default_factory=list)  # deg
    position_rel_alt: list = field(default_factory=list)  # m above home
    position_v_ne: list = field(default_factory=list)  # (north, east) ground velocity, m/s
    battery_t: list = field(default_factory=list)  # s (latest vehicle time at reception)
    battery_energy_J: list = field(default_factory=list)  # from energy_consumed (hJ)
    battery_current_mAh: list = field(default_factory=list)
    reached: list = field(default_factory=list)  # (t, seq) MISSION_ITEM_REACHED
    current: list = field(default_factory=list)  # (t, seq, mission_state)
    statustext: list = field(default_factory=list)  # (t, severity, text)
    landed_state: list = field(default_factory=list)  # (t, landed_state)
    commands_sent: list = field(default_factory=list)  # (t, command, params, result)
    acks: list = field(default_factory=list)  # (t, command, result) every COMMAND_ACK
    counts: dict = field(default_factory=dict)  # message type -> count

    def positions(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return (np.asarray(self.position_t, dtype=float), np.asarray(self.position_lat, dtype=float),
                np.asarray(self.position_lon, dtype=float), np.asarray(self.position_rel_alt, dtype=float))


class TlogWriter:
    """A ``.tlog`` of both directions: uint64 big-endian wall-clock µs + the MAVLink frame."""

    def __init__(self, path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = open(self.path, "wb")

    def write(self, msg) -> None:
        if self._fh is None:
            return
        buf = msg.get_msgbuf()
        if buf:
            usec = int(time.time() * 1e6) & ~3
            self._fh.write(struct.pack(">Q", usec) + bytes(buf))

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None


class MavlinkBridge:
    """A MAVLink 2 ground-station link to one vehicle (see the module docstring)."""

    def __init__(self, url: str, *, signing_key: bytes | None = None, tlog=None,
                 command_timeout_s: float = 5.0, mission_timeout_s: float = 60.0,
                 item_timeout_s: float = 0.25):
        self.url = url
        try:
            self.conn = mavutil.mavlink_connection(url, source_system=GCS_SYSTEM_ID,
                                                   source_component=GCS_COMPONENT_ID,
                                                   autoreconnect=False, robust_parsing=True)
        except Exception as err:  # pymavlink raises a variety of socket and value errors
            raise BridgeError(f"cannot open MAVLink connection {url!r}: {err}") from None
        sock = getattr(self.conn, "port", None)
        if hasattr(sock, "setsockopt"):
            # a sped-up vehicle sends in bursts: a large receive buffer keeps a busy bridge from
            # losing datagrams (the kernel caps the value at net.core.rmem_max)
            try:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 8 * 1024 * 1024)
            except OSError:
                pass
        self.command_timeout_s = command_timeout_s
        self.mission_timeout_s = mission_timeout_s
        self.item_timeout_s = item_timeout_s
        self.tlog = TlogWriter(tlog) if tlog else None
        if self.tlog:
            self.conn.mav.set_send_callback(self._log_sent)
        self.signed = signing_key is not None
        if signing_key is not None:
            # timestamps start at the current time (pymavlink's default) so a vehicle's replay
            # window accepts them; the link id is ours to choose
            self.conn.setup_signing(signing_key, sign_outgoing=True, link_id=1)
        self.telemetry = Telemetry()
        self.target_system: int | None = None
        self.autopilot_type: int | None = None
        self.vehicle_type: int | None = None
        self.base_mode = 0
        self.custom_mode = 0
        self.home: tuple[float, float, float] | None = None
        self.landed: int | None = None
        self.mission_state: int | None = None
        self.mission_current: int | None = None
        self.vehicle_time = 0.0  # s, latest time_boot_ms received
        self._vehicle_time_wall = time.monotonic()
        self._rate = 1.0  # measured vehicle-clock rate (vehicle s per wall s)
        self._rate_ref: tuple[float, float] | None = None
        self._last_heartbeat_vehicle = -math.inf
        self._last_heartbeat_wall = -math.inf
        self._acks: dict[int, object] = {}
        self._listeners = []  # callbacks (msg) -> None, called for every message handled

    # ------------------------------------------------------------------ plumbing
    def _log_sent(self, msg, *args, **kwargs) -> None:
        self.tlog.write(msg)

    def close(self) -> None:
        try:
            self.conn.close()
        finally:
            if self.tlog:
                self.tlog.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    @property
    def port(self) -> int | None:
        """The local UDP port (for a ``udpin`` URL bound to port 0, the one the OS chose)."""
        sock = getattr(self.conn, "port", None)
        try:
            return sock.getsockname()[1]
        except (AttributeError, OSError):
            return None

    @property
    def clock_rate(self) -> float:
        """Measured vehicle seconds per wall second (1 for real time, K for a K-times SITL)."""
        return self._rate

    def now(self) -> float:
        """The vehicle's current time, s, extrapolated from the latest time_boot_ms."""
        return self.vehicle_time + (time.monotonic() - self._vehicle_time_wall) * self._rate

    def _note_time(self, boot_ms: int) -> None:
        t = boot_ms / 1000.0
        wall = time.monotonic()
        if t < self.vehicle_time - 1.0:  # vehicle rebooted
            self._rate_ref = None
        if self._rate_ref is None:
            self._rate_ref = (t, wall)
        else:
            t0, w0 = self._rate_ref
            if wall - w0 > 0.2 and t > t0:
                self._rate = (t - t0) / (wall - w0)
            if wall - w0 > 2.0:  # a sliding reference follows changes of the rate
                self._rate_ref = (t - (t - t0) / 2, wall - (wall - w0) / 2)
        self.vehicle_time = max(t, self.vehicle_time) if t >= self.vehicle_time - 1.0 else t
        self._vehicle_time_wall = wall

    def send(self, method: str, *args) -> None:
        getattr(self.conn.mav, method)(*args)

    def heartbeat_tick(self, force: bool = False) -> None:
        """Send our HEARTBEAT if a second has passed on the vehicle's clock or the wall clock."""
        wall = time.monotonic()
        vt = self.now()
        if force or vt - self._last_heartbeat_vehicle >= 1.0 or wall - self._last_heartbeat_wall >= 1.0:
            self.send("heartbeat_send", mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                      mavlink.MAV_STATE_ACTIVE)
            self._last_heartbeat_vehicle = vt
            self._last_heartbeat_wall = wall

    def pump(self, wait_s: float = 0.0, max_messages: int | None = None) -> int:
        """Handle the messages waiting (after up to ``wait_s`` for the first), at most
        ``max_messages`` of them (None: all); returns the count."""
        n = 0
        if wait_s > 0:
            self.conn.select(wait_s)
        while max_messages is None or n < max_messages:
            msg = self.conn.recv_msg()
            if msg is None:
                break
            n += 1
            self._handle(msg)
        self.heartbeat_tick()
        return n

    def _handle(self, msg) -> None:
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            return
        if self.tlog:
            self.tlog.write(msg)
        tel = self.telemetry
        tel.counts[mtype] = tel.counts.get(mtype, 0) + 1
        src = msg.get_srcSystem()
        if mtype == "HEARTBEAT":
            if msg.get_srcComponent() == AUTOPILOT_COMPONENT_ID and msg.autopilot != mavlink.MAV_AUTOPILOT_INVALID:
                if self.target_system is None:
                    self.target_system = src
                    self.conn.target_system = src
                    self.conn.target_component = AUTOPILOT_COMPONENT_ID
                if src == self.target_system:
                    self.autopilot_type, self.vehicle_type = msg.autopilot, msg.type
                    self.base_mode, self.custom_mode = msg.base_mode, msg.custom_mode
            return
        if self.target_system is not None and src != self.target_system:
            return
        boot_ms = getattr(msg, "time_boot_ms", None)
        if boot_ms is not None:
            self._note_time(boot_ms)
        t = self.vehicle_time
        if mtype == "GLOBAL_POSITION_INT":
            tel.position_t.append(msg.time_boot_ms / 1000.0)
            tel.position_lat.append(msg.lat * 1e-7)
            tel.position_lon.append(msg.lon * 1e-7)
            tel.position_rel_alt.append(msg.relative_alt / 1000.0)
            tel.position_v_ne.append((msg.vx / 100.0, msg.vy / 100.0))
        elif mtype == "BATTERY_STATUS":
            if msg.energy_consumed >= 0:
                tel.battery_t.append(t)
                tel.battery_energy_J.append(msg.energy_consumed * 100.0)
                tel.battery_current_mAh.append(msg.current_consumed)
        elif mtype == "EXTENDED_SYS_STATE":
            if self.landed != msg.landed_state:
                tel.landed_state.append((t, msg.landed_state))
            self.landed = msg.landed_state
        elif mtype == "MISSION_CURRENT":
            state = getattr(msg, "mission_state", 0)
            if (self.mission_current, self.mission_state) != (msg.seq, state):
                tel.current.append((t, msg.seq, state))
            self.mission_current, self.mission_state = msg.seq, state
        elif mtype == "MISSION_ITEM_REACHED":
            tel.reached.append((t, msg.seq))
        elif mtype == "STATUSTEXT":
            tel.statustext.append((t, msg.severity, msg.text))
        elif mtype == "HOME_POSITION":
            self.home = (msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude / 1000.0)
        elif mtype == "COMMAND_ACK":
            self._acks[msg.command] = msg
            tel.acks.append((t, msg.command, msg.result))
        for listener in list(self._listeners):
            listener(msg)

    def add_listener(self, listener) -> None:
        """Call ``listener(msg)`` for every message from the vehicle from now on."""
        self._listeners.append(listener)

    def remove_listener(self, listener) -> None:
        self._listeners.remove(listener)

    def wait_until(self, predicate, timeout_s: float, what: str, poll_s: float = 0.002):
        """Pump until ``predicate()`` is truthy (returned) or ``timeout_s`` wall seconds pass."""
        deadline = time.monotonic() + timeout_s
        while True:
            self.pump()
            value = predicate()
            if value:
                return value
            if time.monotonic() > deadline:
                raise BridgeError(f"timed out after {timeout_s:g} s waiting for {what}")
            self.conn.select(poll_s)

    # ------------------------------------------------------------------ vehicle state
    @property
    def armed(self) -> bool:
        return bool(self.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def flavor(self) -> str:
        if self.autopilot_type == mavlink.MAV_AUTOPILOT_PX4:
            return "px4"
        if self.autopilot_type == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA:
            return "ardupilot"
        return "other"

    def connect(self, timeout_s: float) -> None:
        """Wait for the autopilot's HEARTBEAT (component 1) and make it the target."""
        deadline = time.monotonic() + timeout_s
        while self.target_system is None:
            self.heartbeat_tick(force=True)
            self.pump(wait_s=0.05)
            if time.monotonic() > deadline:
                hint = (" (our messages are signed: a vehicle with another key, or none, drops them)"
                        if self.signed else "")
                raise BridgeError(f"no autopilot HEARTBEAT on {self.url!r} within {timeout_s:g} s{hint}")

    def command(self, command: int, *params: float, timeout_s: float | None = None,
                accept_in_progress: bool = True) -> int:
        """Send COMMAND_LONG until acknowledged; returns the MAV_RESULT (raises on timeout)."""
        p = list(params) + [0.0] * (7 - len(params))
        timeout_s = timeout_s or self.command_timeout_s
        self._acks.pop(command, None)
        deadline = time.monotonic() + timeout_s
        confirmation = 0
        while True:
            self.send("command_long_send", self.target_system, AUTOPILOT_COMPONENT_ID, command,
                      confirmation, *p)
            resend = time.monotonic() + min(0.5, timeout_s / 4)
            while time.monotonic() < resend:
                self.pump(wait_s=0.002)
                ack = self._acks.get(command)
                if ack is not None and (accept_in_progress or ack.result != mavlink.MAV_RESULT_IN_PROGRESS):
                    self.telemetry.commands_sent.append((self.vehicle_time, command, p, ack.result))
                    return ack.result
            if time.monotonic() > deadline:
                raise BridgeError(f"command {command} not acknowledged within {timeout_s:g} s")
            confirmation = min(confirmation + 1, 255)

    def command_ok(self, command: int, *params: float, what: str, retries_when_rejected: int = 0,
                   before_retry=None, **kwargs) -> None:
        """:meth:`command`, raising unless accepted. TEMPORARILY_REJECTED means "try again later"
        (MAVLink command protocol): with ``retries_when_rejected`` the command is sent again after
        calling ``before_retry`` (e.g. to stream more setpoints first)."""
        result = self.command(command, *params, **kwargs)
        for _ in range(retries_when_rejected):
            if result != mavlink.MAV_RESULT_TEMPORARILY_REJECTED:
                break
            if before_retry is not None:
                before_retry()
            result = self.command(command, *params, **kwargs)
        if result not in (mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_IN_PROGRESS):
            name = mavlink.enums["MAV_RESULT"][result].name if result in mavlink.enums["MAV_RESULT"] else result
            raise BridgeError(f"vehicle refused to {what}: {name}")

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

    # ------------------------------------------------------------------ modes
    def set_mode(self, behaviour: str, **retry) -> None:
        """``mission``, ``offboard``, ``land`` or ``guided`` in the vehicle's own encoding
        (``retry``: :meth:`command_ok`'s ``retries_when_rejected`` and ``before_retry``)."""
        custom = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.flavor == "ardupilot":
            number = {"mission": ARDU_AUTO, "offboard": ARDU_GUIDED, "guided": ARDU_GUIDED,
                      "land": ARDU_LAND}[behaviour]
            self.command_ok(mavlink.MAV_CMD_DO_SET_MODE, custom, number, what=f"enter {behaviour} mode",
                            **retry)
        else:
            main, sub = {"mission": (PX4_MAIN_AUTO, PX4_SUB_MISSION), "offboard": (PX4_MAIN_OFFBOARD, 0),
                         "guided": (PX4_MAIN_OFFBOARD, 0), "land": (PX4_MAIN_AUTO, PX4_SUB_LAND)}[behaviour]
            self.command_ok(mavlink.MAV_CMD_DO_SET_MODE, custom, main, sub, what=f"enter {behaviour} mode",
                            **retry)

    def arm(self, arm: bool = True) -> None:
        self.command_ok(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0 if arm else 0.0,
                        what="arm" if arm else "disarm")
        self.wait_until(lambda: self.armed == arm, self.command_timeout_s,
                        "the armed flag in HEARTBEAT" if arm else "disarm")

    # ------------------------------------------------------------------ mission protocol
    def _item_message(self, item, target_system):
        return mavlink.MAVLink_mission_item_int_message(
            target_system, AUTOPILOT_COMPONENT_ID, item.seq, item.frame, item.command, item.current,
            item.autocontinue, item.param1, item.param2, item.param3, item.param4, item.x, item.y,
            item.z, item.mission_type)

    #: Whole-upload attempts when the vehicle cancels a transfer (its re-requests ran out, e.g. on
    #: a lossy link); the mission protocol leaves restarting the operation to the ground station.
    UPLOAD_ATTEMPTS = 3

    def upload_mission(self, items) -> float:
        """Upload ``items`` (MissionItem); returns the wall time taken (raises on failure)."""
        start = time.monotonic()
        for attempt in range(1, self.UPLOAD_ATTEMPTS + 1):
            ack = self._upload_once(list(items))
            if ack.type != mavlink.MAV_MISSION_OPERATION_CANCELLED:
                break
        if ack.type != mavlink.MAV_MISSION_ACCEPTED:
            name = mavlink.enums["MAV_MISSION_RESULT"][ack.type].name \
                if ack.type in mavlink.enums["MAV_MISSION_RESULT"] else ack.type
            tries = f" after {attempt} attempts" if attempt > 1 else ""
            raise BridgeError(f"vehicle rejected the mission upload{tries}: {name}")
        return time.monotonic() - start

    def _upload_once(self, items):
        """One MISSION_COUNT ... MISSION_ACK transfer; returns the vehicle's MISSION_ACK."""
        state = {"ack": None, "requested": set(), "last": time.monotonic()}

        def on_msg(msg):
            mtype = msg.get_type()
            if mtype in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and getattr(msg, "mission_type", 0) == 0:
                seq = msg.seq
                if 0 <= seq < len(items):
                    self.conn.mav.send(self._item_message(items[seq], self.target_system))
                    state["requested"].add(seq)
                    state["last"] = time.monotonic()
            elif mtype == "MISSION_ACK" and getattr(msg, "mission_type", 0) == 0:
                state["ack"] = msg

        start = time.monotonic()
        self.add_listener(on_msg)
        try:
            self.send("mission_count_send", self.target_system, AUTOPILOT_COMPONENT_ID, len(items), 0)
            deadline = start + self.mission_timeout_s
            while state["ack"] is None:
                self.pump(wait_s=0.002)
                now = time.monotonic()
                if not state["requested"] and now - state["last"] > 1.0:
                    # the count (or the first request) was lost: say it again
                    self.send("mission_count_send", self.target_system, AUTOPILOT_COMPONENT_ID, len(items), 0)
                    state["last"] = now
                elif len(items) - 1 in state["requested"] and now - state["last"] > 0.5:
                    # the final item or its MISSION_ACK was lost: the spec has the sender repeat
                    # the last item, which the vehicle acknowledges again
                    self.conn.mav.send(self._item_message(items[-1], self.target_system))
                    state["last"] = now
                if now > deadline:
                    raise BridgeError(f"mission upload did not finish within {self.mission_timeout_s:g} s "
                                      f"({len(state['requested'])} of {len(items)} items requested)")
        finally:
            self.remove_listener(on_msg)
        return state["ack"]

    def download_mission(self) -> tuple[list, float]:
        """Download the vehicle's mission; returns (MissionItem list, wall time)."""
        from linksim.flight.mission_builder import MissionItem

        start = time.monotonic()
        deadline = start + self.mission_timeout_s
        got: dict[int, object] = {}
        count = {"n": None}

        def on_msg(msg):
            mtype = msg.get_type()
            if getattr(msg, "mission_type", 0) != 0:
                return
            if mtype == "MISSION_COUNT":
                count["n"] = msg.count
            elif mtype == "MISSION_ITEM_INT":
                got[msg.seq] = msg

        self.add_listener(on_msg)
        try:
            while count["n"] is None:
                self.send("mission_request_list_send", self.target_system, AUTOPILOT_COMPONENT_ID, 0)
                resend = time.monotonic() + self.item_timeout_s * 4
                while count["n"] is None and time.monotonic() < resend:
                    self.pump(wait_s=0.002)
                if time.monotonic() > deadline:
                    raise BridgeError("mission download: the vehicle never sent MISSION_COUNT")
            for seq in range(count["n"]):
                while seq not in got:
                    self.send("mission_request_int_send", self.target_system, AUTOPILOT_COMPONENT_ID, seq, 0)
                    resend = time.monotonic() + self.item_timeout_s
                    while seq not in got and time.monotonic() < resend:
                        self.pump(wait_s=0.001)
                    if time.monotonic() > deadline:
                        raise BridgeError(f"mission download: item {seq} of {count['n']} never arrived")
            self.send("mission_ack_send", self.target_system, AUTOPILOT_COMPONENT_ID,
                      mavlink.MAV_MISSION_ACCEPTED, 0)
        finally:
            self.remove_listener(on_msg)
        items = [MissionItem(seq=m.seq, command=m.command, frame=m.frame, param1=m.param1,
                             param2=m.param2, param3=m.param3, param4=m.param4, x=m.x, y=m.y,
                             z=m.z, autocontinue=m.autocontinue, current=0,
                             mission_type=getattr(m, "mission_type", 0))
                 for m in (got[s] for s in range(count["n"]))]
        return items, time.monotonic() - start

    # ------------------------------------------------------------------ setpoints
    def send_position_target(self, lat_deg: float, lon_deg: float, rel_alt: float,
                             v_north: float, v_east: float, v_down: float) -> None:
        """SET_POSITION_TARGET_GLOBAL_INT: position (GLOBAL_RELATIVE_ALT_INT) + velocity feed-forward."""
        self.send("set_position_target_global_int_send", int(self.now() * 1000) & 0xFFFFFFFF,
                  self.target_system, AUTOPILOT_COMPONENT_ID,
                  mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, POSITION_TYPE_MASK,
                  int(round(lat_deg * 1e7)), int(round(lon_deg * 1e7)), float(rel_alt),
                  float(v_north), float(v_east), float(v_down), 0.0, 0.0, 0.0, 0.0, 0.0)
