"""Hot-path statements, compiled once per dialect and run straight on the driver's cursor.

Posting a trial runs four or five small statements. Through SQLAlchemy each
execution builds a cache key, an execution context and a result wrapper,
which together cost several times what SQLite spends on the statement itself.
``Prepared`` keeps what SQLAlchemy would send, compiled once: the SQL text
(the dialect's own, casts and locking clause included) and the bind
processors of each parameter's type, so a value is stored exactly as
SQLAlchemy stores it and every other query reads it back unchanged.

Only for statements whose results need no type processing (integers, text,
NULL checks). Everything else goes through SQLAlchemy as usual.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from operator import itemgetter
from typing import Any, cast

from sqlalchemy import Connection
from sqlalchemy.engine import Dialect
from sqlalchemy.sql import ClauseElement
from sqlalchemy.sql.compiler import SQLCompiler


class Prepared:
    def __init__(self, statement: ClauseElement, dialect: Dialect, column_keys: Sequence[str] | None = None):
        compiled = cast(SQLCompiler, statement.compile(dialect=dialect,
                                                       column_keys=list(column_keys) if column_keys else None))
        self.sql = compiled.string
        self.positional = bool(compiled.positional)
        self.names = list(compiled.positiontup or ()) if self.positional else list(compiled.binds)
        self.processors = [(name, compiled.binds[name].type.dialect_impl(dialect).bind_processor(dialect))
                           for name in self.names]
        # The values in order in one C call, then the processors of the few columns that have one.
        self._get: Callable[[dict[str, Any]], Any]
        if len(self.names) > 1:
            self._get = itemgetter(*self.names)
        else:  # itemgetter of one name gives the value itself, of none is an error
            names = tuple(self.names)

            def get(values: dict[str, Any]) -> tuple:
                return tuple(values[n] for n in names)
            self._get = get
        self._processed = [(i, p) for i, (_, p) in enumerate(self.processors) if p is not None]

    def _params(self, values: dict[str, Any]):
        row = list(self._get(values))
        for i, process in self._processed:
            row[i] = process(row[i])
        return row if self.positional else dict(zip(self.names, row, strict=True))

    def execute(self, conn: Connection, values: dict[str, Any]):
        """Run once; returns the driver's cursor (fetch from it)."""
        cursor = driver(conn).cursor()
        cursor.execute(self.sql, self._params(values))
        return cursor

    def executemany(self, conn: Connection, rows: Sequence[dict[str, Any]]) -> None:
        cursor = driver(conn).cursor()
        cursor.executemany(self.sql, self._many(rows))
        cursor.close()

    def _many(self, rows: Sequence[dict[str, Any]]) -> list:
        """``_params`` of each row, a processor run once for a value that is the very object of the row before
        (the batch's one time, a NULL, ``False``): a 1000-trial insert ran the time's processor 1000 times, a
        third of its CPU. Processors are functions of the value alone."""
        last: dict[int, tuple[Any, Any]] = {i: (_UNSEEN, None) for i, _ in self._processed}
        out = []
        for values in rows:
            row = list(self._get(values))
            for i, process in self._processed:
                value = row[i]
                seen, done = last[i]
                if value is not seen:
                    done = process(value)
                    last[i] = (value, done)
                row[i] = done
            out.append(row if self.positional else dict(zip(self.names, row, strict=True)))
        return out

    def first(self, conn: Connection, values: dict[str, Any]) -> tuple | None:
        cursor = self.execute(conn, values)
        row = cursor.fetchone()
        cursor.close()
        return row

    def all(self, conn: Connection, values: dict[str, Any]) -> list[tuple]:
        cursor = self.execute(conn, values)
        rows = cursor.fetchall()
        cursor.close()
        return rows


_UNSEEN = object()


def driver(conn: Connection) -> Any:
    """The DB-API connection under a SQLAlchemy one (always there while the connection is open)."""
    raw = conn.connection.driver_connection
    assert raw is not None, "the connection is closed"
    return raw
