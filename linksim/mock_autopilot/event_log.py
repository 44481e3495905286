"""The mock's event log: what it did or saw, in memory, as log lines, and as JSON lines in the
``--events`` file.

Each event is one JSON object per line: ``sim_time`` and ``wall_time`` (s since start, rounded
to µs), ``kind`` and the event's own fields (non-finite numbers as ``null``). Failsafes,
signing rejections and handler errors are logged as warnings; failsafes and a few milestones
are also announced to every client as STATUSTEXT (the kind, words separated by spaces).
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Callable

from foundation.io import LineAppender, json_safe
from linksim.mavproto.dialect import mavlink as M

log = logging.getLogger("linksim.mock_autopilot")

MAX_EVENTS_IN_MEMORY = 100_000  # older events stay only in the events file

FAILSAFE_KINDS = frozenset({"failsafe_gcs_link_lost", "failsafe_gcs_rtl", "failsafe_geofence_breach",
                            "failsafe_offboard_timeout"})
#: Kinds logged as warnings (a client or the link misbehaved, or a failsafe acted).
WARNING_KINDS = FAILSAFE_KINDS | {"rejected_unsigned", "rejected_bad_signature", "rejected_replayed",
                                  "handler_error"}
#: Kinds announced as STATUSTEXT, with their MAV_SEVERITY.
ANNOUNCED = {**{kind: M.MAV_SEVERITY_CRITICAL for kind in FAILSAFE_KINDS},
             **{kind: M.MAV_SEVERITY_INFO for kind in ("mission_complete", "auto_disarm",
                                                       "gcs_link_regained", "geofence_cleared")}}
#: Kinds not logged (one per command: the file and the API have them).
UNLOGGED_KINDS = frozenset({"command"})


@dataclass(frozen=True)
class Event:
    """Something the mock did or saw: simulated and wall time (s since start), kind, detail."""

    sim_time: float
    wall_time: float
    kind: str
    detail: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"sim_time": round(self.sim_time, 6), "wall_time": round(self.wall_time, 6),
                "kind": self.kind, **json_safe(self.detail)}


class EventLog:
    """Records events (thread-safe). ``sim_clock()`` is the simulated time, s;
    ``announce(severity, text)`` sends a STATUSTEXT to every client."""

    def __init__(self, sim_clock: Callable[[], float], announce: Callable[[int, str], None]):
        self.sim_clock, self.announce = sim_clock, announce
        self._events: deque[Event] = deque(maxlen=MAX_EVENTS_IN_MEMORY)
        self._file: LineAppender | None = None
        self._path: str | None = None
        self._wall0 = 0.0
        self._lock = threading.Lock()

    def open_file(self, path: str) -> None:
        """Append every later event to ``path`` (raises FileError with one line)."""
        self._file, self._path = LineAppender(path, "events file"), path

    def start_clock(self, wall0: float) -> None:
        """Wall times are counted from the monotonic time ``wall0``."""
        self._wall0 = wall0

    def record(self, kind: str, **detail) -> None:
        """Record an event (from any thread)."""
        now = time.monotonic()
        ev = Event(self.sim_clock(), now - self._wall0 if self._wall0 else 0.0, kind, detail)
        with self._lock:
            self._events.append(ev)
            if self._file is not None:
                self._write(ev)
        if kind not in UNLOGGED_KINDS:
            log.log(logging.WARNING if kind in WARNING_KINDS else logging.INFO,
                    "t=%.3f %s %s", ev.sim_time, kind, detail)
        if kind in ANNOUNCED:
            self.announce(ANNOUNCED[kind], kind.replace("_", " "))

    def _write(self, ev: Event) -> None:
        try:
            self._file.write_line(json.dumps(ev.to_dict(), default=str))
        except OSError as err:  # the disk filled up: keep flying, stop logging, say so once
            log.warning("events file '%s': cannot write (%s); events are no longer logged",
                        self._path, err.strerror or err)
            self._file = None

    def events(self, kind: str | None = None) -> list[Event]:
        """Recorded events (all, or of one kind)."""
        with self._lock:
            return [e for e in self._events if kind is None or e.kind == kind]

    def close(self) -> None:
        with self._lock:
            if self._file is not None:
                self._file.close()
                self._file = None
