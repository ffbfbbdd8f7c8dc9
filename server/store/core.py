"""What every part of ``Store`` stands on: the database, the writer, the statements, and the student lookup."""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, TypeVar

import anyio.to_thread
from sqlalchemy import Connection, Row, func, select
from sqlalchemy.exc import DataError, DBAPIError, OperationalError
from sqlalchemy.exc import TimeoutError as PoolTimeout

from . import migrate
from .database import DEFAULT_OPTIONS, Database, DatabaseOptions, postgres_connect_args
from .errors import Conflict, InvalidInput, NotFound, StoreError, Unavailable
from .pgasync import AsyncStatements
from .statements import COHORTS, SELECT_STUDENT, S, Statements
from .writer import Tx, writer_for

log = logging.getLogger(__name__)
R = TypeVar("R")


class StoreCore:
    """The database and how to run reads and writes on it; ``Store`` adds its parts."""

    def __init__(self, url: str, options: DatabaseOptions = DEFAULT_OPTIONS):
        self.db = Database(url, options)
        self.writer = writer_for(self.db)
        self.sql = Statements(self.db.engine.dialect, self.db.locks_rows)
        #: PostgreSQL: the trial post's statements, on the event loop.
        self.pg = AsyncStatements(self.db.url, postgres_connect_args(self.db.url, options), options.call_timeout_s
                                  ) if self.dialect == "postgresql" else None

    @property
    def dialect(self) -> str:
        return self.db.dialect

    def close(self) -> None:
        if self.pg is not None:
            self.pg.close()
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
        """Database trouble becomes ``Unavailable`` (nothing written, retry); refusals pass through, and so does
        ``OutcomeUnknown`` (a write that may be stored: raised where the COMMIT or the one statement failed)."""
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
        except self.db.dbapi.DataError as exc:  # the same, from a statement run on the driver itself (``direct``)
            raise InvalidInput(f"a value is out of range for the database: {str(exc).splitlines()[0]}") from exc
        except (self.db.dbapi.OperationalError, self.db.dbapi.InterfaceError) as exc:
            log.warning("database unavailable", extra={"error": str(exc).splitlines()[0]})
            raise Unavailable("the database is busy or unreachable; nothing was written: retry shortly") from exc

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

    # -- the student lookup every part needs -------------------------------------------
    def student_row(self, conn: Connection, tenant_id: int, student_id: str, lock: bool = False,
                    with_state: bool = False) -> Row | None:
        q = SELECT_STUDENT[(lock and self.db.locks_rows, with_state)]
        return conn.execute(q, {"tenant_id": tenant_id, "student_id": student_id}).first()

    def require(self, conn: Connection, tenant_id: int, student_id: str, lock: bool = False,
                with_state: bool = False) -> Row:
        row = self.student_row(conn, tenant_id, student_id, lock, with_state)
        if row is None:
            raise self.missing(conn, tenant_id, student_id)
        return row

    def missing(self, conn: Connection, tenant_id: int, student_id: str) -> NotFound:
        """The refusal for a student the tenant does not have: one whose id differs only in case is named (a
        typed id, ``m042`` for ``M042``, must not invite a second animal), else how to create it."""
        near = conn.execute(select(S.c.student_id).where(S.c.tenant_id == tenant_id,
                                                         func.lower(S.c.student_id) == student_id.lower())
                            .order_by(S.c.student_id).limit(1)).scalar()
        if near is not None:
            return NotFound(f"no student {student_id!r}; did you mean {near!r}? (ids are case-sensitive) Else "
                            f"create it with PUT /v1/students/{student_id}")
        return not_found(student_id)

    def missing_student(self, tenant_id: int, student_id: str) -> NotFound:
        """``missing``, in a read of its own (for callers without a connection)."""
        with self.guard(), self.db.read() as conn:
            return self.missing(conn, tenant_id, student_id)


    # -- the cohort lookup of students and cohorts -------------------------------------------
    def cohort_row(self, conn: Connection, tenant_id: int, cohort_id: str, lock: bool = False) -> Row:
        """The cohort's row; ``NotFound`` (saying how to create it) when the tenant has none of that id."""
        q = select(COHORTS).where(COHORTS.c.tenant_id == tenant_id, COHORTS.c.cohort_id == cohort_id)
        row = conn.execute(q.with_for_update() if lock and self.db.locks_rows else q).first()
        if row is None:
            raise NotFound(f"no cohort {cohort_id!r}: create it with PUT /v1/cohorts/{cohort_id}")
        return row

    def open_cohort(self, conn: Connection, tenant_id: int, cohort_id: str) -> Row:
        """``cohort_row``, refused (``Conflict``) when the cohort is archived: it takes no new students."""
        row = self.cohort_row(conn, tenant_id, cohort_id)
        if row.archived_at is not None:
            raise Conflict(f"cohort {cohort_id!r} is archived: it takes no new students; unarchive it with POST "
                           f"/v1/cohorts/{cohort_id}/unarchive", code="archived")
        return row


def not_found(student_id: str) -> NotFound:
    return NotFound(f"no student {student_id!r}: create it with PUT /v1/students/{student_id}")


def archived(student_id: str, what: str) -> Conflict:
    """The refusal of a write to an archived student, with the way out."""
    return Conflict(f"student {student_id!r} is archived: it takes no {what}; unarchive it with POST "
                    f"/v1/students/{student_id}/unarchive (an admin key) to go on", code="archived")
