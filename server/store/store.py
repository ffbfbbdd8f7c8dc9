"""The storage contract of teachd, on SQLAlchemy 2 (SQLite or PostgreSQL): persistence primitives only.

``Store`` reads and writes; it runs no teacher and decides nothing (the use
cases live in ``server.service``). Its parts, one concern each:
``tenants`` (tenants and keys), ``students`` (create, read, list, archive),
``transcript`` (the write head, appends, conditional snapshot writes, the
transcript's pages).

Contract (the shared suite in ``tests/store`` checks it on every backend):

* **One transaction per call.** Every write either commits all it writes or
  nothing: a refusal (``StoreError``) or any failure leaves no row behind.
* **Versioned snapshots.** A student's snapshot (engine state, counters) has a
  ``version``; a decision is written with ``commit`` / ``append_commit`` only
  if the version it was computed from is still the stored one, else the call
  writes nothing and answers False (the caller recomputes). So no lock is held
  while a teacher computes, and concurrent writers never lose an update.
* **Per-student order.** Appends to one student run one at a time (row locks
  on PostgreSQL, the one group-committing writer on SQLite); a trial's ``seq``
  is its place in the transcript, and every decision is computed over the
  transcript in that order.
* **Idempotent trials.** A trial id already stored for the student is
  acknowledged (counted in ``duplicates``) and not stored again; the same id
  with a different body is a ``Conflict`` and nothing of the batch is written.
* **Tenant isolation.** Every student call takes the tenant; a student of
  another tenant is ``NotFound``, exactly as one that does not exist.
* **Returned records are copies** and never change (``records``).
* **Thread-safe.** One ``Store`` serves all threads of a process; it caches
  nothing read from the database.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, TypeVar

import anyio.to_thread
from sqlalchemy.exc import DataError, DBAPIError, OperationalError
from sqlalchemy.exc import TimeoutError as PoolTimeout

from . import migrate
from .database import DEFAULT_OPTIONS, Database, DatabaseOptions
from .errors import InvalidInput, StoreError, Unavailable
from .statements import Statements
from .students import Students
from .tenants import Tenants
from .transcript import MAX_PAGE, Transcript
from .writer import Tx, writer_for

log = logging.getLogger(__name__)
R = TypeVar("R")

__all__ = ["MAX_PAGE", "Store"]


class Store(Tenants, Students, Transcript):
    """See the module docstring for the contract."""

    def __init__(self, url: str, options: DatabaseOptions = DEFAULT_OPTIONS):
        self.db = Database(url, options)
        self.writer = writer_for(self.db)
        self.sql = Statements(self.db.engine.dialect, self.db.locks_rows)

    @property
    def dialect(self) -> str:
        return self.db.dialect

    def close(self) -> None:
        self.writer.close()
        self.db.dispose()

    # -- running reads and writes -----------------------------------------------------
    def write(self, tx: Tx[R]) -> R:
        """Run a transaction function (``*_tx`` methods build them) and return its result once committed."""
        with self.guard():
            return self.writer.run(tx)

    async def write_async(self, tx: Tx[R]) -> R:
        """``write`` for the event loop: never blocks it (SQLite: the writer thread; PostgreSQL: a pool thread)."""
        with self.guard():
            return await self.writer.run_async(tx)

    async def read_async(self, fn: Callable[..., R], *args: Any) -> R:
        """A read for the event loop. SQLite: run here (a WAL read of a local file takes tens of
        microseconds and never waits for the writer, less than a thread hand-off costs); PostgreSQL: a
        network round trip, so on a pool thread."""
        if self.dialect == "sqlite":
            return fn(*args)
        return await anyio.to_thread.run_sync(fn, *args)

    @contextmanager
    def guard(self) -> Iterator[None]:
        """Database trouble becomes ``Unavailable`` (nothing written, retry); refusals pass through."""
        try:
            yield
        except StoreError:
            raise
        except DataError as exc:  # a value the schema let through but a column cannot hold: the caller's input
            raise InvalidInput(f"a value is out of range for the database: {str(exc.orig).splitlines()[0]}") from exc
        except (OperationalError, PoolTimeout) as exc:
            log.warning("database unavailable", extra={"error": str(exc).splitlines()[0]})
            raise Unavailable("the database is busy or unreachable; nothing was written: retry shortly") from exc
        except DBAPIError as exc:
            if exc.connection_invalidated:
                raise Unavailable("the database connection was lost; nothing was written: retry") from exc
            raise

    # -- schema -----------------------------------------------------------------------
    def check_schema(self) -> str:
        """The schema revision if it is this code's; ``SchemaMismatch`` (what to run) otherwise."""
        with self.guard(), self.db.read() as conn:
            return migrate.check(conn, self.db.url)

    def migrate(self) -> tuple[str | None, str]:
        with self.guard():
            return migrate.upgrade(self.db)

    def is_empty(self) -> bool:
        with self.guard(), self.db.read() as conn:
            return migrate.is_empty(conn)

    def ping(self) -> None:
        with self.guard(), self.db.read() as conn:
            conn.exec_driver_sql("SELECT 1")


