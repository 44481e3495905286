"""Key files: one reader for the plan's HMAC key (``--sign-key``, :data:`PLAN_SIGNING`) and the
MAVLink 2 signing key (``--signing-key``, :data:`MAVLINK_SIGNING`); README, "Key files".

The file to make is 32 random bytes as 64 hex digits and a newline (:func:`write_key`): both
consumers take it. MAVLink needs exactly 32 bytes (raw, or 64 hex digits decoded); the plan's
HMAC takes the file's bytes as they are, at least 16, so every key file signs and verifies plans
exactly as it always did (a hex file's text is the HMAC key, not the bytes it spells).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from foundation.io import FileError, read_file_bytes, write_text_atomic

#: Length of a MAVLink 2 signing key, bytes.
MAVLINK_KEY_BYTES = 32


class KeyFileError(FileError):
    """A key file is unreadable or malformed (one-line message naming the file)."""


@dataclass(frozen=True)
class KeyUse:
    """What a consumer takes from a key file: ``what`` names the file in messages (and its size
    cap, :data:`foundation.io.MAX_INPUT_BYTES`); ``exact``: a key of exactly ``size`` bytes, raw
    or as ``2 * size`` hex digits; else the file's raw bytes, at least ``size``."""

    what: str
    size: int
    exact: bool


PLAN_SIGNING = KeyUse("key file", 16, exact=False)
MAVLINK_SIGNING = KeyUse("signing key file", MAVLINK_KEY_BYTES, exact=True)


def read_key_file(path: str | Path | None, use: KeyUse) -> bytes | None:
    """The key ``use`` takes from the file at ``path`` (None for no path, or an empty one, as a
    command line leaves an option); raises :class:`KeyFileError` with one line naming the file."""
    if not path:
        return None
    data = read_file_bytes(path, KeyFileError, use.what)
    if use.exact:
        return _exact_key(path, data, use.size)
    if len(data) < use.size:
        raise KeyFileError(f"{path}: a signing key must hold at least {use.size} bytes, this file has {len(data)}")
    return data


def _exact_key(path, data: bytes, size: int) -> bytes:
    """``data`` as a key of ``size`` bytes: the bytes themselves, or the hex digits they hold."""
    if len(data) == size:
        return data
    try:
        key = bytes.fromhex(data.strip().decode("ascii")) if len(data.strip()) == 2 * size else b""
    except (UnicodeDecodeError, ValueError):
        key = b""
    if len(key) != size:  # fromhex also skips blanks between digits: count what they spell
        raise KeyFileError(f"{path}: a signing key must be {size} raw bytes or {2 * size} hex digits, "
                           f"got {len(data)} bytes")
    return key


def write_key(path: str | Path, key: bytes) -> Path:
    """Write ``key`` (32 bytes) as 64 hex digits and a newline, readable by the owner only."""
    if len(key) != MAVLINK_KEY_BYTES:
        raise ValueError(f"a signing key is {MAVLINK_KEY_BYTES} bytes, got {len(key)}")
    return write_text_atomic(path, key.hex() + "\n", "signing key file", mode=0o600)
