"""MAVLink 2 signing key files, read by both ends of a signed link (the mock autopilot and the
bridge load the same file). The signing itself: :mod:`linksim.mock_autopilot.signing` (verification
on the vehicle) and pymavlink's ``setup_signing`` (the bridge)."""

from __future__ import annotations

import os
import stat
from pathlib import Path

from foundation.io import write_bytes_atomic

#: A key file holds at most 64 hex digits and whitespace; more is not a key.
MAX_KEY_FILE_BYTES = 4096


class SigningKeyError(ValueError):
    """A signing key file is unreadable or malformed (one-line message naming the file)."""


def load_key(path: str | Path) -> bytes:
    """Read a 32-byte signing key: a file of exactly 32 raw bytes, or 64 hex digits (whitespace
    around them allowed)."""
    path = Path(path)
    try:
        # as foundation.io reads every input, with the messages of a signing key: a regular file
        # only, opened without blocking, so a FIFO or a device is refused instead of waited on
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
        try:
            mode = os.fstat(fd).st_mode
            if not stat.S_ISREG(mode):
                raise SigningKeyError(f"{path}: not a regular file; a signing key file must be one")
            data = os.read(fd, MAX_KEY_FILE_BYTES + 1)
        finally:
            os.close(fd)
    except FileNotFoundError:
        raise SigningKeyError(f"{path}: no such signing key file") from None
    except OSError as err:
        raise SigningKeyError(f"{path}: cannot read signing key ({err.strerror})") from None
    if len(data) == 32:
        return data
    text = data.strip()
    if len(text) == 64:
        try:
            return bytes.fromhex(text.decode("ascii"))
        except (UnicodeDecodeError, ValueError):
            pass
    raise SigningKeyError(
        f"{path}: a signing key must be 32 raw bytes or 64 hex digits, got {len(data)} bytes")


def write_key(path: str | Path, key: bytes) -> Path:
    """Write ``key`` (32 bytes) as 64 hex digits and a newline, atomically, readable by the owner
    only (from the start: the temporary file is 0600 too); raises ``foundation.io.FileError``."""
    if len(key) != 32:
        raise ValueError(f"a signing key is 32 bytes, got {len(key)}")
    return write_bytes_atomic(path, (key.hex() + "\n").encode("ascii"), "signing key", mode=0o600)
