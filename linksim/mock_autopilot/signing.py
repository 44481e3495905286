"""MAVLink 2 message signing: verification of incoming frames, and counters (key files:
:mod:`foundation.keys`).

Spec: https://mavlink.io/en/guide/message_signing.html. A signed frame ends with
``link_id (1) | timestamp (6, units of 10 µs since 2015-01-01 UTC) | signature (6)`` where the
signature is the first 48 bits of SHA-256(secret_key + frame-without-signature).

Policy of the mock (as ArduPilot's): with a key, every link requires signed frames except the
links explicitly allowed unsigned (for clients without signing, e.g. MAVSDK). On any link a
signed frame is verified, and rejected if

- ``bad_signature``: the signature does not match the key;
- ``replayed``: its timestamp is not newer than the last accepted one of the same
  (link_id, system, component) stream, or a new stream starts more than 60 s behind the
  vehicle's timestamp;

and on a signing-required link an unsigned frame is rejected (``unsigned``), except
RADIO_STATUS, which radios inject unsigned (the spec recommends accepting it).

pymavlink's own check is not used: it records a stream's timestamp *before* checking the
signature, so one forged frame with a large timestamp would lock a stream out. Here the
timestamp is only advanced by a frame whose signature verified.
"""

from __future__ import annotations

import enum
import hashlib
import struct
import time
from dataclasses import asdict, dataclass, field

from linksim.mavproto.dialect import mavlink

#: 2015-01-01T00:00:00Z as a Unix time (the signing epoch).
SIGNING_EPOCH_UNIX = 1420070400
SIGNATURE_BLOCK = 13  # link_id + timestamp + signature
NEW_STREAM_MAX_AGE = 6_000_000  # 60 s in 10 µs units
UNSIGNED_ALLOWED_MSG_IDS = frozenset({mavlink.MAVLINK_MSG_ID_RADIO_STATUS})


def signing_timestamp(unix_time: float | None = None) -> int:
    """The signing timestamp for a Unix time (now by default), in 10 µs since 2015-01-01."""
    t = time.time() if unix_time is None else unix_time
    return int((t - SIGNING_EPOCH_UNIX) * 100_000)


def frame_signature(key: bytes, frame_without_signature: bytes) -> bytes:
    """The 6-byte signature of a frame (everything up to and including the timestamp)."""
    return hashlib.sha256(key + frame_without_signature).digest()[:6]


class Verdict(enum.Enum):
    """What the signing policy decided about one frame; a rejection's value names its counter
    and its event (``rejected_<value>``)."""

    ACCEPTED = "ok"
    UNSIGNED = "unsigned"
    BAD_SIGNATURE = "bad_signature"
    REPLAYED = "replayed"


@dataclass
class SigningCounters:
    """How many frames each verdict applied to (on one link, or summed)."""

    accepted_signed: int = 0
    accepted_unsigned: int = 0  # on an unsigned-allowed link, or without a key
    rejected_unsigned: int = 0
    rejected_bad_signature: int = 0
    rejected_replayed: int = 0

    @property
    def rejected(self) -> int:
        return self.rejected_unsigned + self.rejected_bad_signature + self.rejected_replayed

    def count_rejection(self, verdict: Verdict) -> int:
        """Count one frame rejected with ``verdict``; returns that verdict's total."""
        counter = "rejected_" + verdict.value
        setattr(self, counter, getattr(self, counter) + 1)
        return getattr(self, counter)

    def __add__(self, other: "SigningCounters") -> "SigningCounters":
        return SigningCounters(**{k: getattr(self, k) + getattr(other, k) for k in self.__dataclass_fields__})

    def to_dict(self) -> dict:
        return {**asdict(self), "rejected": self.rejected}


@dataclass
class SignatureVerifier:
    """Verifies signed frames against one key; stream timestamps are shared by all links."""

    key: bytes
    timestamp: int = field(default_factory=signing_timestamp)  # the vehicle's own timestamp
    streams: dict = field(default_factory=dict)  # (link_id, system, component) -> timestamp

    def verify(self, frame: bytes, system: int, component: int) -> Verdict:
        """ACCEPTED, BAD_SIGNATURE or REPLAYED for a signed frame."""
        if len(frame) < SIGNATURE_BLOCK + 12:
            return Verdict.BAD_SIGNATURE
        link_id = frame[-13]
        low, high = struct.unpack("<IH", frame[-12:-6])
        ts = low | (high << 32)
        if frame_signature(self.key, bytes(frame[:-6])) != bytes(frame[-6:]):
            return Verdict.BAD_SIGNATURE
        self.timestamp = max(self.timestamp, signing_timestamp())
        stream = (link_id, system, component)
        last = self.streams.get(stream)
        if last is not None:
            if ts <= last:
                return Verdict.REPLAYED
        elif ts + NEW_STREAM_MAX_AGE < self.timestamp:
            return Verdict.REPLAYED
        self.streams[stream] = ts
        self.timestamp = max(self.timestamp, ts)
        return Verdict.ACCEPTED


def is_signed(msg) -> bool:
    """Whether a parsed MAVLink 2 frame carries a signature block."""
    header = getattr(msg, "_header", None)
    return bool(header is not None and header.incompat_flags & mavlink.MAVLINK_IFLAG_SIGNED)
