"""Where a write transaction runs: ``Writer``.

A write is a *transaction function* ``tx(conn) -> result``: it reads what it
needs under the student's lock, decides, writes, and returns. Where it runs
differs by backend:

* **PostgreSQL** (``DirectWriter``): in the calling thread, in its own
  transaction; the student's rows are locked with ``FOR UPDATE``, so writers
  for different students, in any process on any host, run in parallel.
* **SQLite** (``GroupCommitWriter``): SQLite has one writer per database, so
  every process runs its writes on one thread, which takes them in batches:
  ``BEGIN IMMEDIATE``, each transaction function inside its own ``SAVEPOINT``
  (a refusal or failure rolls back that one alone), one ``COMMIT`` for the
  batch. Results are handed back only after the COMMIT, so an answer never
  acknowledges a write that is not in the database. Batching spreads the cost
  of BEGIN/COMMIT (and of the fsync, with ``synchronous=FULL``) and of thread
  hand-offs over every request waiting at that moment; with one waiting, a
  batch is one request. Transaction functions of one batch run one after the
  other on one connection, so each sees the writes of those before it: the
  same serial order as one transaction each.

Either way a transaction function must not start another write (that would
wait for itself on SQLite).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import queue
import threading
from collections.abc import Callable
from typing import Any, TypeVar

from sqlalchemy import Connection
from sqlalchemy.exc import OperationalError
from sqlalchemy.exc import TimeoutError as PoolTimeout

from .. import metrics
from .database import Database
from .errors import StoreError, Unavailable
from .prepared import driver

log = logging.getLogger(__name__)
R = TypeVar("R")
Tx = Callable[[Connection], R]
MAX_BATCH = 64
_STOP = object()


class DirectWriter:
    """PostgreSQL: each transaction function in the caller's thread, in its own transaction."""

    def __init__(self, db: Database):
        self.db = db

    def run(self, tx: Tx[R]) -> R:
        with self.db.write() as conn:
            return tx(conn)

    async def run_async(self, tx: Tx[R]) -> R:
        import anyio.to_thread
        return await anyio.to_thread.run_sync(self.run, tx)

    def close(self) -> None:
        pass


class GroupCommitWriter:
    """SQLite: one thread runs every write of this process, in batches with one COMMIT each."""

    def __init__(self, db: Database, max_batch: int = MAX_BATCH):
        self.db = db
        self.max_batch = max_batch
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._loop, name="teachd-sqlite-writer", daemon=True)
        self._started = False
        self._start_lock = threading.Lock()

    def submit(self, tx: Tx[R], deliver: Callable[[bool, Any], None]) -> None:
        """Queue ``tx``; the writer calls ``deliver(ok, result or exception)`` after the batch's COMMIT."""
        if threading.current_thread() is self._thread:
            raise RuntimeError("a transaction function started another write; it would wait for itself")
        self._ensure_started()
        self._queue.put((tx, deliver))

    def run(self, tx: Tx[R]) -> R:
        # A bare lock as the hand-off: cheaper than a Future (whose Condition costs more than the wait).
        done = threading.Lock()
        done.acquire()
        box: list = []

        def deliver(ok: bool, value: Any) -> None:
            box.append((ok, value))
            done.release()

        self.submit(tx, deliver)
        done.acquire()
        ok, value = box[0]
        if ok:
            return value
        raise value

    async def run_async(self, tx: Tx[R]) -> R:
        loop = asyncio.get_running_loop()
        future = loop.create_future()

        def deliver(ok: bool, value: Any) -> None:
            loop.call_soon_threadsafe(_resolve, future, ok, value)

        self.submit(tx, deliver)
        return await future

    def close(self) -> None:
        if self._started:
            self._queue.put(_STOP)
            self._thread.join(timeout=30)

    def _ensure_started(self) -> None:
        if not self._started:
            with self._start_lock:
                if not self._started:
                    self._thread.start()
                    self._started = True

    def _loop(self) -> None:
        conn: Connection | None = None
        while True:
            first = self._queue.get()
            if first is _STOP:
                break
            batch = [first]
            stop = False
            while len(batch) < self.max_batch:
                try:
                    item = self._queue.get_nowait()
                except queue.Empty:
                    break
                if item is _STOP:
                    stop = True
                    break
                batch.append(item)
            try:
                if conn is None:
                    conn = self.db.engine.connect().execution_options(sqlite_begin="BEGIN IMMEDIATE")
                self._run_batch(conn, batch)
            except BaseException as exc:  # noqa: BLE001 - BEGIN or COMMIT failed: none of the batch is stored
                failure = _as_unavailable(exc, self.db)
                for _, deliver in batch:
                    deliver(False, failure)
                if conn is not None:
                    with contextlib.suppress(Exception):  # the connection is being discarded anyway
                        conn.close()
                    conn = None
            if stop:
                break
        if conn is not None:
            conn.close()

    def _run_batch(self, conn: Connection, batch: list[tuple[Tx, Callable]]) -> None:
        metrics.WRITE_BATCH.observe(len(batch))
        outcomes: list[tuple[Callable, bool, Any]] = []
        with conn.begin():
            # Savepoints straight through the driver: SQLAlchemy's begin_nested costs ~10x more, and
            # transaction functions never manage transactions themselves.
            raw = driver(conn)
            for tx, deliver in batch:
                raw.execute("SAVEPOINT tx")
                try:
                    result = tx(conn)
                except BaseException as exc:  # noqa: BLE001 - handed to the caller, the batch goes on
                    raw.execute("ROLLBACK TO tx")
                    raw.execute("RELEASE tx")
                    outcomes.append((deliver, False, exc))
                else:
                    raw.execute("RELEASE tx")
                    outcomes.append((deliver, True, result))
        for deliver, ok, value in outcomes:  # after COMMIT: only now is a write acknowledged
            deliver(ok, value)


def _resolve(future: asyncio.Future, ok: bool, value: Any) -> None:
    if future.cancelled():  # the client went away; the write stands
        return
    if ok:
        future.set_result(value)
    else:
        future.set_exception(value)


def _as_unavailable(exc: BaseException, db: Database) -> BaseException:
    """What the callers of a failed batch are told. SQLite's busy or locked database (another process holds the
    write lock past the busy timeout), raised by SQLAlchemy or, from the BEGIN that the ``begin`` hook runs on
    the driver itself, by sqlite3: ``Unavailable``, logged as a warning (an expected condition, not a bug)."""
    if isinstance(exc, StoreError):
        return exc
    if isinstance(exc, (OperationalError, PoolTimeout, db.dbapi.OperationalError)):
        reason = str(exc).splitlines()[0]
        log.warning("sqlite write batch failed", extra={"error": reason})
        if "locked" in reason or "busy" in reason:
            return Unavailable(f"the database is locked by another writer (waited {db.options.sqlite_busy_timeout_s:g}"
                               " s); nothing was written: retry shortly")
        return Unavailable("the database is busy or unreachable; nothing was written: retry shortly")
    log.error("sqlite write batch failed", exc_info=exc)
    return exc


def writer_for(db: Database) -> DirectWriter | GroupCommitWriter:
    return GroupCommitWriter(db) if db.dialect == "sqlite" else DirectWriter(db)
