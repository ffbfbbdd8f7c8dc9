"""Connecting to the database, and what differs between SQLite and PostgreSQL.

Two things differ, and both live here:

* **Connection set-up.** SQLite runs in WAL mode (readers never block the
  writer) with a busy timeout and foreign keys on. ``synchronous`` is NORMAL by
  default: a commit is in the WAL (in the OS's page cache) before the call
  returns, so an acknowledged trial survives any crash or kill of teachd
  (tested with SIGKILL); a power cut or kernel crash may lose the last commits
  before a checkpoint, never the file's consistency. FULL adds an fsync per
  commit and survives power loss too, at about 2 ms per write on a VM disk
  (``TEACHD_SQLITE_SYNCHRONOUS=full``). pysqlite's own transaction handling is
  switched off so that the store's ``BEGIN`` is the one that runs.
* **Write locking.** A write transaction must hold the student it changes.
  PostgreSQL: ``SELECT ... FOR UPDATE`` on the student's rows, so writers for
  different students proceed in parallel, across processes and hosts. SQLite
  has one writer per database: ``BEGIN IMMEDIATE`` takes the write lock at the
  start of the transaction (never an upgrade from a read lock, which could
  deadlock). Inside one process, writer threads first queue on a mutex: SQLite's
  busy handler sleeps and polls, which under contention costs milliseconds per
  waiter, while a queue hands the lock over at once. Across processes the busy
  timeout still applies.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass
from typing import Any, Literal

from sqlalchemy import Connection, Engine, create_engine, event
from sqlalchemy.engine import make_url
from sqlalchemy.engine.url import URL

Synchronous = Literal["full", "normal"]


def normalise_url(url: str | URL) -> URL:
    """A database URL with our driver: ``postgresql://`` means psycopg 3 (the extra we ship)."""
    u = make_url(url)
    if u.drivername in ("postgresql", "postgres"):
        u = u.set(drivername="postgresql+psycopg")
    if u.get_backend_name() not in ("sqlite", "postgresql"):
        raise ValueError(f"unsupported database {u.get_backend_name()!r}: use sqlite:///PATH or "
                         "postgresql://USER@HOST/DB")
    return u


def display_url(url: str | URL) -> str:
    """The URL with any password hidden, for logs and messages."""
    return make_url(url).render_as_string(hide_password=True)


@dataclass(frozen=True)
class DatabaseOptions:
    sqlite_busy_timeout_s: float = 5.0
    sqlite_synchronous: Synchronous = "normal"
    pool_size: int = 16
    max_overflow: int = 16
    pool_timeout_s: float = 10.0
    echo: bool = False


DEFAULT_OPTIONS = DatabaseOptions()


class Database:
    """An engine plus the dialect's write-transaction discipline (see the module docstring)."""

    def __init__(self, url: str | URL, options: DatabaseOptions = DEFAULT_OPTIONS):
        self.url = normalise_url(url)
        self.options = options
        self.dialect = self.url.get_backend_name()
        self._writer: threading.Lock | None = None
        if self.dialect == "sqlite":
            if self.url.database in (None, "", ":memory:"):
                raise ValueError("an in-memory SQLite database cannot be shared between connections; "
                                 "give a file: sqlite:///PATH")
            self.engine = create_engine(self.url, echo=options.echo, pool_size=options.pool_size,
                                        max_overflow=options.max_overflow, pool_timeout=options.pool_timeout_s,
                                        connect_args={"timeout": options.sqlite_busy_timeout_s,
                                                      "check_same_thread": False})
            _configure_sqlite(self.engine, options)
            self._writer = threading.Lock()
        else:
            self.engine = create_engine(self.url, echo=options.echo, pool_size=options.pool_size,
                                        max_overflow=options.max_overflow, pool_timeout=options.pool_timeout_s,
                                        pool_pre_ping=True)

    @property
    def dbapi(self) -> Any:
        """The driver's DB-API module (its exception classes: statements run on the driver directly raise
        them rather than SQLAlchemy's)."""
        return self.engine.dialect.loaded_dbapi

    @property
    def locks_rows(self) -> bool:
        """True where ``FOR UPDATE`` locks rows (PostgreSQL); SQLite locks the database instead."""
        return self.dialect == "postgresql"

    @contextmanager
    def write(self) -> Iterator[Connection]:
        """One write transaction: commits on success, rolls back on any exception."""
        with self._writer if self._writer is not None else nullcontext(), self.engine.connect() as conn:
            if self.dialect == "sqlite":
                conn.execution_options(sqlite_begin="BEGIN IMMEDIATE")
            with conn.begin():
                yield conn

    @contextmanager
    def read(self) -> Iterator[Connection]:
        """One read transaction: a consistent snapshot (WAL on SQLite, READ COMMITTED statements on PostgreSQL)."""
        with self.engine.connect() as conn, conn.begin():
            yield conn

    def dispose(self) -> None:
        self.engine.dispose()


def _configure_sqlite(engine: Engine, options: DatabaseOptions) -> None:
    busy_ms = int(options.sqlite_busy_timeout_s * 1000)
    synchronous = options.sqlite_synchronous.upper()

    @event.listens_for(engine, "connect")
    def _on_connect(dbapi_connection, _record):
        # Let SQLAlchemy's begin event issue BEGIN, instead of pysqlite deciding when.
        dbapi_connection.isolation_level = None
        cur = dbapi_connection.cursor()
        cur.execute("PRAGMA journal_mode=WAL")
        cur.execute(f"PRAGMA busy_timeout={busy_ms}")
        cur.execute(f"PRAGMA synchronous={synchronous}")
        cur.execute("PRAGMA foreign_keys=ON")
        # A larger page cache and fewer, larger checkpoints: about +10% trials/s at 64 clients (measured, see
        # docs/benchmarks.md); the WAL may grow to ~40 MB between checkpoints.
        cur.execute("PRAGMA cache_size=-32768")
        cur.execute("PRAGMA wal_autocheckpoint=10000")
        cur.close()

    @event.listens_for(engine, "begin")
    def _on_begin(conn):
        # Straight to the driver: this runs once per transaction, on the hot path.
        conn.connection.driver_connection.execute(conn.get_execution_options().get("sqlite_begin", "BEGIN"))
