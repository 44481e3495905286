"""Links: a pymavlink connection string opened for the vehicle, with our own receive path.

Sending goes through the pymavlink connection (``udpin:``, ``udpout:``, ``tcp:``, ``tcpin:``,
serial devices, ...), which signs outgoing frames when a key is set. Receiving does not use
``recv_msg``: each UDP datagram is parsed on its own (a corrupt datagram cannot desynchronise
the next one), every frame is checked (bad data, MAVLink 1, signature policy) and counted, and a
``udpin`` peer is only added to the reply set once it sent a valid, accepted MAVLink frame, so
random datagrams from elsewhere neither crash the link nor redirect its telemetry.
"""

from __future__ import annotations

import errno
import socket
import time
from dataclasses import asdict, dataclass, field

from linksim.mavproto.dialect import mavlink, mavutil
from linksim.mavproto.urls import url_problem
from linksim.mock_autopilot.signing import (UNSIGNED_ALLOWED_MSG_IDS, SignatureVerifier, SigningCounters,
                                            Verdict, is_signed, signing_timestamp)

MAX_DATAGRAMS_PER_POLL = 256
#: Wall seconds after which a ``udpin`` peer that sent nothing valid is forgotten: telemetry to
#: it stops (a client that went away costs nothing) until it sends a valid frame again.
PEER_TIMEOUT_S = 30.0


class LinkError(ValueError):
    """A link could not be opened; one line naming the connection string."""


@dataclass
class LinkStats:
    datagrams: int = 0
    bytes: int = 0
    messages: int = 0  # accepted frames
    bad_data: int = 0  # undecodable bytes or frames (CRC, length, unknown prefix)
    unknown: int = 0  # valid frames of message ids the dialect does not know
    mavlink1: int = 0  # MAVLink 1 frames (dropped: the mock speaks MAVLink 2 only)
    sent: int = 0
    signing: SigningCounters = field(default_factory=SigningCounters)

    def to_dict(self) -> dict:
        return {**asdict(self), "signing": self.signing.to_dict()}


@dataclass(frozen=True)
class LinkInfo:
    """Where a link is: its connection string, local socket address, and signing policy."""

    url: str
    host: str | None
    port: int | None
    signing_required: bool

    def client_url(self, style: str = "pymavlink") -> str:
        """The connection string a client on this machine uses to reach a ``udpin``/``tcpin``
        link: ``pymavlink`` (``udpout:127.0.0.1:PORT``) or ``mavsdk`` (``udpout://...``)."""
        if self.port is None:
            raise ValueError(f"link {self.url!r} has no local port")
        host = "127.0.0.1" if self.host in (None, "0.0.0.0", "") else self.host
        if self.url.startswith("tcpin:"):
            return f"tcp:{host}:{self.port}" if style == "pymavlink" else f"tcpout://{host}:{self.port}"
        return f"udpout:{host}:{self.port}" if style == "pymavlink" else f"udpout://{host}:{self.port}"

    def to_dict(self) -> dict:
        return asdict(self)


def _refuse_bound_udp_port(url: str) -> None:
    """Raise LinkError if the ``udpin``/``udp`` port of ``url`` is already bound by another
    socket. pymavlink binds with SO_REUSEADDR, with which Linux lets a second autopilot bind the
    same UDP port and silently take its traffic; a probe bound without it fails instead."""
    if not url.startswith(("udpin:", "udp:")):
        return
    host, _, port = url.split(":", 1)[1].rpartition(":")
    if int(port) == 0:
        return
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        probe.bind((host, int(port)))
    except OSError as err:
        if err.errno == errno.EADDRINUSE:
            raise LinkError(f"connection string '{url}': UDP port {port} is already in use (another "
                            f"autopilot or program is bound to it); choose another port") from None
        raise LinkError(f"connection string '{url}': cannot open ({err.strerror or err})") from None
    finally:
        probe.close()


def _reset_parser(parser) -> None:
    parser.buf = bytearray()
    parser.buf_index = 0
    parser.expected_length = mavlink.HEADER_LEN_V1 + 2
    parser.have_prefix_error = False


def link_totals(links) -> dict:
    """Frames received and dropped over all ``links``, and the drops by cause (SYS_STATUS)."""
    signing = sum((link.stats.signing for link in links), SigningCounters())
    bad_data = sum(link.stats.bad_data for link in links)
    dropped = bad_data + sum(link.stats.mavlink1 for link in links) + signing.rejected
    return {"received": dropped + sum(link.stats.messages for link in links), "dropped": dropped,
            "bad_data": bad_data, "rejected_unsigned": signing.rejected_unsigned,
            "rejected_bad_signature": signing.rejected_bad_signature,
            "rejected_replayed": signing.rejected_replayed}


class Link:
    """One open connection of the vehicle."""

    def __init__(self, url: str, index: int, *, system: int, component: int,
                 key: bytes | None = None, allow_unsigned: bool = False,
                 verifier: SignatureVerifier | None = None, peer_timeout: float = PEER_TIMEOUT_S):
        problem = url_problem(url)
        if problem:
            raise LinkError(problem)
        _refuse_bound_udp_port(url)
        self.url, self.index = url, index
        self.peer_timeout = peer_timeout
        self._peer_seen: dict = {}  # udpin peer -> monotonic time of its last valid frame
        self._next_expiry = 0.0
        self.system, self.component = system, component
        self.signing_required = key is not None and not allow_unsigned
        self.verifier = verifier
        self.stats = LinkStats()
        self.on_reject = None  # callable(link, verdict, total, msg) set by the autopilot
        self.new_peer = False  # set when a udpin peer first sends a valid frame
        try:
            self.conn = mavutil.mavlink_connection(url, source_system=system, source_component=component,
                                                   autoreconnect=False)
        except Exception as err:  # pymavlink raises many kinds (socket, serial, value errors)
            raise LinkError(f"connection string '{url}': cannot open ({err})") from None
        self.mav = self.conn.mav
        if self.signing_required:
            self.mav.signing.secret_key = key
            self.mav.signing.link_id = index & 0xFF
            self.mav.signing.sign_outgoing = True
            self.mav.signing.timestamp = signing_timestamp()
        self.parser = mavlink.MAVLink(None, srcSystem=system, srcComponent=component)
        self.parser.robust_parsing = True
        self._udp = isinstance(self.conn, mavutil.mavudp)
        if self._udp:
            try:  # room for bursts (the kernel caps this at net.core.rmem_max)
                self.conn.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            except OSError:
                pass
            if self.conn.udp_server:
                self.conn.clients = set()  # filled only by peers that sent valid frames

    # ------------------------------------------------------------------ info
    def info(self) -> LinkInfo:
        host = port = None
        sock = None
        if self._udp:
            sock = self.conn.port
        elif isinstance(self.conn, mavutil.mavtcpin):
            sock = self.conn.listen
        elif isinstance(self.conn, mavutil.mavtcp):
            sock = self.conn.port
        if sock is not None:
            try:
                host, port = sock.getsockname()[:2]
            except OSError:
                pass
            if port == 0:
                port = None
        return LinkInfo(self.url, host, port, self.signing_required)

    def fileno(self) -> int | None:
        fd = self.conn.port.fileno() if self._udp else getattr(self.conn, "fd", None)
        return fd if isinstance(fd, int) and fd >= 0 else None

    def refresh_signing_clock(self) -> None:
        """Keep the outgoing signing timestamp at or above the wall clock (pymavlink only adds 1
        per frame)."""
        if self.mav.signing.sign_outgoing:
            self.mav.signing.timestamp = max(self.mav.signing.timestamp, signing_timestamp())

    # ------------------------------------------------------------------ I/O
    def forget_silent_peers(self, now: float) -> None:
        """Drop the ``udpin`` peers silent for longer than :attr:`peer_timeout` at monotonic
        time ``now``."""
        gone = [addr for addr, seen in self._peer_seen.items() if now - seen > self.peer_timeout]
        for addr in gone:
            del self._peer_seen[addr]
            self.conn.clients.discard(addr)
            self.conn.clients_last_alive.pop(addr, None)

    def send(self, msg) -> None:
        if self._peer_seen:
            now = time.monotonic()
            if now >= self._next_expiry:  # at most once a second
                self._next_expiry = now + 1.0
                self.forget_silent_peers(now)
        if self._udp and self.conn.udp_server and not self.conn.clients:
            return  # nobody to send to yet: skip the packing
        try:
            self.mav.send(msg)
            self.stats.sent += 1
        except (OSError, mavlink.MAVError):
            pass  # a send that fails (no peer yet, buffer full) is dropped like a lost datagram

    def receive(self) -> list:
        """Accepted messages from everything waiting on the link (non-blocking)."""
        out: list = []
        for _ in range(MAX_DATAGRAMS_PER_POLL):
            try:
                if self._udp:
                    data, addr = self.conn.port.recvfrom(65535)
                else:
                    data, addr = self.conn.recv(4096), None
            except OSError:  # nothing more waiting (EAGAIN), a refused or a broken connection
                break
            if not data:
                break
            if isinstance(data, str):
                data = data.encode("latin-1")
            self.stats.datagrams += 1
            self.stats.bytes += len(data)
            accepted = self._parse(data)
            if self._udp:
                _reset_parser(self.parser)
                if accepted and addr is not None and self.conn.udp_server:
                    if addr not in self.conn.clients:
                        self.new_peer = True
                    self.conn.clients.add(addr)
                    self.conn.clients_last_alive[addr] = 0.0
                    self._peer_seen[addr] = time.monotonic()
            out.extend(accepted)
        return out

    def _parse(self, data: bytes) -> list:
        try:
            msgs = self.parser.parse_buffer(bytearray(data)) or []
        except Exception:  # robust parsing should not raise; never let a datagram kill the link
            _reset_parser(self.parser)
            self.stats.bad_data += 1
            return []
        accepted = []
        for msg in msgs:
            if isinstance(msg, mavlink.MAVLink_bad_data):
                self.stats.bad_data += 1
                continue
            if isinstance(msg, mavlink.MAVLink_unknown):
                self.stats.unknown += 1
                continue
            buf = msg.get_msgbuf()
            if not buf or buf[0] != mavlink.PROTOCOL_MARKER_V2:
                self.stats.mavlink1 += 1
                continue
            if msg.get_srcSystem() == self.system and msg.get_srcComponent() == self.component:
                continue  # our own frame echoed back
            verdict = self._check_signature(msg, bytes(buf))
            if verdict is not Verdict.ACCEPTED:
                total = self.stats.signing.count_rejection(verdict)
                if self.on_reject is not None:
                    self.on_reject(self, verdict, total, msg)
                continue
            self.stats.messages += 1
            accepted.append(msg)
        return accepted

    def _check_signature(self, msg, buf: bytes) -> Verdict:
        """The signing policy's verdict on one frame (acceptances are counted here)."""
        c = self.stats.signing
        if is_signed(msg):
            if self.verifier is None:
                c.accepted_unsigned += 1  # no key: the signature cannot be checked
                return Verdict.ACCEPTED
            verdict = self.verifier.verify(buf, msg.get_srcSystem(), msg.get_srcComponent())
            if verdict is Verdict.ACCEPTED:
                c.accepted_signed += 1
            return verdict
        if self.signing_required and msg.get_msgId() not in UNSIGNED_ALLOWED_MSG_IDS:
            return Verdict.UNSIGNED
        c.accepted_unsigned += 1
        return Verdict.ACCEPTED

    def close(self) -> None:
        try:
            self.conn.close()
        except OSError:
            pass
