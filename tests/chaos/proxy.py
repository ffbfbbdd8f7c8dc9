"""A TCP proxy on 127.0.0.1 that injects network faults between teachd and its database (asyncio, own thread).

``FaultProxy(upstream_port)`` forwards every connection to the upstream. Faults, switched at any time:

* ``refuse()``: the database is gone. The listening socket is closed (new connections are refused) and every
  open connection is reset.
* ``hold()``: a partition. Connections are still accepted (the kernel answers the handshake), but no byte
  crosses in either direction: what was sent is held, as a network that drops packets holds them for the
  sender's retransmissions. ``restore()`` delivers what was held, as TCP would once the path heals.
* ``cut_reply_to(marker)``: the next client message that contains ``marker`` is forwarded; the server's answer
  to it is dropped and the connection reset: the client never learns whether its statement (its COMMIT) ran.
* ``restore()``: back to forwarding.

Loopback only, and the proxy stops with ``close()`` (or the ``with`` block).
"""

from __future__ import annotations

import asyncio
import contextlib
import threading
from collections.abc import Coroutine
from typing import Any


class FaultProxy:
    def __init__(self, upstream_port: int, upstream_host: str = "127.0.0.1"):
        self.upstream = (upstream_host, upstream_port)
        self.port = 0
        self.accepted = 0
        self.cuts = 0
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, name="fault-proxy", daemon=True)
        self._server: asyncio.Server | None = None
        self._flowing: asyncio.Event | None = None
        self._links: set[_Link] = set()
        self._marker: bytes | None = None

    # -- control, from the test's thread ---------------------------------------------------------------------
    def __enter__(self) -> FaultProxy:
        self._thread.start()
        self._call(self._start())
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def close(self) -> None:
        if self._thread.is_alive():
            self._call(self._stop())
            self._loop.call_soon_threadsafe(self._loop.stop)
            self._thread.join(5)

    def refuse(self) -> None:
        self._call(self._refuse())

    def hold(self) -> None:
        self._call(self._hold())

    def restore(self) -> None:
        self._call(self._restore())

    def cut_reply_to(self, marker: bytes) -> None:
        self._call(self._arm(marker))

    def _call(self, coro: Coroutine) -> Any:
        return asyncio.run_coroutine_threadsafe(coro, self._loop).result(10)

    # -- on the proxy's loop ----------------------------------------------------------------------------------
    async def _start(self) -> None:
        self._flowing = asyncio.Event()
        self._flowing.set()
        await self._listen()

    async def _listen(self) -> None:
        self._server = await asyncio.start_server(self._accept, "127.0.0.1", self.port, reuse_address=True)
        self.port = self._server.sockets[0].getsockname()[1]

    async def _refuse(self) -> None:
        if self._server is not None:
            self._server.close()
            self._server = None
        for link in list(self._links):
            link.reset()

    async def _hold(self) -> None:
        assert self._flowing is not None
        self._flowing.clear()

    async def _restore(self) -> None:
        assert self._flowing is not None
        if self._server is None:
            await self._listen()
        self._flowing.set()

    async def _arm(self, marker: bytes) -> None:
        self._marker = marker

    async def _stop(self) -> None:
        await self._refuse()
        assert self._flowing is not None
        self._flowing.set()  # held pumps wake, find their link closed, and end
        handlers = [t for t in asyncio.all_tasks() if t is not asyncio.current_task()]
        if handlers:
            await asyncio.wait(handlers, timeout=5)

    async def _accept(self, client_r: asyncio.StreamReader, client_w: asyncio.StreamWriter) -> None:
        self.accepted += 1
        try:
            server_r, server_w = await asyncio.open_connection(*self.upstream)
        except OSError:
            client_w.transport.abort()
            return
        link = _Link(client_w, server_w)
        self._links.add(link)
        try:
            await asyncio.gather(self._pump(link, client_r, server_w, upstream=True),
                                 self._pump(link, server_r, client_w, upstream=False))
        finally:
            self._links.discard(link)
            link.reset()

    async def _pump(self, link: _Link, reader: asyncio.StreamReader, writer: asyncio.StreamWriter,
                    upstream: bool) -> None:
        assert self._flowing is not None
        with contextlib.suppress(OSError, ConnectionError):
            while not link.closed:
                data = await reader.read(65536)
                if not data:
                    break
                await self._flowing.wait()  # a partition holds what was sent until it heals
                if link.closed:
                    break
                if upstream and self._marker is not None and self._marker in data:
                    self._marker = None
                    link.cut_next_reply = True
                elif not upstream and link.cut_next_reply:
                    self.cuts += 1
                    link.reset()
                    break
                writer.write(data)
                await writer.drain()
        link.reset()  # one side ended: end the other (PostgreSQL's protocol has no use for a half-open link)


class _Link:
    """One proxied connection: the client's and the server's ends."""

    def __init__(self, client: asyncio.StreamWriter, server: asyncio.StreamWriter):
        self.client, self.server = client, server
        self.closed = False
        self.cut_next_reply = False

    def reset(self) -> None:
        if not self.closed:
            self.closed = True
            self.client.transport.abort()
            self.server.transport.abort()
