"""PostgreSQL statements run on the event loop: psycopg's async connections, no thread hand-off.

The trial post's two statements (``direct.HEAD``, ``direct.APPEND_COMMIT``)
are each one round trip. Run through SQLAlchemy's pool on a worker thread,
the hand-off to the thread (anyio's), the checkout and its ping cost more CPU
than the statement. ``AsyncStatements`` keeps a few autocommit connections
per event loop instead, each statement prepared once per connection.

A connection that fails is closed and not reused; the caller's ``guard``
turns the error into ``Unavailable`` (503: retry; every write is idempotent
by its trial ids).
"""

from __future__ import annotations

import asyncio
import weakref
from collections.abc import Mapping
from typing import Any

from sqlalchemy.engine.url import URL

_SIZE = 8


def conninfo(url: URL) -> dict[str, Any]:
    """psycopg's connection arguments for a SQLAlchemy URL (``options`` and other query parameters kept)."""
    args: dict[str, Any] = url.translate_connect_args(username="user", database="dbname")
    args.update({k: v for k, v in url.query.items() if isinstance(v, str)})
    return args


class AsyncStatements:
    def __init__(self, url: URL, size: int = _SIZE):
        self.args = conninfo(url)
        self.size = size
        self._pools: weakref.WeakKeyDictionary[asyncio.AbstractEventLoop, _Pool] = weakref.WeakKeyDictionary()

    async def fetchone(self, sql: str, params: Mapping[str, Any]) -> tuple | None:
        loop = asyncio.get_running_loop()
        pool = self._pools.get(loop)
        if pool is None:
            pool = self._pools[loop] = _Pool(self.args, self.size)
        return await pool.fetchone(sql, params)

    def close(self) -> None:
        for pool in list(self._pools.values()):
            pool.close()
        self._pools.clear()


class _Pool:
    """Connections of one event loop: at most ``size``, reused last in, first out."""

    def __init__(self, args: dict[str, Any], size: int):
        self.args = args
        self.idle: list[Any] = []
        self.slots = asyncio.Semaphore(size)

    async def fetchone(self, sql: str, params: Mapping[str, Any]) -> tuple | None:
        import psycopg

        async with self.slots:
            conn = self.idle.pop() if self.idle else await psycopg.AsyncConnection.connect(
                autocommit=True, **self.args)
            try:
                cursor = await conn.execute(sql, params, prepare=True)
                row = await cursor.fetchone()
            except psycopg.Error:
                if conn.broken or conn.closed:
                    conn.pgconn.finish()
                else:
                    self.idle.append(conn)
                raise
            except BaseException:  # cancelled mid-statement: the connection's state is unknown
                conn.pgconn.finish()
                raise
            self.idle.append(conn)
            return row

    def close(self) -> None:
        for conn in self.idle:
            conn.pgconn.finish()
        self.idle.clear()
