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
``shutdown`` on every connection): it starts ``DRAIN``, which cuts short the
body reads under way (``middleware.BodyLimit``).

This module imports nothing of teachd beyond itself: a worker process of
``--workers N`` loads it while unpickling its config, before it answers the
supervisor's first health check (5 s).
"""

from __future__ import annotations

import asyncio
import logging

from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol

log = logging.getLogger(__name__)

_LATE = b"the request headers did not arrive in time"
_TIMEOUT_408 = (b"HTTP/1.1 408 Request Timeout\r\ncontent-type: text/plain; charset=utf-8\r\ncontent-length: "
                + str(len(_LATE)).encode() + b"\r\nconnection: close\r\n\r\n" + _LATE)


DRAIN_GRACE_S = 1.0


class Drain:
    """Whether a graceful stop has begun in this process, and the body reads it must cut short."""

    def __init__(self) -> None:
        self.draining = False
        self._reads: set[asyncio.Timeout] = set()

    def begin(self) -> None:
        if not self.draining:
            self.draining = True
            for deadline in self._reads:
                self._shorten(deadline)

    def watch(self, deadline: asyncio.Timeout) -> None:
        self._reads.add(deadline)
        if self.draining:
            self._shorten(deadline)

    def unwatch(self, deadline: asyncio.Timeout) -> None:
        self._reads.discard(deadline)

    @staticmethod
    def _shorten(deadline: asyncio.Timeout) -> None:
        when = asyncio.get_running_loop().time() + DRAIN_GRACE_S
        current = deadline.when()
        if current is None or current > when:
            deadline.reschedule(when)


DRAIN = Drain()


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
