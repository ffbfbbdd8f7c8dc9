"""The rig client's durable outbox: trials not yet acknowledged by the daemon, on local disk (SQLite).

Contract:

* **Durable before acknowledged.** ``record`` returns only after the trials
  are committed with ``synchronous=FULL`` (WAL): the commit is fsync'd, so a
  killed client, or a power cut, loses nothing that ``record`` accepted.
* **One transaction per read.** The records of one poll of a source, the
  lines refused, and the source's new read position are committed together:
  after a crash the position never runs ahead of the records, nor behind
  them by more than what re-reading deduplicates.
* **Order.** Each subject's trials are delivered in the order they were
  recorded (``id``); trials of different subjects are independent.
* **Idempotent.** A (subject, trial id) already in the spool with the same
  body is ignored; with another body it is refused as a conflict (the rig
  reused a session id and trial index for another trial) and kept in
  ``rejected`` with the reason, never sent.
* **Delivered rows stay** (``delivered_at`` set) as the local record of what
  was sent; ``prune`` drops old ones.
* **One client per spool.** The file is locked (``flock``) while open; a
  second client on the same spool is refused with a message saying so.
"""

from __future__ import annotations

import fcntl
import json
import os
import sqlite3
import threading
import time
from collections.abc import Iterable, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Self

from . import assignments
from .records import RigTrial

SCHEMA_VERSION = 1
_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS outbox (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    subject_id TEXT NOT NULL,
    trial_id TEXT NOT NULL,
    body TEXT NOT NULL,
    recorded_at REAL NOT NULL,
    delivered_at REAL,
    UNIQUE (subject_id, trial_id)
);
CREATE INDEX IF NOT EXISTS outbox_pending ON outbox (subject_id, id) WHERE delivered_at IS NULL;
CREATE TABLE IF NOT EXISTS rejected (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    at REAL NOT NULL,
    stage TEXT NOT NULL,          -- 'parse': the client refused it; 'daemon': the daemon did
    source TEXT,
    line INTEGER,
    subject_id TEXT,
    trial_id TEXT,
    text TEXT NOT NULL,           -- the line as read, or the trial body as sent
    error TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS subjects (
    subject_id TEXT PRIMARY KEY,
    registered_at REAL,
    assignment TEXT,              -- the last assignment the daemon returned (JSON)
    updated_at REAL
);
CREATE TABLE IF NOT EXISTS assignments (   -- the newest assignments the daemon returned, per subject
    subject_id TEXT NOT NULL,
    seq INTEGER NOT NULL,
    level INTEGER NOT NULL,
    difficulty REAL,
    PRIMARY KEY (subject_id, seq, level)
);
CREATE TABLE IF NOT EXISTS local_assignments (   -- decisions the rig's own engine made (--local-engine)
    subject_id TEXT NOT NULL,
    seq INTEGER NOT NULL,
    level INTEGER NOT NULL,
    difficulty REAL,
    PRIMARY KEY (subject_id, seq)
);
CREATE TABLE IF NOT EXISTS engines (   -- the subject's engine, for the rig to teach with through an outage
    subject_id TEXT PRIMARY KEY,
    config TEXT NOT NULL,
    state TEXT NOT NULL,          -- after every trial recorded up to outbox row ``through`` (0: none of them)
    through INTEGER NOT NULL
);
CREATE TABLE IF NOT EXISTS sources (
    key TEXT PRIMARY KEY,
    inode INTEGER,
    offset INTEGER NOT NULL,
    line INTEGER NOT NULL
);
"""


class SpoolLocked(RuntimeError):
    """Another client holds this spool."""


@dataclass(frozen=True)
class Pending:
    id: int
    subject_id: str
    trial_id: str
    body: dict[str, Any]


@dataclass(frozen=True)
class Refusal:
    """A line or trial that will not be sent, and why."""

    text: str
    error: str
    line: int | None = None
    subject_id: str | None = None
    trial_id: str | None = None


@dataclass(frozen=True)
class Position:
    inode: int | None
    offset: int
    line: int


@dataclass(frozen=True)
class Recorded:
    """What ``record`` did: trials added, already there (same body), refused as conflicts."""

    added: int
    known: int
    conflicts: list[Refusal]


class Spool:
    """See the module docstring. Thread-safe: one connection, one lock."""

    def __init__(self, path: str | Path, read_only: bool = False):
        """Open (and create) the spool, holding its lock: one client delivers from a spool. ``read_only``: look
        at an existing spool without the lock, while its client runs (``teachd rig --status``); writes fail."""
        self.path = Path(path)
        self._lock = threading.RLock()
        if read_only:
            if not self.path.exists():
                raise FileNotFoundError(f"no spool at {self.path}")
            self._lockfile = None
            self._db = sqlite3.connect(f"{self.path.resolve().as_uri()}?mode=ro", uri=True,
                                       check_same_thread=False, timeout=30)
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._lockfile = open(str(self.path) + ".lock", "w")  # noqa: SIM115 (held while open)
        try:
            fcntl.flock(self._lockfile, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self._lockfile.close()
            raise SpoolLocked(f"spool {self.path} is in use by another teachd rig client: stop it, or give "
                              "this one its own --spool") from None
        self._db = sqlite3.connect(self.path, isolation_level=None, check_same_thread=False, timeout=30)
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("PRAGMA synchronous=FULL")  # fsync the WAL on every commit
        self._db.executescript(_SCHEMA)
        row = self._db.execute("SELECT value FROM meta WHERE key = 'schema'").fetchone()
        if row is None:
            self._db.execute("INSERT INTO meta VALUES ('schema', ?)", (str(SCHEMA_VERSION),))
        elif int(row[0]) != SCHEMA_VERSION:
            raise RuntimeError(f"spool {self.path} has schema {row[0]}, this client {SCHEMA_VERSION}: "
                               "deliver it with the client that wrote it, or move it aside")

    @contextmanager
    def _tx(self):
        with self._lock:
            self._db.execute("BEGIN IMMEDIATE")
            try:
                yield self._db
            except BaseException:
                self._db.execute("ROLLBACK")
                raise
            self._db.execute("COMMIT")

    def close(self) -> None:
        with self._lock:
            self._db.close()
        if self._lockfile is not None:
            fcntl.flock(self._lockfile, fcntl.LOCK_UN)
            self._lockfile.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- recording ----------------------------------------------------------------
    def record(self, trials: Sequence[RigTrial], refused: Sequence[Refusal] = (), source: str | None = None,
               position: Position | None = None) -> Recorded:
        """Add trials (in order), refused lines and the source's new position, in one durable transaction."""
        now = time.time()
        added = known = 0
        conflicts: list[Refusal] = []
        with self._tx() as db:
            for t in trials:
                row = db.execute("SELECT body FROM outbox WHERE subject_id = ? AND trial_id = ?",
                                 (t.subject_id, t.trial_id)).fetchone()
                if row is None:
                    body = _dump(assignments.stamped(db, t))
                    db.execute("INSERT INTO outbox (subject_id, trial_id, body, recorded_at) "
                               "VALUES (?, ?, ?, ?)", (t.subject_id, t.trial_id, body, now))
                    added += 1
                    continue
                stored = json.loads(row[0])
                if "assignment_seq" not in t.body:  # the spool's stamp is not the record's: compare without it
                    stored.pop("assignment_seq", None)
                if _dump(stored) == _dump(t.body):
                    known += 1
                else:
                    conflicts.append(Refusal(
                        text=_dump(t.body), subject_id=t.subject_id, trial_id=t.trial_id,
                        error=f"trial id {t.trial_id!r} of {t.subject_id!r} was already recorded with other "
                        "fields: a session id and trial index must name one trial; give each session its own "
                        "id"))
            for r in [*refused, *conflicts]:
                self._reject(db, "parse", source, r, now)
            if source is not None and position is not None:
                db.execute("INSERT INTO sources VALUES (?, ?, ?, ?) ON CONFLICT (key) DO UPDATE SET "
                           "inode = excluded.inode, offset = excluded.offset, line = excluded.line",
                           (source, position.inode, position.offset, position.line))
        return Recorded(added=added, known=known, conflicts=conflicts)

    @staticmethod
    def _reject(db: sqlite3.Connection, stage: str, source: str | None, r: Refusal, now: float) -> None:
        db.execute("INSERT INTO rejected (at, stage, source, line, subject_id, trial_id, text, error) "
                   "VALUES (?, ?, ?, ?, ?, ?, ?, ?)", (now, stage, source, r.line, r.subject_id, r.trial_id,
                                                        r.text, r.error))

    def position(self, source: str) -> Position | None:
        with self._lock:
            row = self._db.execute("SELECT inode, offset, line FROM sources WHERE key = ?",
                                   (source,)).fetchone()
        return Position(*row) if row else None

    # -- delivering -----------------------------------------------------------------
    def subjects_pending(self) -> list[str]:
        """Subjects with trials to send, the one waiting longest first."""
        with self._lock:
            rows = self._db.execute("SELECT subject_id, MIN(id) FROM outbox WHERE delivered_at IS NULL "
                                    "GROUP BY subject_id ORDER BY 2").fetchall()
        return [r[0] for r in rows]

    def pending(self, subject_id: str, limit: int = 1000) -> list[Pending]:
        """The subject's oldest unsent trials, in order."""
        with self._lock:
            rows = self._db.execute("SELECT id, subject_id, trial_id, body FROM outbox "
                                    "WHERE subject_id = ? AND delivered_at IS NULL ORDER BY id LIMIT ?",
                                    (subject_id, limit)).fetchall()
        return [Pending(r[0], r[1], r[2], json.loads(r[3])) for r in rows]

    def delivered(self, ids: Iterable[int], subject_id: str, assignment: dict[str, Any] | None) -> None:
        """Mark trials acknowledged and keep the assignment that came back, in one transaction."""
        now = time.time()
        with self._tx() as db:
            db.executemany("UPDATE outbox SET delivered_at = ? WHERE id = ?", [(now, i) for i in ids])
            if assignment is not None:
                self._set_assignment(db, subject_id, assignment, now)

    def refused_by_daemon(self, item: Pending, error: str) -> None:
        """The daemon will never take this trial: move it out of the queue, with the reason."""
        now = time.time()
        with self._tx() as db:
            db.execute("DELETE FROM outbox WHERE id = ?", (item.id,))
            refusal = Refusal(text=_dump(item.body), error=error, subject_id=item.subject_id,
                              trial_id=item.trial_id)
            self._reject(db, "daemon", None, refusal, now)

    # -- subjects -------------------------------------------------------------------
    def registered(self, subject_id: str) -> bool:
        with self._lock:
            row = self._db.execute("SELECT registered_at FROM subjects WHERE subject_id = ?",
                                   (subject_id,)).fetchone()
        return bool(row and row[0] is not None)

    def set_registered(self, subject_id: str, assignment: dict[str, Any] | None,
                       registered: bool = True) -> None:
        now = time.time()
        with self._tx() as db:
            db.execute("INSERT INTO subjects (subject_id, registered_at, updated_at) VALUES (?, ?, ?) "
                       "ON CONFLICT (subject_id) DO UPDATE SET registered_at = excluded.registered_at",
                       (subject_id, now if registered else None, now))
            if assignment is not None:
                self._set_assignment(db, subject_id, assignment, now)

    @staticmethod
    def _set_assignment(db: sqlite3.Connection, subject_id: str, assignment: dict[str, Any],
                        now: float, remember: bool = True) -> None:
        db.execute("INSERT INTO subjects (subject_id, assignment, updated_at) VALUES (?, ?, ?) "
                   "ON CONFLICT (subject_id) DO UPDATE SET assignment = excluded.assignment, "
                   "updated_at = excluded.updated_at", (subject_id, _dump(assignment), now))
        if remember:
            assignments.remember(db, subject_id, assignment)

    def assignment(self, subject_id: str) -> dict[str, Any] | None:
        """The last assignment the daemon returned for the subject (None: never heard from it)."""
        with self._lock:
            row = self._db.execute("SELECT assignment FROM subjects WHERE subject_id = ?",
                                   (subject_id,)).fetchone()
        return json.loads(row[0]) if row and row[0] else None

    # -- the rig's own engine (--local-engine) ---------------------------------------------
    def engine(self, subject_id: str) -> tuple[dict[str, Any], dict[str, Any], int] | None:
        """The subject's engine as last kept: (config, state, the outbox row it has judged through)."""
        with self._lock:
            row = self._db.execute("SELECT config, state, through FROM engines WHERE subject_id = ?",
                                   (subject_id,)).fetchone()
        return (json.loads(row[0]), json.loads(row[1]), row[2]) if row else None

    def set_engine(self, subject_id: str, config: dict[str, Any], state: dict[str, Any]) -> None:
        """The daemon's engine snapshot, judged through every trial delivered so far: the rig's own decisions, if
        any, are over."""
        with self._tx() as db:
            # Every row before the subject's first undelivered one (or every row there is): row ids only grow.
            through = db.execute("SELECT coalesce((SELECT min(id) FROM outbox WHERE subject_id = ? AND delivered_at "
                                 "IS NULL), (SELECT coalesce(max(id), 0) + 1 FROM outbox)) - 1",
                                 (subject_id,)).fetchone()[0]
            db.execute("INSERT INTO engines VALUES (?, ?, ?, ?) ON CONFLICT (subject_id) DO UPDATE SET "
                       "config = excluded.config, state = excluded.state, through = excluded.through",
                       (subject_id, _dump(config), _dump(state), through))
            db.execute("DELETE FROM local_assignments WHERE subject_id = ?", (subject_id,))

    def recorded_after(self, subject_id: str, through: int) -> list[Pending]:
        """The subject's trials recorded after outbox row ``through``, in order."""
        with self._lock:
            rows = self._db.execute("SELECT id, subject_id, trial_id, body FROM outbox WHERE subject_id = ? "
                                    "AND id > ? ORDER BY id", (subject_id, through)).fetchall()
        return [Pending(r[0], r[1], r[2], json.loads(r[3])) for r in rows]

    def decided_locally(self, subject_id: str, item: Pending, state: dict[str, Any],
                        decision: dict[str, Any] | None) -> None:
        """The rig's engine judged ``item`` (its new state); ``decision``: it decided after it: the trial says so,
        the trials recorded from now on run under it, and it is the subject's assignment until the daemon is back."""
        with self._tx() as db:
            db.execute("UPDATE engines SET state = ?, through = ? WHERE subject_id = ?",
                       (_dump(state), item.id, subject_id))
            if decision is None:
                return
            body = {**item.body, "local_decision": {"seq": decision["seq"], "level": decision["level"]}}
            db.execute("UPDATE outbox SET body = ? WHERE id = ? AND delivered_at IS NULL", (_dump(body), item.id))
            db.execute("INSERT OR REPLACE INTO local_assignments VALUES (?, ?, ?, ?)",
                       (subject_id, decision["seq"], decision["level"], decision.get("difficulty")))
            self._set_assignment(db, subject_id, {**decision, "local": True, "after_trial": item.trial_id},
                                 time.time(), remember=False)

    # -- looking ----------------------------------------------------------------------
    def counts(self) -> dict[str, int]:
        with self._lock:
            pending, delivered = self._db.execute(
                "SELECT COALESCE(SUM(delivered_at IS NULL), 0), COALESCE(SUM(delivered_at IS NOT NULL), 0) "
                "FROM outbox").fetchone()
            rejected = self._db.execute("SELECT COUNT(*) FROM rejected").fetchone()[0]
        return {"pending": int(pending), "delivered": int(delivered), "rejected": int(rejected)}

    def rejected(self, limit: int = 100) -> list[dict[str, Any]]:
        with self._lock:
            rows = self._db.execute("SELECT at, stage, source, line, subject_id, trial_id, text, error "
                                    "FROM rejected ORDER BY id DESC LIMIT ?", (limit,)).fetchall()
        keys = ("at", "stage", "source", "line", "subject_id", "trial_id", "text", "error")
        return [dict(zip(keys, r, strict=True)) for r in rows]

    def prune(self, older_than_s: float) -> int:
        """Drop delivered trials acknowledged more than ``older_than_s`` ago; returns how many."""
        with self._tx() as db:
            cur = db.execute("DELETE FROM outbox WHERE delivered_at IS NOT NULL AND delivered_at < ?",
                             (time.time() - older_than_s,))
            return cur.rowcount


def _dump(value: Any) -> str:
    # Canonical: the same body always gives the same text, so "same body" is a string comparison.
    return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=False)


def default_spool_path() -> Path:
    """``$TEACHD_RIG_SPOOL``, else ``~/.local/state/teachd/rig-spool.sqlite``."""
    env = os.environ.get("TEACHD_RIG_SPOOL")
    if env:
        return Path(env)
    base = Path(os.environ.get("XDG_STATE_HOME", Path.home() / ".local" / "state"))
    return base / "teachd" / "rig-spool.sqlite"
