"""Test helpers for the mock autopilot: a plain pymavlink ground station that follows the
MAVLink mission and command protocols (with the client-side retries the spec asks for), a
seeded lossy/faulty UDP relay, and mission builders. Imported by tests/test_mavlink_*.py and
``python -m benchmarks.mavlink``. Everything binds 127.0.0.1 ephemeral ports and bounds every wait.
"""

from __future__ import annotations

import hashlib
import math
import queue
import random
import select
import socket
import threading
import time
from collections import Counter
from contextlib import contextmanager
from dataclasses import dataclass

import linksim.mock_autopilot  # noqa: F401  (sets MAVLINK20 before mavutil is imported)
from linksim.mavproto.dialect import mavlink, mavutil
from linksim.mavproto.local_frame import PX4_SITL_HOME, deg_e7, global_from_ned

M = mavlink


class ProtocolError(AssertionError):
    pass


class GroundStation:
    """A pymavlink ground station (system 255, component 190) on its own UDP socket.

    Sends a GCS heartbeat every ``heartbeat_period`` s (1 Hz by default) from a background
    thread (``pause_heartbeat`` stops it); a receiver thread keeps the socket drained.
    Every received message is kept as the latest of its type; MISSION_ITEM_REACHED,
    NAMED_VALUE_INT, STATUSTEXT and HEARTBEAT are also logged in order.
    """

    def __init__(self, url: str, *, system: int = 255, component: int = 190,
                 signing_key: bytes | None = None, link_id: int = 7, heartbeat: bool = True,
                 heartbeat_period: float = 1.0):
        self.heartbeat_period = heartbeat_period
        self.conn = mavutil.mavlink_connection(url, source_system=system, source_component=component)
        self.mav = self.conn.mav
        if signing_key is not None:
            self.conn.setup_signing(signing_key, sign_outgoing=True, link_id=link_id,
                                    allow_unsigned_callback=lambda mav, msg_id: True)
        self.latest: dict = {}
        self.log: list = []
        self.track: list = []  # every GLOBAL_POSITION_INT received
        self._send_lock = threading.Lock()
        self._hb_enabled = threading.Event()
        self._stop = threading.Event()
        if heartbeat:
            self._hb_enabled.set()
        self._queue: queue.Queue = queue.Queue()
        self._hb_thread = threading.Thread(target=self._heartbeats, daemon=True)
        self._hb_thread.start()
        self._rx_thread = threading.Thread(target=self._receive, daemon=True)
        self._rx_thread.start()

    # ------------------------------------------------------------------ plumbing
    def _heartbeats(self):
        while not self._stop.is_set():
            if self._hb_enabled.is_set():
                self.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))
            self._stop.wait(self.heartbeat_period)

    def pause_heartbeat(self):
        self._hb_enabled.clear()

    def resume_heartbeat(self):
        self._hb_enabled.set()
        self.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))

    def send(self, msg):
        with self._send_lock:
            self.mav.send(msg)

    def send_and_capture(self, msg) -> bytes:
        """Send ``msg`` and return the exact frame sent (signed if a key is set), e.g. to replay
        it later. Atomic with respect to the heartbeat thread, so no later-stamped frame of
        this stream overtakes it."""
        with self._send_lock:
            frame = bytes(msg.pack(self.mav))
            self.conn.write(frame)
            return frame

    def write_raw(self, data: bytes):
        with self._send_lock:
            self.conn.write(data)

    def close(self):
        self._stop.set()
        self._hb_thread.join(2)
        self._rx_thread.join(2)
        self.conn.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _receive(self):
        # A receiver thread keeps the socket drained (as a real GCS does), so the kernel never
        # drops the vehicle's replies while a test is busy elsewhere.
        while not self._stop.is_set():
            try:
                msg = self.conn.recv_msg()
            except OSError:
                msg = None
            if msg is None:
                try:
                    select.select([self.conn.fd], [], [], 0.05)
                except (OSError, ValueError):
                    return
                continue
            if msg.get_type() == "BAD_DATA":
                continue
            self._queue.put(msg)

    def recv(self, timeout: float):
        """One message within ``timeout`` s (None if nothing came)."""
        try:
            msg = self._queue.get(timeout=max(0.0, timeout))
        except queue.Empty:
            return None
        kind = msg.get_type()
        self.latest[kind] = msg
        if kind in ("MISSION_ITEM_REACHED", "NAMED_VALUE_INT", "STATUSTEXT", "HEARTBEAT", "COMMAND_ACK"):
            self.log.append((time.monotonic(), msg))
        elif kind == "GLOBAL_POSITION_INT":
            self.track.append(msg)
        return msg

    def wait(self, types, timeout: float, condition=lambda m: True):
        """The next message of ``types`` satisfying ``condition``; raises TimeoutError."""
        types = (types,) if isinstance(types, str) else tuple(types)
        deadline = time.monotonic() + timeout
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise TimeoutError(f"no {types} within {timeout} s")
            msg = self.recv(remaining)
            if msg is not None and msg.get_type() in types and condition(msg):
                return msg

    def drain(self, duration: float):
        end = time.monotonic() + duration
        while time.monotonic() < end:
            self.recv(end - time.monotonic())

    def wait_heartbeat(self, timeout: float = 5.0):
        return self.wait("HEARTBEAT", timeout, lambda m: m.get_srcComponent() == 1)

    # ------------------------------------------------------------------ commands
    def command(self, command: int, *params, timeout: float = 3.0, retries: int = 3,
                int_frame: int | None = None) -> int:
        """Send COMMAND_LONG (or COMMAND_INT with ``int_frame``) and return the ACK result."""
        p = list(params) + [0.0] * (7 - len(params))
        for attempt in range(retries + 1):
            if int_frame is None:
                self.send(M.MAVLink_command_long_message(1, 1, command, attempt, *p))
            else:
                self.send(M.MAVLink_command_int_message(1, 1, int_frame, command, 0, 0, p[0], p[1], p[2], p[3],
                                                        int(p[4]), int(p[5]), p[6]))
            try:
                ack = self.wait("COMMAND_ACK", timeout / (retries + 1), lambda m: m.command == command)
                return ack.result
            except TimeoutError:
                continue
        raise TimeoutError(f"no COMMAND_ACK for command {command}")

    def arm(self, **kw) -> int:
        return self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, **kw)

    def set_mode(self, flavor: str, name: str, **kw) -> int:
        if flavor == "px4":
            main, sub = {"AUTO_MISSION": (4, 4), "AUTO_LOITER": (4, 3), "AUTO_RTL": (4, 5),
                         "AUTO_LAND": (4, 6), "AUTO_TAKEOFF": (4, 2), "OFFBOARD": (6, 0),
                         "POSCTL": (3, 0), "MANUAL": (1, 0)}[name]
            return self.command(M.MAV_CMD_DO_SET_MODE, 1, main, sub, **kw)
        number = {"STABILIZE": 0, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6, "LAND": 9, "ACRO": 1}[name]
        return self.command(M.MAV_CMD_DO_SET_MODE, 1, number, **kw)

    # ------------------------------------------------------------------ mission protocol
    def upload(self, items: list, *, timeout: float = 10.0, item_timeout: float = 0.3,
               use_int: bool = True, mission_type: int = 0) -> int:
        """Upload ``items`` (dicts of MISSION_ITEM_INT fields); returns the MISSION_ACK type.

        Client side of the protocol: resend MISSION_COUNT while no request came, resend the
        last item while the ACK is missing, otherwise let the vehicle re-request."""
        count = len(items)
        deadline = time.monotonic() + timeout
        self.send(M.MAVLink_mission_count_message(1, 1, count, mission_type))
        requested_any = False
        last_sent = -1
        last_progress = time.monotonic()
        while time.monotonic() < deadline:
            # telemetry keeps arriving, so silence is judged by time, not by an empty receive
            if time.monotonic() - last_progress > item_timeout:
                if not requested_any:
                    self.send(M.MAVLink_mission_count_message(1, 1, count, mission_type))
                elif last_sent == count - 1:
                    self._send_item(items[last_sent], last_sent, use_int, mission_type)
                last_progress = time.monotonic()
            msg = self.recv(min(item_timeout, max(0.0, deadline - time.monotonic())))
            if msg is None:
                continue
            kind = msg.get_type()
            if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and msg.get_srcComponent() == 1:
                requested_any = True
                last_progress = time.monotonic()
                if 0 <= msg.seq < count:
                    last_sent = msg.seq
                    self._send_item(items[msg.seq], msg.seq, use_int and kind == "MISSION_REQUEST_INT",
                                    mission_type)
            elif kind == "MISSION_ACK" and msg.get_srcComponent() == 1:
                if msg.type != M.MAV_MISSION_ACCEPTED or count == 0 or last_sent == count - 1:
                    return msg.type
        raise TimeoutError(f"mission upload of {count} items not acknowledged within {timeout} s")

    def _send_item(self, item: dict, seq: int, use_int: bool, mission_type: int):
        f = dict(item)
        if use_int:
            self.send(M.MAVLink_mission_item_int_message(
                1, 1, seq, f["frame"], f["command"], 1 if seq == 0 else 0, 1, f.get("param1", 0.0),
                f.get("param2", 0.0), f.get("param3", 0.0), f.get("param4", 0.0), int(f.get("x", 0)),
                int(f.get("y", 0)), f.get("z", 0.0), mission_type))
        else:
            scale = 1e7 if f["frame"] in (0, 3, 5, 6, 10, 11) else (1e4 if f["frame"] == 1 else 1.0)
            self.send(M.MAVLink_mission_item_message(
                1, 1, seq, f["frame"], f["command"], 1 if seq == 0 else 0, 1, f.get("param1", 0.0),
                f.get("param2", 0.0), f.get("param3", 0.0), f.get("param4", 0.0),
                f.get("x", 0) / scale, f.get("y", 0) / scale, f.get("z", 0.0), mission_type))

    def download(self, *, timeout: float = 10.0, item_timeout: float = 0.3, use_int: bool = True,
                 mission_type: int = 0) -> list:
        """Download the mission; returns the received MISSION_ITEM(_INT) messages in order."""
        deadline = time.monotonic() + timeout
        count = None
        while count is None:
            if time.monotonic() > deadline:
                raise TimeoutError("no MISSION_COUNT")
            self.send(M.MAVLink_mission_request_list_message(1, 1, mission_type))
            try:
                count = self.wait("MISSION_COUNT", item_timeout, lambda m: m.get_srcComponent() == 1).count
            except TimeoutError:
                pass
        items = []
        want = "MISSION_ITEM_INT" if use_int else "MISSION_ITEM"
        cls = M.MAVLink_mission_request_int_message if use_int else M.MAVLink_mission_request_message
        while len(items) < count:
            if time.monotonic() > deadline:
                raise TimeoutError(f"download stalled at item {len(items)} of {count}")
            self.send(cls(1, 1, len(items), mission_type))
            try:
                msg = self.wait(want, item_timeout, lambda m, s=len(items): m.seq == s)
            except TimeoutError:
                continue
            items.append(msg)
        self.send(M.MAVLink_mission_ack_message(1, 1, M.MAV_MISSION_ACCEPTED, mission_type))
        return items


@contextmanager
def vehicle_and_gcs(flavor: str = "px4", speedup: float = 20.0, **settings):
    """An in-process mock autopilot on a free 127.0.0.1 port and a pymavlink ground station that
    has heard its heartbeat; both stopped afterwards, and the mock must have raised nothing."""
    from linksim.mock_autopilot.autopilot import MockAutopilot
    from linksim.mock_autopilot.settings import AutopilotSettings

    settings.setdefault("takeoff_alt", 10.0)
    ap = MockAutopilot(AutopilotSettings(flavor=flavor, urls=("udpin:127.0.0.1:0",), speedup=speedup,
                                         **settings)).start()
    gs = GroundStation(ap.links[0].client_url())
    try:
        gs.wait_heartbeat()
        yield ap, gs
    finally:
        gs.close()
        ap.stop()
    assert ap.error is None
    assert not ap.probe.events("handler_error"), ap.probe.events("handler_error")


def waypoint(north: float, east: float, alt: float, *, frame: int = 3, hold: float = 0.0,
             radius: float = 0.0, origin=PX4_SITL_HOME) -> dict:
    """A NAV_WAYPOINT at ``north, east`` (m from origin) and ``alt`` (m relative, or AMSL for
    frames 0/5), as MISSION_ITEM_INT fields."""
    if frame == 1:
        return dict(frame=1, command=16, param1=hold, param2=radius, x=round(north * 1e4),
                    y=round(east * 1e4), z=-alt)
    lat, lon = global_from_ned(north, east, origin)
    z = alt + origin.alt if frame in (0, 5) else alt
    return dict(frame=frame, command=16, param1=hold, param2=radius, x=deg_e7(lat), y=deg_e7(lon), z=z)


def speed_item(speed: float) -> dict:
    return dict(frame=2, command=178, param1=1.0, param2=speed, param3=-1.0, x=0, y=0, z=math.nan)


def user_item(n: int, *params) -> dict:
    p = list(params) + [0.0] * (5 - len(params))
    return dict(frame=2, command=31010 + n - 1, param1=p[0], param2=p[1], param3=p[2], param4=p[3],
                x=0, y=0, z=p[4])


def home_item(origin=PX4_SITL_HOME) -> dict:
    return dict(frame=0, command=16, x=deg_e7(origin.lat), y=deg_e7(origin.lon), z=origin.alt)


@dataclass
class FaultModel:
    """Per-datagram fault probabilities of one direction."""

    drop: float = 0.0
    duplicate: float = 0.0
    corrupt: float = 0.0
    reorder: float = 0.0


def message_identity(data: bytes) -> bytes:
    """What identifies a datagram's message independently of when it was sent: a MAVLink 2
    frame without its sequence byte, CRC and signature (which change with every sending);
    anything else as it is."""
    if len(data) >= 12 and data[0] == 0xFD and len(data) >= 12 + data[1]:
        return data[1:4] + data[5:10 + data[1]]
    return data


class FaultyRelay:
    """A UDP relay on 127.0.0.1 between a client and a ``udpin`` vehicle port, injecting seeded
    faults in each direction. Clients connect to ``client_url`` (``udpout:127.0.0.1:PORT``).

    The faults are keyed to the message sequence, not to timing: whether a datagram is dropped
    (corrupted, reordered, duplicated) is drawn from a generator seeded with ``seed``, the
    direction, the message (:func:`message_identity`) and how many times that same message went
    this way before. The k-th MISSION_REQUEST_INT(5) of a run meets the same fate however the
    CPU scheduled the sender, and a resent message gets a fresh draw."""

    def __init__(self, vehicle_port: int, *, uplink: FaultModel = FaultModel(),
                 downlink: FaultModel = FaultModel(), seed: int = 0):
        self.vehicle_addr = ("127.0.0.1", vehicle_port)
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind(("127.0.0.1", 0))
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.bind(("127.0.0.1", 0))
        self.port = self.front.getsockname()[1]
        self.uplink, self.downlink = uplink, downlink
        self.seed = seed
        self._occurrences: dict = {}
        self.up, self.down = Counter(), Counter()  # forwarded, dropped, duplicated, corrupted, reordered
        self._client = None
        self._held = {"up": None, "down": None}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    @property
    def client_url(self) -> str:
        return f"udpout:127.0.0.1:{self.port}"

    @property
    def mavsdk_url(self) -> str:
        return f"udpout://127.0.0.1:{self.port}"

    def _draws(self, data: bytes, direction: str) -> random.Random:
        """The generator of this datagram's faults (see the class docstring)."""
        identity = message_identity(data)
        key = (direction, identity)
        k = self._occurrences.get(key, 0)
        self._occurrences[key] = k + 1
        digest = hashlib.blake2b(identity, digest_size=16,
                                 key=f"{self.seed}/{direction}/{k}".encode()).digest()
        return random.Random(int.from_bytes(digest, "big"))

    def _forward(self, data: bytes, direction: str):
        model, stats = (self.uplink, self.up) if direction == "up" else (self.downlink, self.down)
        sock, addr = (self.back, self.vehicle_addr) if direction == "up" else (self.front, self._client)
        if addr is None:
            return
        r = self._draws(data, direction)
        if r.random() < model.drop:
            stats["dropped"] += 1
            return
        if r.random() < model.corrupt and data:
            buf = bytearray(data)
            for _ in range(1 + r.randrange(3)):
                buf[r.randrange(len(buf))] ^= 1 << r.randrange(8)
            data = bytes(buf)
            stats["corrupted"] += 1
        if r.random() < model.reorder and self._held[direction] is None:
            self._held[direction] = data  # sent after the next datagram
            stats["reordered"] += 1
            return
        copies = 2 if r.random() < model.duplicate else 1
        stats["duplicated"] += copies - 1
        for _ in range(copies):
            sock.sendto(data, addr)
            stats["forwarded"] += 1
        held, self._held[direction] = self._held[direction], None
        if held is not None:
            sock.sendto(held, addr)
            stats["forwarded"] += 1

    def _run(self):
        while not self._stop.is_set():
            ready = select.select([self.front, self.back], [], [], 0.05)[0]
            for sock in ready:
                try:
                    data, addr = sock.recvfrom(65535)
                except OSError:
                    continue
                if sock is self.front:
                    self._client = addr
                    self._forward(data, "up")
                else:
                    self._forward(data, "down")

    def close(self):
        self._stop.set()
        self._thread.join(2)
        self.front.close()
        self.back.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def cpu_share(duration: float = 0.2) -> float:
    """The fraction of one core this thread gets now: CPU time over wall time of a short busy
    loop (1 on an idle machine, about 1/3 with two other busy processes per core)."""
    wall0, cpu0 = time.monotonic(), time.thread_time()
    while time.monotonic() - wall0 < duration:
        sum(range(1000))
    return (time.thread_time() - cpu0) / max(1e-9, time.monotonic() - wall0)


def load_factor(limit: float = 8.0) -> float:
    """How many times slower than on an idle machine this process runs now (1 <= f <= limit):
    the factor by which a test scales the wall-clock budgets it judges a live link by."""
    return min(limit, 1.0 / max(cpu_share(), 1.0 / limit))


def scaled_speedup(base: float, floor: float = 1.0) -> float:
    """``base`` divided by the measured :func:`load_factor` (at least ``floor``): a sped-up
    simulation asks K times real time of the client that follows it, so on a starved machine
    the test asks less (the simulated flight it judges is the same)."""
    return max(floor, base / load_factor())


def set_mavsdk_timeout(mavsdk_instance, seconds: float) -> None:
    """Set MAVSDK's timeout of one protocol step (default 0.5 s; commands and each step of a
    mission transfer are retried a few times on it). The 4.x Python binding does not wrap the
    C library's ``mavsdk_set_timeout_s`` (MAVSDK's ``Mavsdk::set_timeout_s``), so it is called
    through ctypes on the instance's handle."""
    import ctypes

    inner = getattr(mavsdk_instance, "_mavsdk", mavsdk_instance)  # asyncio wrapper -> binding
    fn = inner._lib.mavsdk_set_timeout_s
    fn.argtypes, fn.restype = [ctypes.c_void_p, ctypes.c_double], None
    fn(inner._handle, float(seconds))
