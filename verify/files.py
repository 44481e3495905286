"""Atomic file writes for campaign outputs (a partial file is never visible)."""

from __future__ import annotations

import json
import os
from pathlib import Path


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` via a temporary file in the same directory and a rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with tmp.open("w") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def write_json_atomic(doc, path: str | Path) -> Path:
    """``doc`` as indented JSON (no NaN/inf), written atomically."""
    return write_text_atomic(path, json.dumps(doc, indent=1, allow_nan=False) + "\n")
