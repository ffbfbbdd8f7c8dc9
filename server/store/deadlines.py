"""Client-side deadlines for PostgreSQL calls made through the blocking driver (SQLAlchemy's connections).

The server's ``statement_timeout`` bounds a statement the server is running. It cannot bound a call whose
packets never reach the server or whose answer never comes back (a network partition: packets held, not
refused), and libpq has no timeout of its own for a query. TCP keepalives and ``tcp_user_timeout`` end such a
connection eventually, but only where the kernel sees its packets go unacknowledged, and in tens of seconds.
So every transaction on a pooled connection runs under a deadline: a watchdog thread that finds it passed
shuts the connection's socket down, which wakes the blocked call with a lost-connection error (SQLAlchemy
then discards the connection, and the store's ``guard`` answers 503). One thread and a heap serve every
connection: arming and disarming cost a lock and a heap push, not a timer thread per call.

Why a shutdown is safe: the watchdog fires only while the call that armed it still holds the connection
(disarming and firing take the same lock, and a call disarms before it gives the connection back), so the
descriptor it shuts down is the connection's own, never one the kernel has handed to someone else since.
"""

from __future__ import annotations

import heapq
import itertools
import logging
import os
import socket
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

log = logging.getLogger(__name__)


class _Armed:
    __slots__ = ("active", "at", "fd")

    def __init__(self, fd: int, at: float):
        self.fd, self.at, self.active = fd, at, True


class Watchdog:
    """Shuts down the socket of a call that outlives its deadline (see the module docstring)."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._heap: list[tuple[float, int, _Armed]] = []
        self._seq = itertools.count()
        self._thread: threading.Thread | None = None

    @contextmanager
    def deadline(self, fd: int, timeout_s: float | None) -> Iterator[_Armed | None]:
        """Within the block, the socket ``fd`` is shut down once ``timeout_s`` has passed (None: no deadline)."""
        if timeout_s is None or timeout_s <= 0:
            yield None
            return
        armed = self.arm(fd, timeout_s)
        try:
            yield armed
        finally:
            self.disarm(armed)

    def arm(self, fd: int, timeout_s: float) -> _Armed:
        armed = _Armed(fd, time.monotonic() + timeout_s)
        with self._cond:
            heapq.heappush(self._heap, (armed.at, next(self._seq), armed))
            if self._thread is None:
                self._thread = threading.Thread(target=self._run, name="teachd-db-watchdog", daemon=True)
                self._thread.start()
            if self._heap[0][2] is armed:
                self._cond.notify()
        return armed

    def disarm(self, armed: _Armed) -> None:
        with self._cond:
            armed.active = False  # left in the heap: dropped when it comes up (cheaper than a removal)

    def _run(self) -> None:
        with self._cond:
            while True:
                while self._heap and not self._heap[0][2].active:
                    heapq.heappop(self._heap)
                if not self._heap:
                    self._cond.wait()
                    continue
                wait = self._heap[0][0] - time.monotonic()
                if wait > 0:
                    self._cond.wait(wait)
                    continue
                _, _, armed = heapq.heappop(self._heap)
                armed.active = False
                _shut_down(armed.fd)  # under the lock: the call cannot disarm and free the descriptor meanwhile


def _shut_down(fd: int) -> None:
    try:
        with socket.socket(fileno=os.dup(fd)) as sock:  # the duplicate is closed; the shutdown is the socket's
            sock.shutdown(socket.SHUT_RDWR)
        log.warning("database call passed its deadline: connection shut down", extra={"fd": fd})
    except OSError as exc:  # already closed by its owner: nothing left to wake
        log.debug("watchdog: could not shut down a connection", extra={"error": str(exc)})


WATCHDOG = Watchdog()
