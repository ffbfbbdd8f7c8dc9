"""Connection deadlines uvicorn lacks: ``TeachdHttpProtocol``, its httptools protocol with a header deadline.

uvicorn closes a keep-alive connection that stays idle ``timeout_keep_alive``
seconds, but its timer stops at the first byte: a client that sends its
request headers a byte at a time holds the connection (a file descriptor, a
parser) forever, and 60 of them were still open after 30 s. Here the whole
wait for a request's headers, from the connection's start or the previous
answer to the end of the headers, is bounded by ``header_timeout_s``: past it a
connection that has begun a request gets 408 and is closed, an idle one is
closed. The body has its own deadline in ``middleware.BodyLimit``.

The protocol is also where a graceful stop shows first (uvicorn calls
``shutdown`` on every connection): it starts the drain of ``DRAIN``, the
deadlines of the bodies being read (``middleware.BodyLimit``), which cuts
them short.

This module imports nothing of teachd beyond itself: a worker process of
``--workers N`` loads it while unpickling its config, before it answers the
supervisor's first health check (5 s).
"""

from __future__ import annotations

import asyncio
import logging
import time

from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol

log = logging.getLogger(__name__)

_LATE = b"the request headers did not arrive in time"
_TIMEOUT_408 = (b"HTTP/1.1 408 Request Timeout\r\ncontent-type: text/plain; charset=utf-8\r\ncontent-length: "
                + str(len(_LATE)).encode() + b"\r\nconnection: close\r\n\r\n" + _LATE)


DRAIN_GRACE_S = 1.0
_SWEEP_S = 0.25


class BodyDeadlines:
    """The deadlines of the request bodies being read in this process, and whether a graceful stop has begun.

    One timer per process, not one per request: ``asyncio.timeout`` costs ~30 us a request on this machine
    (a timer handle pushed on the loop's heap, then cancelled), more than the rest of the middleware stack. A
    read registers its task and deadline (a dict entry); a sweep every 0.25 s while reads are under way
    cancels the tasks past their deadline, marked so that the read can tell this cancel from any other. A
    deadline is thus met to within 0.25 s. A graceful stop (``begin``) moves every deadline to at most
    ``DRAIN_GRACE_S`` from now, and new reads get no more than that.
    """

    def __init__(self) -> None:
        self.draining = False
        self._deadlines: dict[asyncio.Task, float] = {}
        self._expired: set[asyncio.Task] = set()
        self._sweep: asyncio.TimerHandle | None = None

    def watch(self, task: asyncio.Task, timeout_s: float) -> None:
        self._deadlines[task] = time.monotonic() + (min(timeout_s, DRAIN_GRACE_S) if self.draining else timeout_s)
        if self._sweep is None:
            self._sweep = asyncio.get_running_loop().call_later(_SWEEP_S, self._cancel_late)

    def unwatch(self, task: asyncio.Task) -> bool:
        """Stop watching ``task``; True if its deadline passed and it was cancelled for that."""
        self._deadlines.pop(task, None)
        if task in self._expired:
            self._expired.discard(task)
            return True
        return False

    def begin(self) -> None:
        if self.draining:
            return
        self.draining = True
        if self._deadlines:
            latest = time.monotonic() + DRAIN_GRACE_S
            for task, deadline in self._deadlines.items():
                self._deadlines[task] = min(deadline, latest)

    def _cancel_late(self) -> None:
        self._sweep = None
        if not self._deadlines:
            return
        now = time.monotonic()
        for task in [t for t, deadline in self._deadlines.items() if deadline <= now]:
            del self._deadlines[task]
            self._expired.add(task)
            task.cancel()
        self._sweep = asyncio.get_running_loop().call_later(_SWEEP_S, self._cancel_late)


DRAIN = BodyDeadlines()


class TeachdHttpProtocol(HttpToolsProtocol):
    """uvicorn's httptools protocol, with a deadline on request headers and the stop's drain (module docstring)."""

    def __init__(self, *args, header_timeout_s: float = 10.0, **kwargs):
        super().__init__(*args, **kwargs)
        self.header_timeout_s = header_timeout_s
        self._header_deadline: asyncio.TimerHandle | None = None
        self._in_headers = False

    def connection_made(self, transport) -> None:
        super().connection_made(transport)
        self._arm()

    def connection_lost(self, exc: Exception | None) -> None:
        self._disarm()
        super().connection_lost(exc)

    def on_message_begin(self) -> None:
        self._in_headers = True
        super().on_message_begin()

    def on_headers_complete(self) -> None:
        self._in_headers = False
        self._disarm()
        super().on_headers_complete()

    def on_response_complete(self) -> None:
        super().on_response_complete()
        # Waiting for the next request's headers again (unless a pipelined request has them already).
        if not self.transport.is_closing() and (self.cycle is None or self.cycle.response_complete):
            self._arm()

    def shutdown(self) -> None:
        DRAIN.begin()
        super().shutdown()

    def _arm(self) -> None:
        self._disarm()
        if self.header_timeout_s > 0:
            self._header_deadline = self.loop.call_later(self.header_timeout_s, self._headers_late)

    def _disarm(self) -> None:
        if self._header_deadline is not None:
            self._header_deadline.cancel()
            self._header_deadline = None

    def _headers_late(self) -> None:
        self._header_deadline = None
        if self.transport.is_closing() or not (self.cycle is None or self.cycle.response_complete):
            return
        if self._in_headers:
            log.debug("request headers not complete in time: connection closed", extra={"client": self.client})
            self.transport.write(_TIMEOUT_408)
        self.transport.close()
