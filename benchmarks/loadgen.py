"""A closed-loop HTTP/1.1 load generator: N clients, each one keep-alive connection and one student.

Each client posts one trial per request, waits for the answer, reads the
assignment from it and runs its next trial at that level (a rig's loop). Raw
asyncio streams (uvloop when installed) instead of an HTTP library, so that
one core generates several times the load a single uvicorn worker can serve:
the generator must never be the bottleneck it measures. It reports its own
CPU use so that can be checked.

Latency is from writing the request to reading the whole response.
"""

from __future__ import annotations

import asyncio
import json
import random
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from urllib.parse import urlsplit

JSON = "application/json"


@dataclass
class Result:
    clients: int
    requests: int
    errors: int
    seconds: float
    latencies_s: list[float] = field(repr=False)
    generator_cpu_s: float = 0.0
    probe_delta: float | None = None  # how much ``probe()`` grew over the measured seconds

    @property
    def throughput(self) -> float:
        return self.requests / self.seconds

    def percentile(self, q: float) -> float:
        xs = sorted(self.latencies_s)
        if not xs:
            return float("nan")
        i = min(len(xs) - 1, max(0, round(q / 100 * len(xs) + 0.5) - 1))
        return xs[i]

    def summary(self) -> dict:
        return {"clients": self.clients, "requests": self.requests, "errors": self.errors,
                "seconds": round(self.seconds, 3), "throughput_rps": round(self.throughput, 1),
                "p50_ms": round(self.percentile(50) * 1e3, 2), "p99_ms": round(self.percentile(99) * 1e3, 2),
                "generator_cpu_share": round(self.generator_cpu_s / self.seconds, 2)}


def _request(host: str, path: str, body: bytes, key: str | None, content_type: str) -> bytes:
    auth = f"Authorization: Bearer {key}\r\n" if key else ""
    return (f"POST {path} HTTP/1.1\r\nHost: {host}\r\nContent-Type: {content_type}\r\n{auth}"
            f"Content-Length: {len(body)}\r\n\r\n").encode() + body


async def _read_response(reader: asyncio.StreamReader) -> tuple[int, bytes]:
    head = await reader.readuntil(b"\r\n\r\n")
    status = int(head[9:12])
    length = 0
    for line in head.split(b"\r\n")[1:]:
        if line[:15].lower() == b"content-length:":
            length = int(line[15:])
    body = await reader.readexactly(length) if length else b""
    return status, body


async def _client(url: str, key: str | None, student: str, deadline_warm: float, deadline: float,
                  latencies: list[float], counts: list[int], seed: int, content_type: str) -> None:
    parts = urlsplit(url)
    reader, writer = await asyncio.open_connection(parts.hostname, parts.port)
    path = f"/v1/students/{student}/trials"
    rng = random.Random(seed)
    level, n = 1, 0
    try:
        while True:
            now = time.perf_counter()
            if now >= deadline:
                return
            n += 1
            outcome = "success" if rng.random() < max(0.2, 0.95 - 0.1 * (level - 1)) else "failure"
            body = json.dumps({"trials": [{"trial_id": f"{student}-{n}", "level": level, "outcome": outcome,
                                           "rig_id": "bench", "response_time_s": 0.4}]}).encode()
            t0 = time.perf_counter()
            writer.write(_request(parts.netloc, path, body, key, content_type))
            status, payload = await _read_response(reader)
            t1 = time.perf_counter()
            if t0 >= deadline_warm:
                latencies.append(t1 - t0)
                counts[0 if status == 200 else 1] += 1
            if status == 200:
                level = json.loads(payload).get("assignment", {}).get("level", level)
    finally:
        writer.close()


async def run(url: str, key: str | None, students: list[str], seconds: float, warmup_s: float = 1.0,
              content_type: str = JSON, probe: Callable[[], float] | None = None) -> Result:
    """Drive ``len(students)`` clients for ``warmup_s + seconds``; measure the last ``seconds``.

    ``probe`` (the server's CPU time, say) is read when the warm-up ends and when the last client is done.
    """
    latencies: list[float] = []
    counts = [0, 0]
    start = time.perf_counter()
    warm, end = start + warmup_s, start + warmup_s + seconds

    async def at_warm() -> tuple[float, float]:
        await asyncio.sleep(max(0.0, warm - time.perf_counter()))
        return time.process_time(), (probe() if probe else 0.0)
    warm_readings = asyncio.ensure_future(at_warm())
    await asyncio.gather(*[_client(url, key, s, warm, end, latencies, counts, i, content_type)
                           for i, s in enumerate(students)])
    cpu0, probe0 = await warm_readings
    cpu = time.process_time() - cpu0
    measured = time.perf_counter() - warm
    return Result(clients=len(students), requests=counts[0], errors=counts[1], seconds=measured,
                  latencies_s=latencies, generator_cpu_s=cpu,
                  probe_delta=probe() - probe0 if probe else None)


def run_sync(url: str, key: str | None, students: list[str], seconds: float, warmup_s: float = 1.0,
             content_type: str = JSON, probe: Callable[[], float] | None = None) -> Result:
    try:
        import uvloop
        return uvloop.run(run(url, key, students, seconds, warmup_s, content_type, probe))
    except ImportError:
        return asyncio.run(run(url, key, students, seconds, warmup_s, content_type, probe))
