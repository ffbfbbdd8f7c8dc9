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
import math
import os
import socket
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

log = logging.getLogger(__name__)


class _Armed:
    __slots__ = ("active", "at", "fd", "fired")

    def __init__(self, fd: int, at: float):
        self.fd, self.at, self.active, self.fired = fd, at, True, False


class Watchdog:
    """Shuts down the socket of a call that outlives its deadline (see the module docstring).

    Cheap on the caller's side: arming takes the lock and pushes on a heap; the watchdog thread is woken only
    when a deadline comes before the time it already means to wake (a timeout shorter than any before), not
    per call, and it wakes at most every ``RESOLUTION_S``: a deadline may pass by that much before it fires.
    Disarmed entries stay in the heap until they come up.
    """

    RESOLUTION_S = 0.25

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._heap: list[tuple[float, int, _Armed]] = []
        self._seq = itertools.count()
        self._thread: threading.Thread | None = None
        self._wake_at = math.inf  # when the watchdog thread wakes next, by itself
        self._shortest = math.inf  # the shortest timeout armed yet: how long an idle watchdog sleeps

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
            self._shortest = min(self._shortest, timeout_s)
            heapq.heappush(self._heap, (armed.at, next(self._seq), armed))
            if self._thread is None:
                self._thread = threading.Thread(target=self._run, name="teachd-db-watchdog", daemon=True)
                self._thread.start()
            if armed.at < self._wake_at:
                self._cond.notify()
        return armed

    def disarm(self, armed: _Armed) -> None:
        with self._cond:
            armed.active = False  # left in the heap: dropped when it comes up (cheaper than a removal)

    def _run(self) -> None:
        with self._cond:
            while True:
                now = time.monotonic()
                while self._heap and (not self._heap[0][2].active or self._heap[0][0] <= now):
                    _, _, armed = heapq.heappop(self._heap)
                    if armed.active:
                        armed.active, armed.fired = False, True
                        _shut_down(armed.fd)  # under the lock: the call cannot disarm and free it meanwhile
                # Idle, it sleeps the shortest timeout: a deadline armed meanwhile comes no sooner, so arming
                # never has to wake it (waking it per call cost more than the rest of the watchdog).
                self._wake_at = max(self._heap[0][0] if self._heap else now + self._shortest,
                                    now + self.RESOLUTION_S)
                self._cond.wait(self._wake_at - now)


def _shut_down(fd: int) -> None:
    try:
        with socket.socket(fileno=os.dup(fd)) as sock:  # the duplicate is closed; the shutdown is the socket's
            sock.shutdown(socket.SHUT_RDWR)
        log.warning("database call passed its deadline: connection shut down", extra={"fd": fd})
    except OSError as exc:  # already closed by its owner: nothing left to wake
        log.debug("watchdog: could not shut down a connection", extra={"error": str(exc)})


WATCHDOG = Watchdog()
