"""The campaign store: one SQLite database per campaign output directory, one row per run.

Only the campaign's parent process writes (workers return records), every change is one
transaction, and the database runs in WAL mode with ``synchronous = FULL``, so a process killed
at any moment leaves every committed run intact. A run's row moves
``pending -> running -> done | failed``; a resumed campaign re-runs the rows still ``pending`` or
``running`` (those that were in flight) and never touches a finished one.
"""

from __future__ import annotations

import json
import os
import sqlite3
from contextlib import closing, contextmanager
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Iterable, Iterator

from verify.campaign.model import Campaign, RunSpec

STORE_NAME = "campaign.sqlite"
STORE_FORMAT = "covert-relay-campaign-store 1"
STATUSES = ("pending", "running", "done", "failed")
#: Record fields kept as JSON text columns.
JSON_COLUMNS = ("point", "spec", "scenario", "plan", "metrics", "planner_checks", "montecarlo", "flight",
                "verdicts", "timings", "versions", "worker", "warnings")

SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (
    key   TEXT PRIMARY KEY,
    value TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS runs (
    run_id         TEXT PRIMARY KEY,          -- config hash (verify.campaign.model.RunSpec.run_id)
    idx            INTEGER NOT NULL UNIQUE,   -- position in the campaign's run order
    label          TEXT NOT NULL,
    scheme         TEXT NOT NULL,
    seed           INTEGER NOT NULL,
    point          TEXT NOT NULL,             -- JSON: swept keys and values
    spec           TEXT NOT NULL,             -- JSON: the full RunSpec
    status         TEXT NOT NULL CHECK (status IN ('pending', 'running', 'done', 'failed')),
    attempts       INTEGER NOT NULL DEFAULT 0,
    scenario       TEXT,                      -- JSON: resolved scenario (raw mapping if invalid)
    plan           TEXT,                      -- JSON: covert-relay-plan document
    plan_hash      TEXT,
    metrics        TEXT,
    planner_checks TEXT,
    montecarlo     TEXT,                      -- JSON: covert-relay-check document
    flight         TEXT,                      -- JSON: covert-relay-flight document
    verdicts       TEXT,                      -- JSON: row key -> worst verdict
    overall        TEXT,
    timings        TEXT,
    versions       TEXT,
    worker         TEXT,
    warnings       TEXT,
    failed_step    TEXT,
    error          TEXT,
    traceback      TEXT,
    submitted_at   TEXT,
    finished_at    TEXT
);
CREATE TABLE IF NOT EXISTS sessions (
    id          INTEGER PRIMARY KEY AUTOINCREMENT,
    started_at  TEXT NOT NULL,
    finished_at TEXT,
    command     TEXT NOT NULL,
    executor    TEXT NOT NULL,
    workers     INTEGER,
    resumed     INTEGER NOT NULL,
    provenance  TEXT NOT NULL
);
"""


def _schema_columns() -> dict[str, set[str]]:
    """Table -> column names, as :data:`SCHEMA` creates them."""
    mem = sqlite3.connect(":memory:")
    try:
        mem.executescript(SCHEMA)
        tables = [r[0] for r in mem.execute("SELECT name FROM sqlite_master WHERE type = 'table' "
                                            "AND name NOT LIKE 'sqlite_%'")]
        return {t: {r[1] for r in mem.execute(f"PRAGMA table_info({t})")} for t in tables}
    finally:
        mem.close()


class StoreError(ValueError):
    """The output directory's store cannot be used as asked; ``str(err)`` is one line."""


def campaign_directory(directory: Path) -> Path:
    """``directory``, created if missing (a file there, or one that cannot be made, raises
    :class:`StoreError`)."""
    if directory.exists() and not directory.is_dir():
        raise StoreError(f"{directory}: exists and is not a directory")
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise StoreError(f"{directory}: cannot create the campaign directory ({err.strerror or err})") from None
    return directory


def utc_now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="milliseconds")


def _dumps(value: Any) -> str | None:
    return None if value is None else json.dumps(value, allow_nan=False, separators=(",", ":"))


class CampaignStore:
    """The SQLite store of one campaign (use as a context manager or call :meth:`close`)."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        try:
            self.conn = sqlite3.connect(self.path, timeout=30.0, isolation_level=None)
        except sqlite3.Error as err:
            raise StoreError(f"{self.path}: cannot open the campaign store ({err})") from None
        try:
            self.conn.row_factory = sqlite3.Row
            for pragma in ("journal_mode=WAL", "synchronous=FULL", "foreign_keys=ON"):
                self.conn.execute(f"PRAGMA {pragma}")
            self.conn.execute("SELECT count(*) FROM sqlite_master").fetchone()  # reads the header
        except sqlite3.DatabaseError as err:
            self.conn.close()
            raise StoreError(f"{self.path}: not a usable campaign store ({err})") from None

    # ------------------------------------------------------------------ lifecycle
    @classmethod
    def open_dir(cls, directory: str | Path, must_exist: bool = False) -> "CampaignStore":
        directory = Path(directory)
        path = directory / STORE_NAME
        if must_exist and not path.is_file():
            raise StoreError(f"{directory}: no campaign store ({STORE_NAME}) in this directory")
        store = cls(campaign_directory(directory) / STORE_NAME)
        if must_exist:
            try:
                if store.meta().get("format") != STORE_FORMAT:
                    raise StoreError(f"{path}: not a covert-relay campaign store")
                store.check_tables()
            except StoreError:
                store.close()
                raise
        return store

    def close(self) -> None:
        self.conn.close()

    def remove(self) -> None:
        """Close and delete the store's files (a store that never held a campaign)."""
        self.close()
        for suffix in ("", "-wal", "-shm"):
            Path(f"{self.path}{suffix}").unlink(missing_ok=True)

    def __enter__(self) -> "CampaignStore":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @contextmanager
    def _tx(self) -> Iterator[sqlite3.Connection]:
        """A write transaction (BEGIN IMMEDIATE ... COMMIT, ROLLBACK on error)."""
        self.conn.execute("BEGIN IMMEDIATE")
        try:
            yield self.conn
        except BaseException:
            self.conn.execute("ROLLBACK")
            raise
        self.conn.execute("COMMIT")

    # ------------------------------------------------------------------ campaign
    def meta(self) -> dict[str, str]:
        try:
            with closing(self.conn.execute("SELECT key, value FROM meta")) as cur:
                return {row["key"]: row["value"] for row in cur}
        except sqlite3.OperationalError:
            return {}

    def initialize(self, campaign: Campaign, runs: list[RunSpec]) -> None:
        """Create the tables and one ``pending`` row per run, all in one transaction."""
        with self._tx() as conn:
            for statement in SCHEMA.split(";"):
                if statement.strip():
                    conn.execute(statement)
            meta = {"format": STORE_FORMAT, "campaign_hash": campaign.campaign_hash,
                    "campaign_name": campaign.name, "campaign_source": campaign.source,
                    "campaign_text": campaign.text, "created_at": utc_now(), "run_count": str(len(runs))}
            conn.executemany("INSERT OR REPLACE INTO meta (key, value) VALUES (?, ?)", meta.items())
            conn.executemany(
                "INSERT INTO runs (run_id, idx, label, scheme, seed, point, spec, status) "
                "VALUES (?, ?, ?, ?, ?, ?, ?, 'pending')",
                [(s.run_id, s.index, s.label, s.scheme, s.seed, _dumps(s.point), _dumps(s.as_dict()))
                 for s in runs])

    def check_resumable(self, campaign: Campaign) -> None:
        meta = self.meta()
        if meta.get("format") != STORE_FORMAT:
            raise StoreError(f"{self.path}: not a covert-relay campaign store")
        if meta.get("campaign_hash") != campaign.campaign_hash:
            raise StoreError(f"{self.path}: holds campaign '{meta.get('campaign_name')}' with different "
                             f"settings than {campaign.source}; resume it with the same campaign file "
                             f"or use another output directory")

    # ------------------------------------------------------------------ runs
    def pending_specs(self, retry_failed: bool = False) -> list[dict]:
        """Specs of the runs not finished (``pending``/``running``; plus ``failed`` if asked)."""
        statuses = ("pending", "running", "failed") if retry_failed else ("pending", "running")
        marks = ",".join("?" * len(statuses))
        with closing(self.conn.execute(f"SELECT spec FROM runs WHERE status IN ({marks}) ORDER BY idx",
                                       statuses)) as cur:
            return [json.loads(row["spec"]) for row in cur]

    def mark_running(self, run_id: str) -> None:
        with self._tx() as conn:
            cur = conn.execute("UPDATE runs SET status = 'running', attempts = attempts + 1, submitted_at = ?, "
                               "finished_at = NULL WHERE run_id = ? AND status != 'done'",
                               (utc_now(), run_id))
            if cur.rowcount != 1:
                raise StoreError(f"{self.path}: run {run_id[:12]} is unknown or already done")

    def record_result(self, record: dict) -> None:
        """Store a finished run (``done`` or ``failed``) in one transaction."""
        values = {col: _dumps(record.get(col)) for col in JSON_COLUMNS if col not in ("point", "spec")}
        values.update({"plan_hash": record.get("plan_hash"), "overall": record.get("overall"),
                       "failed_step": record.get("failed_step"), "error": record.get("error"),
                       "traceback": record.get("traceback"), "status": record["status"], "finished_at": utc_now()})
        assignments = ", ".join(f"{col} = ?" for col in values)
        with self._tx() as conn:
            cur = conn.execute(f"UPDATE runs SET {assignments} WHERE run_id = ? AND status != 'done'",
                               (*values.values(), record["run_id"]))
            if cur.rowcount != 1:
                raise StoreError(f"{self.path}: run {record['run_id'][:12]} is unknown or already done")

    def counts(self) -> dict[str, int]:
        out = dict.fromkeys(STATUSES, 0)
        with closing(self.conn.execute("SELECT status, COUNT(*) AS n FROM runs GROUP BY status")) as cur:
            out.update((row["status"], row["n"]) for row in cur)
        return out

    def rows(self, statuses: Iterable[str] | None = None) -> Iterator[dict]:
        """Every run (or those with one of ``statuses``) as a dict with JSON columns decoded, in
        campaign order."""
        sql = "SELECT * FROM runs"
        args: tuple = ()
        if statuses is not None:
            args = tuple(statuses)
            sql += f" WHERE status IN ({','.join('?' * len(args))})"
        with closing(self.conn.execute(sql + " ORDER BY idx", args)) as cur:
            for row in cur:
                out = dict(row)
                for col in JSON_COLUMNS:
                    if out.get(col) is not None:
                        where = f"run {out.get('run_id')!r} column '{col}'"
                        out[col] = self._decode(out[col], where)
                        kind = list if col == "warnings" else dict
                        if not isinstance(out[col], kind):
                            raise StoreError(f"{self.path}: {where} holds a {type(out[col]).__name__}, not a "
                                             f"JSON {'array' if kind is list else 'object'}: the store is corrupt")
                yield out

    def _decode(self, text: Any, where: str) -> Any:
        try:
            return json.loads(text)
        except (TypeError, ValueError, RecursionError):
            raise StoreError(f"{self.path}: {where} is not valid JSON: the store is corrupt") from None

    def check_tables(self) -> None:
        """Raise :class:`StoreError` unless every table of :data:`SCHEMA` is there with every
        column (a store someone edited, or truncated, is refused with one line)."""
        expected = _schema_columns()
        for table, columns in expected.items():
            with closing(self.conn.execute(f"PRAGMA table_info({table})")) as cur:
                have = {row[1] for row in cur}
            if not have:
                raise StoreError(f"{self.path}: table '{table}' is missing: not a usable campaign store")
            missing = sorted(columns - have)
            if missing:
                raise StoreError(f"{self.path}: table '{table}' lacks column '{missing[0]}': not a usable "
                                 f"campaign store")

    # ------------------------------------------------------------------ sessions
    def start_session(self, command: str, executor: str, workers: int | None, resumed: bool,
                      provenance: dict) -> int:
        with self._tx() as conn:
            cur = conn.execute("INSERT INTO sessions (started_at, command, executor, workers, resumed, provenance) "
                               "VALUES (?, ?, ?, ?, ?, ?)",
                               (utc_now(), command, executor, workers, int(resumed), _dumps(provenance)))
            return int(cur.lastrowid)

    def finish_session(self, session_id: int) -> None:
        with self._tx() as conn:
            conn.execute("UPDATE sessions SET finished_at = ? WHERE id = ?", (utc_now(), session_id))

    def sessions(self) -> list[dict]:
        with closing(self.conn.execute("SELECT * FROM sessions ORDER BY id")) as cur:
            sessions = [dict(row) for row in cur]
        for session in sessions:
            session["provenance"] = self._decode(session["provenance"], f"session {session.get('id')} provenance")
        return sessions


LOCK_NAME = "campaign.lock"
#: The file that marks a directory as a campaign's: a directory holding anything else is
#: used only if it has this marker (or a store of a campaign written before markers existed).
MARKER_NAME = "covert-relay-campaign"


def check_campaign_directory(directory: str | Path) -> None:
    """Raise :class:`StoreError` unless ``directory`` is missing, empty (but for the lock) or
    already a campaign's (its marker or store): a campaign never writes over a user's files."""
    directory = Path(directory)
    if not directory.is_dir():
        return
    names = sorted(p.name for p in directory.iterdir() if p.name != LOCK_NAME)
    if names and MARKER_NAME not in names and STORE_NAME not in names:
        shown = ", ".join(names[:3]) + (", ..." if len(names) > 3 else "")
        raise StoreError(f"{directory}: not empty and not a campaign directory (holds {shown}); give -o "
                         f"an empty or new directory")


class DirectoryLock:
    """An exclusive lock on a campaign directory, held by the one process that writes its store.

    ``flock`` on ``DIR/campaign.lock`` (released by the kernel however the holder ends, so a
    killed campaign never leaves a stale lock); the file holds the holder's PID for the message
    a second writer gets. The file itself stays: deleting a lock file races with its next user.
    """

    def __init__(self, directory: str | Path):
        self.path = Path(directory) / LOCK_NAME
        self._fh = None

    def acquire(self) -> "DirectoryLock":
        import fcntl

        try:
            fh = open(self.path, "a+")
        except OSError as err:
            raise StoreError(f"{self.path}: cannot create the lock file ({err.strerror or err})") from None
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.seek(0)
            holder = fh.read().strip() or "unknown"
            fh.close()
            raise StoreError(f"{self.path.parent}: in use by another campaign process (PID {holder}); "
                             f"wait for it to finish or stop it first") from None
        fh.seek(0)
        fh.truncate()
        fh.write(f"{os.getpid()}\n")
        fh.flush()
        self._fh = fh
        return self

    def release(self) -> None:
        if self._fh is not None:
            self._fh.close()  # closing releases the flock
            self._fh = None

    def __enter__(self) -> "DirectoryLock":
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()
