"""PostgreSQL statements run on the event loop: psycopg's async connections, no thread hand-off.

The trial post's two statements (``direct.HEAD``, ``direct.APPEND_COMMIT``)
are each one round trip. Run through SQLAlchemy's pool on a worker thread,
the hand-off to the thread (anyio's), the checkout and its ping cost more CPU
than the statement. ``AsyncStatements`` keeps a few autocommit connections
per event loop instead, each statement prepared once per connection.

Every call is bounded: the connection parameters of ``database`` (connect
timeout, keepalives, the server's statement timeout), and a client-side
deadline for the partition in which the server never hears of the statement:
the statement runs under the ``deadlines`` watchdog (a lock and a heap push: a
few microseconds, where an ``asyncio.timeout`` costs 15 here), and only the
slow phases (waiting for a free connection, connecting) under an asyncio timer.

A connection that fails is closed and not reused. What a failure means for the
caller: before the statement was sent, or a statement the server refused, or
a read: nothing was written (the caller's ``guard`` answers ``Unavailable``);
a write (``writes=True``: one autocommit statement is its own transaction)
whose connection failed or whose deadline passed once it was sent:
``OutcomeUnknown``, the server may have committed it (retry with the same
trial ids: every write is idempotent by them).
"""

from __future__ import annotations

import asyncio
import select
import time
import weakref
from collections.abc import Mapping
from typing import Any

from sqlalchemy.engine.url import URL

from .deadlines import WATCHDOG
from .errors import OutcomeUnknown, Unavailable

_SIZE = 8


def conninfo(url: URL, extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """psycopg's connection arguments for a SQLAlchemy URL (``options`` and other query parameters kept),
    with ``extra`` on top."""
    args: dict[str, Any] = url.translate_connect_args(username="user", database="dbname")
    args.update({k: v for k, v in url.query.items() if isinstance(v, str)})
    args.update(extra or {})
    return args


class AsyncStatements:
    def __init__(self, url: URL, connect_args: Mapping[str, Any] | None = None, timeout_s: float | None = None,
                 size: int = _SIZE):
        self.args = conninfo(url, connect_args)
        self.size = size
        self.timeout_s = timeout_s
        self._pools: weakref.WeakKeyDictionary[asyncio.AbstractEventLoop, _Pool] = weakref.WeakKeyDictionary()

    async def fetchone(self, sql: str, params: Mapping[str, Any], writes: bool = False) -> tuple | None:
        loop = asyncio.get_running_loop()
        pool = self._pools.get(loop)
        if pool is None:
            pool = self._pools[loop] = _Pool(self.args, self.size)
        sent = [False]
        try:
            return await pool.fetchone(sql, params, writes, sent, self.timeout_s)
        except TimeoutError:  # no free connection, or no connection made, within the deadline: nothing sent
            raise Unavailable(f"the database did not answer within {self.timeout_s:g} s; nothing was written: "
                              "retry shortly") from None

    def close(self) -> None:
        for pool in list(self._pools.values()):
            pool.close()
        self._pools.clear()


def _unknown(why: str) -> OutcomeUnknown:
    return OutcomeUnknown(f"the connection to the database failed while the write ran ({why}): it may or may "
                          "not be stored. Retry with the same trial ids (a stored trial is acknowledged again, "
                          "never applied twice)")


def _left(timeout_s: float | None, started: float) -> float | None:
    """What is left of the call's deadline (at least a little: a phase that starts late still gets to try)."""
    return None if timeout_s is None else max(0.05, timeout_s - (time.monotonic() - started))


class _Pool:
    """Connections of one event loop: at most ``size``, reused last in, first out, each with its one cursor (a
    cursor made per statement cost ~20 us of CPU: its adapters' map is copied from the connection's)."""

    def __init__(self, args: dict[str, Any], size: int):
        self.args = args
        self.idle: list[tuple[Any, Any]] = []  # (connection, its cursor)
        self.slots = asyncio.Semaphore(size)

    async def fetchone(self, sql: str, params: Mapping[str, Any], writes: bool, sent: list[bool],
                       timeout_s: float | None) -> tuple | None:
        """``sent[0]`` turns True once the statement may have reached the server."""
        import psycopg

        started = time.monotonic()
        if self.slots.locked():  # every connection busy: wait for one, within the deadline
            async with asyncio.timeout(timeout_s):
                await self.slots.acquire()
        else:
            await self.slots.acquire()  # at once
        try:
            for attempt in (1, 2):
                idle = self._idle_usable()
                reused = idle is not None
                if idle is None:
                    async with asyncio.timeout(_left(timeout_s, started)):
                        conn = await psycopg.AsyncConnection.connect(autocommit=True, **self.args)
                    idle = (conn, conn.cursor())
                conn, cursor = idle
                try:
                    sent[0] = True
                    with WATCHDOG.deadline(conn.pgconn.socket, _left(timeout_s, started)) as armed:
                        await cursor.execute(sql, params, prepare=True)
                        row = await cursor.fetchone()
                except psycopg.Error as exc:
                    if not (conn.broken or conn.closed):  # the server refused the statement and rolled it back
                        self.idle.append(idle)
                        raise
                    conn.pgconn.finish()
                    # The connections idle beside it most likely lost the server too (a restart, a failover):
                    # close them rather than fail a call on each.
                    self.close()
                    why = (f"no answer within {timeout_s:g} s" if armed is not None and armed.fired
                           else str(exc).strip().splitlines()[0] if str(exc).strip() else "connection lost")
                    if writes:
                        raise _unknown(why) from exc
                    if armed is not None and armed.fired:
                        raise Unavailable(f"the database did not answer within {timeout_s:g} s; nothing was "
                                          "written: retry shortly") from None
                    if reused and attempt == 1:  # a read on a connection that went stale while idle: once more
                        continue
                    raise
                except BaseException:  # cancelled mid-statement (a client gone, a shutdown): its state is unknown
                    conn.pgconn.finish()
                    raise
                self.idle.append(idle)
                return row
            raise AssertionError("unreachable: the second attempt returns or raises")
        finally:
            self.slots.release()

    def _idle_usable(self) -> tuple[Any, Any] | None:
        """An idle connection that has not heard from the server since its last answer, or None. An idle
        connection has nothing to read: a readable socket means the server closed it or reset it (a restart),
        or sent it a FATAL (an administrator, a timeout). The check is one zero-timeout poll, no round trip, so
        a write never goes out on a connection that was already dead (which would leave its outcome unknown)."""
        while self.idle:
            idle = self.idle.pop()
            conn = idle[0]
            if not (conn.closed or conn.broken) and not select.select([conn.pgconn.socket], [], [], 0)[0]:
                return idle
            conn.pgconn.finish()
        return None

    def close(self) -> None:
        for conn, _ in self.idle:
            conn.pgconn.finish()
        self.idle.clear()
