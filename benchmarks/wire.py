"""A minimal keep-alive HTTP/1.1 client on raw asyncio streams, for benchmarks that need more than POSTs.

Like ``benchmarks.loadgen`` (whose response reader it uses), it costs the
generator far less CPU than an HTTP library, which matters on a small machine
where the generator shares the cores with the server. One ``Conn`` is one
connection, one request in flight. A connection the server closed (an idle
keep-alive timeout) is reopened and the request sent again, so only send
requests that are safe to repeat (trial posts with fixed trial ids are).
"""

from __future__ import annotations

import asyncio
import json
import sys
import time
from collections.abc import Coroutine
from typing import Any
from urllib.parse import urlsplit

from .loadgen import JSON, _read_response


def percentile(xs: list[float], q: float) -> float:
    """The nearest-rank percentile, as ``loadgen.Result.percentile``."""
    xs = sorted(xs)
    if not xs:
        return float("nan")
    return xs[min(len(xs) - 1, max(0, round(q / 100 * len(xs) + 0.5) - 1))]


def latency_summary(latencies_s: list[float]) -> dict:
    return {"n": len(latencies_s), "p50_ms": round(percentile(latencies_s, 50) * 1e3, 2),
            "p99_ms": round(percentile(latencies_s, 99) * 1e3, 2)}


class Conn:
    def __init__(self, url: str, key: str | None):
        parts = urlsplit(url)
        self.host, self.port, self.netloc = parts.hostname, parts.port, parts.netloc
        self.auth = f"Authorization: Bearer {key}\r\n" if key else ""
        self.reader: asyncio.StreamReader | None = None
        self.writer: asyncio.StreamWriter | None = None

    async def _open(self) -> None:
        self.reader, self.writer = await asyncio.open_connection(self.host, self.port)

    async def request(self, method: str, path: str, body: Any = None, timeout_s: float = 120
                      ) -> tuple[int, bytes]:
        """Send one request (``body``: bytes, or anything json.dumps takes); (status, response body)."""
        if body is not None and not isinstance(body, bytes):
            body = json.dumps(body).encode()
        head = f"{method} {path} HTTP/1.1\r\nHost: {self.netloc}\r\n{self.auth}"
        if body is not None:
            head += f"Content-Type: {JSON}\r\nContent-Length: {len(body)}\r\n"
        data = (head + "\r\n").encode() + (body or b"")
        for attempt in range(3):
            if self.writer is None:
                await self._open()
            try:
                self.writer.write(data)
                return await asyncio.wait_for(_read_response(self.reader), timeout_s)
            except (TimeoutError, ConnectionError, asyncio.IncompleteReadError):
                self.close()
                if attempt == 2:
                    raise
                await asyncio.sleep(0.05)
        raise AssertionError("unreachable")

    async def json(self, method: str, path: str, body: Any = None, ok: tuple[int, ...] = (200, 201)) -> Any:
        status, payload = await self.request(method, path, body)
        if status not in ok:
            raise RuntimeError(f"{method} {path}: {status} {payload[:300]!r}")
        return json.loads(payload) if payload else None

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
        self.reader = self.writer = None


async def put_students(url: str, key: str | None, bodies: dict[str, dict], connections: int = 16,
                       progress: str | None = None) -> float:
    """PUT every student of ``bodies`` (id -> body) over ``connections`` concurrent connections; seconds."""
    ids = iter(bodies)
    done = [0]
    t0 = time.perf_counter()

    async def worker() -> None:
        conn = Conn(url, key)
        try:
            for sid in ids:
                await conn.json("PUT", f"/v1/students/{sid}", bodies[sid])
                done[0] += 1
                if progress and done[0] % 10_000 == 0:
                    print(f"  {progress}: {done[0]} students, {time.perf_counter() - t0:.0f} s",
                          file=sys.stderr, flush=True)
        finally:
            conn.close()
    await asyncio.gather(*[worker() for _ in range(connections)])
    return time.perf_counter() - t0


def run(coro: Coroutine) -> Any:
    """Run a coroutine on uvloop when installed (as ``loadgen.run_sync``)."""
    try:
        import uvloop
        return uvloop.run(coro)
    except ImportError:
        return asyncio.run(coro)
