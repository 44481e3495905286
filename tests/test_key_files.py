"""Key files (README, "Key files"): one reader for the plan's HMAC key and the MAVLink signing
key. The file write_key makes serves both; each consumer still reads the forms it always read,
and a plan key file signs plans exactly as before (the HMAC is over the file's bytes)."""

import hashlib
import hmac
import json
import os

import pytest

from foundation.keys import MAVLINK_SIGNING, PLAN_SIGNING, KeyFileError, read_key_file, write_key
from planner.plan import PLAN_HASH_KEYS, check_integrity, plan_to_dict, seal_plan_document

KEY = bytes(range(1, 33))


def test_written_key_file_serves_both_consumers(tmp_path):
    path = write_key(tmp_path / "key", KEY)
    assert path.read_text() == KEY.hex() + "\n" and (os.stat(path).st_mode & 0o777) == 0o600
    assert read_key_file(path, MAVLINK_SIGNING) == KEY
    assert read_key_file(path, PLAN_SIGNING) == (KEY.hex() + "\n").encode()  # the bytes as they are


def test_mavlink_key_forms(tmp_path):
    raw = tmp_path / "raw"
    raw.write_bytes(KEY)
    spaced = tmp_path / "spaced"
    spaced.write_text(f"  {KEY.hex().upper()}\n\n")
    assert read_key_file(raw, MAVLINK_SIGNING) == read_key_file(spaced, MAVLINK_SIGNING) == KEY
    blanks = tmp_path / "blanks"  # 64 characters, but blanks between the digits: 31 bytes
    blanks.write_text(KEY.hex()[:30] + "  " + KEY.hex()[32:])
    short = tmp_path / "short"
    short.write_bytes(KEY[:16])
    for bad, size in ((blanks, 64), (short, 16)):
        with pytest.raises(KeyFileError, match=f"32 raw bytes or 64 hex digits, got {size} bytes"):
            read_key_file(bad, MAVLINK_SIGNING)


def test_plan_key_forms_sign_as_before(tmp_path, small_prop_plan):
    doc = plan_to_dict(small_prop_plan)
    for name, content in (("short", os.urandom(16)), ("raw32", KEY), ("hex", (KEY.hex() + "\n").encode())):
        path = tmp_path / name
        path.write_bytes(content)
        key = read_key_file(path, PLAN_SIGNING)
        assert key == content
        signed = seal_plan_document(doc, key)
        canonical = json.dumps({k: doc.get(k) for k in PLAN_HASH_KEYS}, sort_keys=True, separators=(",", ":"))
        expected = hmac.new(content, canonical.encode(), hashlib.sha256)
        assert signed["integrity"]["hmac_sha256"] == expected.hexdigest()
        assert check_integrity(signed, sign_key=read_key_file(path, PLAN_SIGNING)) == "signed"


def test_plan_key_too_short_and_files_refused(tmp_path):
    short = tmp_path / "short"
    short.write_bytes(b"x" * 15)
    with pytest.raises(KeyFileError, match="short: a signing key must hold at least 16 bytes, this file has 15"):
        read_key_file(short, PLAN_SIGNING)
    with pytest.raises(KeyFileError, match="no such signing key file"):
        read_key_file(tmp_path / "missing", MAVLINK_SIGNING)
    with pytest.raises(KeyFileError, match="is a directory, not a key file"):
        read_key_file(tmp_path, PLAN_SIGNING)
    big = tmp_path / "big"
    big.write_bytes(b"0" * 4097)
    with pytest.raises(KeyFileError, match="larger than the 4,096 bytes a signing key file may have"):
        read_key_file(big, MAVLINK_SIGNING)
    assert read_key_file(None, PLAN_SIGNING) is None and read_key_file("", MAVLINK_SIGNING) is None
