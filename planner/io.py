"""File I/O shared by every package: strict JSON reading, JSON-safe values, atomic writes.

It sits in the bottom layer (the planner) so that linksim and verify use it without the data
flow turning back. Reading is strict: JSON has no NaN or Infinity, so the tokens Python's
reader accepts by default (and numbers too large for a float) are refused with the key named.
Writing is atomic: a temporary file in the target's directory, fsync, rename — a reader never
sees a partial file, and a failed write leaves neither a partial nor a temporary file.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np


class FileError(ValueError):
    """A file cannot be read or written as asked; ``str(err)`` is one line naming the file."""


def key_path(where) -> str:
    """A JSON location as ``a/b/3`` (``(top level)`` for the root)."""
    return "/".join(str(k) for k in where) or "(top level)"


def loads_strict(text: str, source: str, error: type[Exception] = FileError) -> Any:
    """Parse JSON text, refusing NaN, Infinity and out-of-range numbers with the key named."""
    try:
        doc = json.loads(text)  # NaN, Infinity and 1e999 arrive as non-finite floats: found below
    except json.JSONDecodeError as err:
        raise error(f"{source}: not valid JSON ({err.msg} at line {err.lineno})") from None
    except RecursionError:
        raise error(f"{source}: not valid JSON (nested too deeply)") from None
    where = find_non_finite(doc)
    if where is not None:
        value = doc
        for key in where:
            value = value[key]
        what = "NaN" if math.isnan(value) else "infinite (Infinity, or a number too large for a float)"
        raise error(f"{source}: '{key_path(where)}' is {what}: only finite numbers are allowed") from None
    return doc


def read_file_bytes(path: str | Path, error: type[Exception] = FileError, what: str = "file") -> bytes:
    """The bytes of a file; any problem raises ``error`` with one line naming the file."""
    path = Path(path)
    try:
        return path.read_bytes()
    except FileNotFoundError:
        raise error(f"{path}: no such {what}") from None
    except IsADirectoryError:
        raise error(f"{path}: is a directory, not a {what}") from None
    except OSError as err:
        raise error(f"{path}: cannot read the {what} ({err.strerror or err})") from None


def read_text_file(path: str | Path, error: type[Exception] = FileError, what: str = "file") -> str:
    """The UTF-8 text of a file (a binary file is refused); errors as :func:`read_file_bytes`."""
    data = read_file_bytes(path, error, what)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise error(f"{path}: not a {what} (not UTF-8 text)") from None


def read_json_file(path: str | Path, error: type[Exception] = FileError, what: str = "file") -> Any:
    """Parse a JSON file strictly; any problem raises ``error`` with one line naming the file."""
    return loads_strict(read_text_file(path, error, what), str(path), error)


def finite_or_none(x: Any) -> float | None:
    """``x`` as a float, or None when it is NaN or infinite (JSON has neither)."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def json_safe(value: Any) -> Any:
    """A copy of ``value`` JSON can hold faithfully: non-finite floats become None, numpy scalars
    and arrays plain Python values, tuples lists."""
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return finite_or_none(value)
    return value


def _existing_ancestor(path: Path) -> Path:
    parent = path.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    return parent


def ensure_writable(path: str | Path, what: str = "output") -> Path:
    """Check that ``path`` can be written (before long work starts); raises :class:`FileError`.

    Probes by creating and removing a temporary file where the real one will go (or in the
    nearest existing directory above it): permissions alone say nothing for root or /proc.
    """
    path = Path(path)
    if path.is_dir():
        raise FileError(f"{path}: is a directory, cannot write the {what} there")
    probe_dir = path.parent if path.parent.is_dir() else _existing_ancestor(path)
    if not probe_dir.is_dir():
        raise FileError(f"{path}: {probe_dir} is not a directory, cannot write the {what}")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".probe", dir=probe_dir)
    except OSError as err:
        raise FileError(f"{path}: cannot write the {what} ({err.strerror or err})") from None
    os.close(fd)
    os.unlink(tmp)
    return path


def ensure_writable_directory(path: str | Path, what: str = "outputs") -> Path:
    """Check that files can be written into directory ``path`` (created later if missing);
    raises :class:`FileError`. Probes as :func:`ensure_writable` does and creates nothing."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise FileError(f"{path}: exists and is not a directory, cannot write the {what} there")
    probe_dir = path if path.is_dir() else _existing_ancestor(path / "x")
    if not probe_dir.is_dir():
        raise FileError(f"{path}: {probe_dir} is not a directory, cannot write the {what}")
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".probe.", dir=probe_dir))
    except OSError as err:
        raise FileError(f"{path}: cannot write the {what} ({err.strerror or err})") from None
    return path


def find_non_finite(obj: Any, where: tuple = ()) -> tuple | None:
    """The key path of the first NaN or infinite float in a decoded document, or None."""
    if isinstance(obj, float):
        return None if math.isfinite(obj) else where
    items = obj.items() if isinstance(obj, dict) else enumerate(obj) if isinstance(obj, (list, tuple)) else ()
    for key, value in items:
        found = find_non_finite(value, (*where, key))
        if found is not None:
            return found
    return None


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically with the usual file mode; raises :class:`FileError`
    (one line) when the file cannot be written."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as err:
        raise FileError(f"{path}: cannot write ({err.strerror or err})") from None
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; give the file the usual mode
        os.replace(tmp, path)
    except OSError as err:
        Path(tmp).unlink(missing_ok=True)
        raise FileError(f"{path}: cannot write ({err.strerror or err})") from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_json_atomic(doc: Any, path: str | Path) -> Path:
    """``doc`` as indented JSON, written atomically; NaN/Infinity raise ValueError before any write."""
    return write_text_atomic(path, json.dumps(doc, indent=1, allow_nan=False) + "\n")


def remove_stale_temporaries(directory: str | Path, name: str) -> None:
    """Remove temporary files an interrupted atomic write of ``directory/name`` left behind."""
    for tmp in Path(directory).glob(f".{name}.*.tmp"):
        tmp.unlink(missing_ok=True)
