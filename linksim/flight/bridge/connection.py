"""The bridge's core: the MAVLink 2 link, the vehicle's clock, the message loop, the command
protocol and the ``.tlog`` recording.

The bridge is a ground station (system 255, component 190) and runs a single-threaded loop:
it drains incoming messages, hands each to the services (telemetry records it, a mission
transfer or a procedure may listen for it), and sends its HEARTBEAT once per second of the
*vehicle's* clock (which runs K times faster than the wall clock in a sped-up simulation, so a
link-loss failsafe measured on that clock never fires).

**Clock.** All recorded times are the vehicle's ``time_boot_ms`` (s). Messages without one
(BATTERY_STATUS, MISSION_ITEM_REACHED, STATUSTEXT) are stamped with the latest vehicle time
received, which lags by at most one telemetry period. Between messages the vehicle time is
extrapolated at the measured clock rate.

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
from pathlib import Path

from linksim.mavproto.dialect import mavlink, mavutil
from foundation.io import AtomicOutput

GCS_SYSTEM_ID = 255
GCS_COMPONENT_ID = mavlink.MAV_COMP_ID_MISSIONPLANNER
AUTOPILOT_COMPONENT_ID = 1
#: The vehicle's flavour by its HEARTBEAT.autopilot ("other" for any else).
FLAVOR_OF_AUTOPILOT = {mavlink.MAV_AUTOPILOT_PX4: "px4",
                       mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA: "ardupilot"}


class BridgeError(RuntimeError):
    """The vehicle did not do what the bridge asked, or the link failed; ``str(err)`` is one line."""


def result_name(enum: str, value: int):
    """The name of ``value`` in the MAVLink enum ``enum`` (the number if it has none)."""
    entries = mavlink.enums[enum]
    return entries[value].name if value in entries else value


class TlogWriter:
    """A ``.tlog`` of both directions: uint64 big-endian wall-clock µs + the MAVLink frame.

    Written to a temporary file next to it and moved into place when closed
    (:class:`foundation.io.AtomicOutput`), so a reader never sees a partial log."""

    def __init__(self, path):
        self._out = AtomicOutput(Path(path), "telemetry log")
        self._fh = open(self._out.temporary, "wb")

    def write(self, msg) -> None:
        buf = msg.get_msgbuf()
        if buf:
            usec = int(time.time() * 1e6) & ~3
            self._fh.write(struct.pack(">Q", usec) + bytes(buf))

    def close(self, keep: bool) -> None:
        """Close the log (once, when the link closes); move it into place (``keep``) or remove it
        (a flight not completed leaves no partial output)."""
        self._fh.close()
        if keep:
            self._out.commit()
        else:
            self._out.discard()


def open_connection(url: str):
    """A pymavlink connection as the ground station, with a large UDP receive buffer."""
    try:
        conn = mavutil.mavlink_connection(url, source_system=GCS_SYSTEM_ID,
                                          source_component=GCS_COMPONENT_ID,
                                          autoreconnect=False, robust_parsing=True)
    except Exception as err:  # pymavlink raises a variety of socket and value errors
        raise BridgeError(f"cannot open MAVLink connection {url!r}: {err}") from None
    sock = getattr(conn, "port", None)
    if hasattr(sock, "setsockopt"):
        # a sped-up vehicle sends in bursts: a large receive buffer keeps a busy bridge from
        # losing datagrams (the kernel caps the value at net.core.rmem_max)
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 8 * 1024 * 1024)
        except OSError:
            pass
    return conn


#: Wall seconds without the vehicle's HEARTBEAT after which the link counts as lost (PX4's
#: COM_DL_LOSS_T default; the vehicle sends one per second).
LINK_TIMEOUT_S = 10.0


class Connection:
    """The link to one vehicle: its clock, the message loop and the command protocol."""

    def __init__(self, url: str, *, signing_key: bytes | None = None, tlog=None,
                 command_timeout_s: float = 5.0, mission_timeout_s: float = 60.0,
                 item_timeout_s: float = 0.25, link_timeout_s: float = LINK_TIMEOUT_S):
        self.url = url
        self.conn = open_connection(url)
        self.link_timeout_s = link_timeout_s
        self._vehicle_heartbeat_wall: float | None = None  # monotonic time of the target's last HEARTBEAT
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
        self.target_system: int | None = None
        self.autopilot_type: int | None = None
        self.base_mode = 0
        self.custom_mode = 0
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

    def close(self, keep_tlog: bool = True) -> None:
        try:
            self.conn.close()
        finally:
            if self.tlog:
                self.tlog.close(keep_tlog)

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        self.close(keep_tlog=exc_type is None)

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

    # ------------------------------------------------------------------ the message loop
    def pump(self, wait_s: float = 0.0, max_messages: int | None = None) -> None:
        """Handle the messages waiting (after up to ``wait_s`` for the first), at most
        ``max_messages`` of them (None: all)."""
        if wait_s > 0:
            self.conn.select(wait_s)
        handled = 0
        while max_messages is None or handled < max_messages:
            msg = self.conn.recv_msg()
            if msg is None:  # judged only on an empty queue: a heartbeat still queued is not lost
                self._check_link()
                break
            handled += 1
            self._handle(msg)
        self.heartbeat_tick()

    def _check_link(self) -> None:
        """Raise :class:`BridgeError` once the vehicle's HEARTBEAT is missing for longer than
        :attr:`link_timeout_s` (the vehicle died, or the link did)."""
        if self._vehicle_heartbeat_wall is None:
            return
        silent = time.monotonic() - self._vehicle_heartbeat_wall
        if silent > self.link_timeout_s:
            raise BridgeError(f"lost the autopilot's HEARTBEAT on {self.url!r}: none for {silent:.1f} s "
                              f"(link timeout {self.link_timeout_s:g} s)")

    def _handle(self, msg) -> None:
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            return
        if self.tlog:
            self.tlog.write(msg)
        self._count(mtype)
        src = msg.get_srcSystem()
        if mtype == "HEARTBEAT":
            self._on_heartbeat(msg, src)
            return
        if self.target_system is not None and src != self.target_system:
            return
        boot_ms = getattr(msg, "time_boot_ms", None)
        if boot_ms is not None:
            self._note_time(boot_ms)
        if mtype == "COMMAND_ACK":
            self._acks[msg.command] = msg
        self._record(msg, mtype, self.vehicle_time)
        for listener in list(self._listeners):
            listener(msg)

    def _count(self, mtype: str) -> None:
        """Count a received message (the telemetry service keeps the counts)."""

    def _record(self, msg, mtype: str, t: float) -> None:
        """Record a message from the target at vehicle time ``t`` (the telemetry service does)."""

    def _on_heartbeat(self, msg, src: int) -> None:
        if msg.get_srcComponent() == AUTOPILOT_COMPONENT_ID and msg.autopilot != mavlink.MAV_AUTOPILOT_INVALID:
            if self.target_system is None:
                self.target_system = src
                self.conn.target_system = src
                self.conn.target_component = AUTOPILOT_COMPONENT_ID
            if src == self.target_system:
                self._vehicle_heartbeat_wall = time.monotonic()
                self.autopilot_type = msg.autopilot
                self.base_mode, self.custom_mode = msg.base_mode, msg.custom_mode

    def add_listener(self, listener) -> None:
        """Call ``listener(msg)`` for every message from the vehicle from now on."""
        self._listeners.append(listener)

    def remove_listener(self, listener) -> None:
        self._listeners.remove(listener)

    def wait_until(self, predicate, timeout_s: float, what: str):
        """Pump until ``predicate()`` is truthy (returned) or ``timeout_s`` wall seconds pass."""
        deadline = time.monotonic() + timeout_s
        while True:
            self.pump()
            value = predicate()
            if value:
                return value
            if time.monotonic() > deadline:
                raise BridgeError(f"timed out after {timeout_s:g} s waiting for {what}")
            self.conn.select(0.002)

    # ------------------------------------------------------------------ vehicle identity
    @property
    def armed(self) -> bool:
        return bool(self.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def flavor(self) -> str:
        return FLAVOR_OF_AUTOPILOT.get(self.autopilot_type, "other")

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

    # ------------------------------------------------------------------ command protocol
    def command(self, command: int, *params: float) -> int:
        """Send COMMAND_LONG until acknowledged (IN_PROGRESS counts); returns the MAV_RESULT
        (raises after ``command_timeout_s``)."""
        p = list(params) + [0.0] * (7 - len(params))
        timeout_s = self.command_timeout_s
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
                if ack is not None:
                    return ack.result
            if time.monotonic() > deadline:
                raise BridgeError(f"command {command} not acknowledged within {timeout_s:g} s")
            confirmation = min(confirmation + 1, 255)

    def command_ok(self, command: int, *params: float, what: str, retries_when_rejected: int = 0,
                   before_retry=None) -> None:
        """:meth:`command`, raising unless accepted. TEMPORARILY_REJECTED means "try again later"
        (MAVLink command protocol): with ``retries_when_rejected`` the command is sent again after
        calling ``before_retry`` (e.g. to stream more setpoints first)."""
        result = self.command(command, *params)
        for _ in range(retries_when_rejected):
            if result != mavlink.MAV_RESULT_TEMPORARILY_REJECTED:
                break
            if before_retry is not None:
                before_retry()
            result = self.command(command, *params)
        if result not in (mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_IN_PROGRESS):
            raise BridgeError(f"vehicle refused to {what}: {result_name('MAV_RESULT', result)}")
