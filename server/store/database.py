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

PostgreSQL connections are bounded in time (``postgres_connect_args``): a
connect timeout, the server's ``statement_timeout`` and
``idle_in_transaction_session_timeout``, TCP keepalives and
``tcp_user_timeout``; a pooled connection is pinged on checkout, under a
deadline; and every transaction runs under a client-side deadline a little
past the statement timeout (``deadlines``), for the partition in which the
server never hears of a statement to time it out. A COMMIT that fails for a
lost connection raises ``OutcomeUnknown``: the server may have committed.
"""

from __future__ import annotations

import contextlib
import math
import threading
from collections.abc import Iterator
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass
from typing import Any, Literal

from sqlalchemy import Connection, Engine, RootTransaction, create_engine, event
from sqlalchemy.engine import make_url
from sqlalchemy.engine.url import URL
from sqlalchemy.exc import DBAPIError, DisconnectionError

from .deadlines import WATCHDOG
from .errors import OutcomeUnknown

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
    # PostgreSQL (see the module docstring); 0 turns a server-side timeout off.
    connect_timeout_s: float = 5.0
    statement_timeout_s: float = 10.0
    idle_in_transaction_timeout_s: float = 30.0
    keepalives_idle_s: int = 10

    @property
    def call_timeout_s(self) -> float | None:
        """How long teachd waits for one PostgreSQL call before it gives up on the connection: the server's
        statement timeout and a grace for the server's own answer to arrive (None: no statement timeout)."""
        return self.statement_timeout_s + DEADLINE_GRACE_S if self.statement_timeout_s > 0 else None


DEADLINE_GRACE_S = 2.0
DEFAULT_OPTIONS = DatabaseOptions()


def postgres_connect_args(url: URL, options: DatabaseOptions) -> dict[str, Any]:
    """libpq's connection parameters that bound every wait: the connect timeout, TCP keepalives, the kernel's
    limit on unacknowledged data, and the server-side timeouts (as ``-c`` options after any the URL gives)."""
    server = []
    if options.statement_timeout_s > 0:
        server.append(f"-c statement_timeout={int(options.statement_timeout_s * 1000)}")
    if options.idle_in_transaction_timeout_s > 0:
        server.append(f"-c idle_in_transaction_session_timeout={int(options.idle_in_transaction_timeout_s * 1000)}")
    given = url.query.get("options")
    args: dict[str, Any] = {
        # libpq counts whole seconds, and treats fewer than 2 as 2
        "connect_timeout": max(2, math.ceil(options.connect_timeout_s)),
        "keepalives": 1, "keepalives_idle": options.keepalives_idle_s,
        "keepalives_interval": max(1, options.keepalives_idle_s // 3), "keepalives_count": 3,
    }
    if options.call_timeout_s is not None:
        args["tcp_user_timeout"] = int(options.call_timeout_s * 1000)
    given_list = [given] if isinstance(given, str) else list(given or ())
    if given_list or server:
        args["options"] = " ".join(given_list + server)
    return args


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
                                        connect_args=postgres_connect_args(self.url, options))
            _ping_on_checkout(self.engine, options)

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
    def write(self, bounded: bool = True) -> Iterator[Connection]:
        """One write transaction: commits on success, rolls back on any exception. ``OutcomeUnknown`` when the
        connection to PostgreSQL fails during the COMMIT. ``bounded=False`` (migrations): no statement
        timeout, no deadline."""
        with self._writer if self._writer is not None else nullcontext(), self.engine.connect() as conn, \
                self._deadline(conn, bounded):
            if self.dialect == "sqlite":
                conn.execution_options(sqlite_begin="BEGIN IMMEDIATE")
            tx = conn.begin()
            try:
                if not bounded and self.dialect == "postgresql":
                    conn.exec_driver_sql("SET LOCAL statement_timeout = 0")
                yield conn
            except BaseException:
                with contextlib.suppress(Exception):  # the connection may be gone; the body's error is the news
                    tx.rollback()
                raise
            self._commit(tx)

    @contextmanager
    def read(self) -> Iterator[Connection]:
        """One read transaction: a consistent snapshot (WAL on SQLite, READ COMMITTED statements on PostgreSQL)."""
        with self.engine.connect() as conn, self._deadline(conn, True), conn.begin():
            yield conn

    def _deadline(self, conn: Connection, bounded: bool) -> contextlib.AbstractContextManager:
        if self.dialect != "postgresql" or not bounded:
            return nullcontext()
        driver = conn.connection.driver_connection
        assert driver is not None, "a checked-out connection has its driver connection"
        return WATCHDOG.deadline(driver.fileno(), self.options.call_timeout_s)

    def _commit(self, tx: RootTransaction) -> None:
        try:
            tx.commit()
        except DBAPIError as exc:
            # SQLite commits a local file: a COMMIT that fails has written nothing. PostgreSQL: an error the
            # server reports (a serialization failure, a deferred constraint) means it rolled back; a connection
            # lost once the COMMIT was sent leaves the outcome with the server.
            sqlstate = getattr(exc.orig, "sqlstate", None)
            if self.dialect == "postgresql" and (sqlstate is None or sqlstate.startswith(("08", "57P"))):
                raise OutcomeUnknown("the connection to the database was lost during COMMIT: the write may or "
                                     "may not be stored. Retry with the same trial ids (a stored trial is "
                                     "acknowledged again, never applied twice)") from exc
            raise

    def dispose(self) -> None:
        self.engine.dispose()


def _ping_on_checkout(engine: Engine, options: DatabaseOptions) -> None:
    """The pool's pre-ping, under a deadline (SQLAlchemy's own ``pool_pre_ping`` would wait forever on a
    partition). A connection that fails it is replaced (``DisconnectionError``: the pool reconnects); a fresh
    connection needs no ping."""

    @event.listens_for(engine, "connect")
    def _fresh(_dbapi_connection, record):
        record.info["fresh"] = True

    @event.listens_for(engine, "checkout")
    def _ping(dbapi_connection, record, _proxy):
        if record.info.pop("fresh", False):
            return
        try:
            with WATCHDOG.deadline(dbapi_connection.fileno(), options.connect_timeout_s):
                engine.dialect.do_ping(dbapi_connection)
        except Exception as exc:  # any failure: this connection is not to be used
            raise DisconnectionError(f"the pooled connection failed its ping: {exc}") from exc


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
