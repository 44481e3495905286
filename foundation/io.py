"""File I/O shared by every package: safe reading, JSON-safe values, safe writes.

It sits in the bottom layer (:mod:`foundation`) so that every package uses it without the data
flow turning back; every file a command reads or writes goes through it.

Reading: only regular files are read (a FIFO, device or socket is refused at once, without
waiting for a writer), at most :data:`MAX_INPUT_BYTES` of each kind of file; JSON files are
parsed strictly (:mod:`foundation.strict_parsing`: no NaN, Infinity, numbers too large for a
float or duplicate keys).

Writing (:func:`output_target` says what a path may be): a regular file or a new path is
written atomically — a temporary file in the target's directory, fsync, rename — so a reader
never sees a partial file, and a failed write leaves neither a partial nor a temporary file; a
character device (``/dev/null``, ``/dev/stdout``) is written into directly, as ``cp`` does, never
replaced; a symbolic link is followed and its target written (atomically, the link stays); a
directory, a FIFO, a socket, a block device, a path ending in ``/`` and a name longer than the
file system allows are refused with one line, before any work. An output that is also an input
of the same command is refused too (:func:`ensure_writable`). A stream written as it goes (a
child process's log) is opened with :func:`open_stream`: its path judged the same way, the
file not atomic.
"""

from __future__ import annotations

import errno
import json
import math
import os
import stat
import tempfile
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from foundation.strict_parsing import loads_strict


class FileError(ValueError):
    """A file cannot be read or written as asked; ``str(err)`` is one line naming the file."""


#: Largest input file of each kind, bytes; a larger one is refused before it is read. A plan
#: at the largest scenario (N1 = N2 = 1000) is a few MB.
MAX_INPUT_BYTES = {"plan file": 32 << 20, "scenario file": 1 << 20, "campaign file": 1 << 20,
                   "key file": 1 << 16, "signing key file": 1 << 12}
#: The cap of any other kind of input file (QGroundControl plans, schedules, ...), bytes.
DEFAULT_MAX_INPUT_BYTES = 32 << 20


def file_kind(mode: int) -> str:
    """What a file of this ``st_mode`` is, for messages."""
    for test, name in ((stat.S_ISREG, "regular file"), (stat.S_ISDIR, "directory"),
                       (stat.S_ISFIFO, "named pipe (FIFO)"), (stat.S_ISCHR, "character device"),
                       (stat.S_ISBLK, "block device"), (stat.S_ISSOCK, "socket"), (stat.S_ISLNK, "symbolic link")):
        if test(mode):
            return name
    return "special file"


def read_file_bytes(path: str | Path, error: type[Exception] = FileError, what: str = "file",
                    max_bytes: int | None = None) -> bytes:
    """The bytes of a regular file of at most ``max_bytes`` (default: the cap of its kind in
    :data:`MAX_INPUT_BYTES`); any problem raises ``error`` with one line naming the file. A FIFO,
    device or socket is refused at once (opened without blocking, never read)."""
    path = Path(path)
    limit = max_bytes or MAX_INPUT_BYTES.get(what, DEFAULT_MAX_INPUT_BYTES)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_NOCTTY", 0) | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise error(f"{path}: no such {what}") from None
    except IsADirectoryError:
        raise error(f"{path}: is a directory, not a {what}") from None
    except OSError as err:
        raise error(f"{path}: cannot read the {what} ({err.strerror or err})") from None
    try:
        info = os.fstat(fd)
        if stat.S_ISDIR(info.st_mode):
            raise error(f"{path}: is a directory, not a {what}")
        if not stat.S_ISREG(info.st_mode):
            raise error(f"{path}: is a {file_kind(info.st_mode)}; a {what} must be a regular file")
        if info.st_size > limit:
            raise error(f"{path}: larger than the {limit:,} bytes a {what} may have")
        chunks, size = [], 0
        while size <= limit:  # st_size may be 0 (/proc) or grow while it is read: count what arrives
            chunk = os.read(fd, min(1 << 20, limit + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
        if size > limit:
            raise error(f"{path}: larger than the {limit:,} bytes a {what} may have")
        return b"".join(chunks)
    except OSError as err:
        raise error(f"{path}: cannot read the {what} ({err.strerror or err})") from None
    finally:
        os.close(fd)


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


#: Characters :func:`tempfile.mkstemp` adds to the prefix and suffix (its random part).
_RANDOM_CHARS = 8
#: What an atomic write puts around the target's name: ``.NAME.XXXXXXXX.tmp``.
_TEMP_EXTRA = len(".") + len(".") + _RANDOM_CHARS + len(".tmp")


def _name_max(directory: Path) -> int:
    try:
        return os.pathconf(directory, "PC_NAME_MAX")
    except (OSError, ValueError):
        return 255


def temporary_stem(name: str, name_max: int = 255) -> str:
    """The part of ``name`` a temporary file next to it carries (``.STEM.XXXXXXXX.tmp``): the
    whole name, or for a name within a few bytes of the file system's limit the name shortened so
    that the temporary name is no longer than the target's (a valid name always works)."""
    raw = os.fsencode(name)
    if len(raw) + _TEMP_EXTRA <= name_max:
        return name
    return os.fsdecode(raw[:max(1, len(raw) - _TEMP_EXTRA)])


def _temporary_file(directory: Path | None, name: str) -> tuple[int, str]:
    """A new temporary file (fd, path) named after ``name`` in ``directory`` (None: the system's
    temporary directory); raises OSError."""
    where = directory or Path(tempfile.gettempdir())
    return tempfile.mkstemp(prefix=f".{temporary_stem(name, _name_max(where))}.", suffix=".tmp", dir=where)


def _give_usual_mode(path: str | Path, mode: int | None = None) -> None:
    """mkstemp creates 0600; give the file ``mode`` (default: the mode a new file gets under the umask)."""
    if mode is None:
        umask = os.umask(0)
        os.umask(umask)
        mode = 0o666 & ~umask
    os.chmod(path, mode)


def _existing_ancestor(path: Path) -> Path:
    parent = path.parent
    while not os.path.lexists(parent) and parent != parent.parent:
        parent = parent.parent
    return parent


def output_target(path: str | Path, what: str = "output") -> tuple[Path, str]:
    """Where an output named ``path`` is written and how: ``(target, "file")`` for a regular file
    or a new path (written atomically; ``target`` is a symbolic link's resolved target) or
    ``(target, "device")`` for a character device (written into directly). Raises
    :class:`FileError` (one line) for a path the module docstring refuses, or whose parent is
    not a directory."""
    text = os.fspath(path)
    if not text:
        raise FileError(f"the {what}: an empty path")
    if text.endswith(("/", os.sep)):
        raise FileError(f"{text}: ends with '/', a directory, cannot write the {what} there")
    path = Path(text)
    # a symbolic link is judged by what it finally points to (os.stat follows it) and, when that
    # is a file, written there; a device or pipe behind it (/dev/stdout) is judged as itself
    target = Path(os.path.realpath(path)) if os.path.islink(path) else path
    try:
        info = os.stat(path)
    except FileNotFoundError:
        info = None
    except NotADirectoryError:
        # nothing exists below the file in the way: the nearest existing ancestor is that file
        raise FileError(f"{path}: {_existing_ancestor(target)} is not a directory, cannot write the {what}") \
            from None
    except OSError as err:
        if err.errno == errno.ENAMETOOLONG:
            raise FileError(f"{path}: the file name is longer than the file system allows") from None
        raise FileError(f"{path}: cannot write the {what} ({err.strerror or err})") from None
    if info is not None:
        if stat.S_ISDIR(info.st_mode):
            raise FileError(f"{path}: is a directory, cannot write the {what} there")
        if stat.S_ISCHR(info.st_mode):
            return path, "device"
        if not stat.S_ISREG(info.st_mode):
            raise FileError(f"{path}: is a {file_kind(info.st_mode)}, not a regular file; cannot write "
                            f"the {what} there")
        return target, "file"
    ancestor = _existing_ancestor(target)
    if not ancestor.is_dir():
        raise FileError(f"{path}: {ancestor} is not a directory, cannot write the {what}")
    if len(os.fsencode(target.name)) > _name_max(ancestor):
        raise FileError(f"{path}: the file name is longer than the file system allows "
                        f"({len(os.fsencode(target.name))} bytes, at most {_name_max(ancestor)})")
    return target, "file"


def _same_file(a: str | Path, b: str | Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.realpath(a) == os.path.realpath(b)


def ensure_writable(path: str | Path, what: str = "output",
                    inputs: Mapping[str, str | Path | None] | None = None) -> Path:
    """Check that ``path`` can be written (before long work starts); raises :class:`FileError`.

    The path must be something :func:`output_target` accepts and must not be any of
    ``inputs`` (what each input is -> its path; None entries are skipped) of the same command:
    writing it would destroy what the command reads. Probes by creating and removing a
    temporary file where the real one will go (or in the nearest existing directory above it):
    permissions alone say nothing for root or /proc. A character device is only checked for
    write permission.
    """
    target, kind = output_target(path, what)
    path = Path(path)
    for name, source in (inputs or {}).items():
        if source is not None and _same_file(path, source):
            raise FileError(f"{path}: is also the {name} of this command; writing the {what} there "
                            f"would destroy it (choose another output)")
    if kind == "device":
        if not os.access(target, os.W_OK):
            raise FileError(f"{path}: cannot write the {what} (permission denied)")
        return path
    probe_dir = target.parent if target.parent.is_dir() else _existing_ancestor(target)
    try:
        fd, tmp = _temporary_file(probe_dir, target.name)
    except OSError as err:
        raise FileError(f"{path}: cannot write the {what} ({err.strerror or err})") from None
    os.close(fd)
    os.unlink(tmp)
    return path


def ensure_writable_directory(path: str | Path, what: str = "outputs") -> Path:
    """Check that files can be written into directory ``path`` (created later if missing);
    raises :class:`FileError`. Probes as :func:`ensure_writable` does and creates nothing; an
    empty path and a name longer than the file system allows are refused too."""
    if not os.fspath(path):
        raise FileError(f"the {what}: an empty path")
    path = Path(path)
    if len(os.fsencode(path.name)) > _name_max(_existing_ancestor(path)):
        raise FileError(f"{path}: the directory name is longer than the file system allows")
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


def _write_device(target: Path, shown: Path, data: bytes) -> Path:
    """Write ``data`` into a character device (``/dev/null`` discards it, ``/dev/full`` is full)."""
    try:
        fd = os.open(target, os.O_WRONLY | getattr(os, "O_NOCTTY", 0) | getattr(os, "O_CLOEXEC", 0))
    except OSError as err:
        raise FileError(f"{shown}: cannot write ({err.strerror or err})") from None
    try:
        view = memoryview(data)
        while view:
            view = view[os.write(fd, view):]
    except OSError as err:
        raise FileError(f"{shown}: cannot write ({err.strerror or err})") from None
    finally:
        os.close(fd)
    return shown


def write_bytes_atomic(path: str | Path, data: bytes, what: str = "output", mode: int | None = None) -> Path:
    """Write ``data`` to ``path`` as :func:`output_target` says (atomically for a file, directly
    into a character device, refused otherwise) with the usual file mode (or ``mode``, set before
    the file appears); raises :class:`FileError` (one line) when the file cannot be written."""
    target, kind = output_target(path, what)
    path = Path(path)
    if kind == "device":
        return _write_device(target, path, data)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = _temporary_file(target.parent, target.name)
    except OSError as err:
        raise FileError(f"{path}: cannot write ({err.strerror or err})") from None
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        _give_usual_mode(tmp, mode)
        os.replace(tmp, target)
    except BaseException as err:  # no temporary file left behind, whatever stopped the write
        Path(tmp).unlink(missing_ok=True)
        if isinstance(err, OSError):
            raise FileError(f"{path}: cannot write ({err.strerror or err})") from None
        raise
    return path


def write_text_atomic(path: str | Path, text: str, what: str = "output", mode: int | None = None) -> Path:
    """Write ``text`` (UTF-8) to ``path`` as :func:`write_bytes_atomic` does."""
    return write_bytes_atomic(path, text.encode("utf-8"), what, mode)


def write_json_atomic(doc: Any, path: str | Path, what: str = "output") -> Path:
    """``doc`` as indented JSON, written atomically; NaN/Infinity raise ValueError before any write."""
    return write_text_atomic(path, json.dumps(doc, indent=1, allow_nan=False) + "\n", what)


class AtomicOutput:
    """An output written through a file path by someone else's writer (a recording library, a
    stream kept open while a flight lasts): they write :attr:`temporary`, and :meth:`commit`
    moves it into place as :func:`write_bytes_atomic` would (copied into a character device);
    :meth:`discard` removes it. As a context manager: commit on success, discard on an error.
    The path is checked at construction (:func:`output_target`)."""

    def __init__(self, path: str | Path, what: str = "output"):
        self.target, self.kind = output_target(path, what)
        self.path, self.what = Path(path), what
        directory = self.target.parent if self.kind == "file" else None
        try:
            if directory is not None:
                directory.mkdir(parents=True, exist_ok=True)
            fd, tmp = _temporary_file(directory, self.target.name)
        except OSError as err:
            raise FileError(f"{self.path}: cannot write the {what} ({err.strerror or err})") from None
        os.close(fd)
        self.temporary = Path(tmp)

    def commit(self) -> Path:
        """Move the written temporary file into place; raises :class:`FileError`."""
        try:
            if self.kind == "device":
                _write_device(self.target, self.path, read_file_bytes(self.temporary, FileError, self.what,
                                                                       max_bytes=1 << 40))
                self.temporary.unlink(missing_ok=True)
                return self.path
            _give_usual_mode(self.temporary)
            os.replace(self.temporary, self.target)
        except BaseException as err:
            self.discard()
            if isinstance(err, OSError):
                raise FileError(f"{self.path}: cannot write ({err.strerror or err})") from None
            raise
        return self.path

    def discard(self) -> None:
        self.temporary.unlink(missing_ok=True)

    def __enter__(self) -> "AtomicOutput":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.discard()


def open_stream(path: str | Path, what: str = "log", append: bool = False):
    """A binary file object for a stream written as it goes (a child process's stderr, a log):
    not atomic, since a reader wants what has been written so far. The path is judged as
    :func:`output_target` judges an output; a regular file is truncated, or appended to with
    ``append``. Raises :class:`FileError` (one line)."""
    target, _ = output_target(path, what)
    flags = os.O_WRONLY | os.O_CREAT | (os.O_APPEND if append else os.O_TRUNC) | getattr(os, "O_NOCTTY", 0) \
        | getattr(os, "O_CLOEXEC", 0)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        return os.fdopen(os.open(target, flags, 0o666), "ab" if append else "wb")  # less the umask
    except OSError as err:
        raise FileError(f"{path}: cannot write the {what} ({err.strerror or err})") from None


def remove_stale_temporaries(directory: str | Path, name: str) -> None:
    """Remove temporary files an interrupted atomic write of ``directory/name`` left behind."""
    for tmp in Path(directory).glob(f".{temporary_stem(name, _name_max(Path(directory)))}.*.tmp"):
        tmp.unlink(missing_ok=True)


class LineAppender:
    """An append-only text file written one line at a time, each line flushed at once (an event
    log another process may follow while it grows). Only a regular file or a new path is
    opened; a FIFO would block and a device fail later.

    Opening raises :class:`FileError` with one line naming ``what`` and ``path``;
    :meth:`write_line` raises :class:`OSError` (a full disk), which the caller decides about.
    """

    def __init__(self, path: str | Path, what: str = "log file"):
        if Path(path).exists() and not Path(path).is_file():
            raise FileError(f"{what} '{path}': not a regular file")
        try:
            self._handle = open(path, "a", encoding="utf-8")
        except OSError as err:
            raise FileError(f"{what} '{path}': cannot open ({err.strerror})") from None

    def write_line(self, text: str) -> None:
        """Append ``text`` and a newline, and flush."""
        self._handle.write(text + "\n")
        self._handle.flush()

    def close(self) -> None:
        self._handle.close()
