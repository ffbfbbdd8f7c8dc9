"""Pure ASGI middleware (no per-request task or copy beyond what each needs).

* ``BodyLimit``: a request body over the limit gets 413 before any endpoint
  runs. The body (at most the limit) is read whole and handed on in one piece.
* ``Metrics``: counts and times every request by method, route template and
  status (``server.metrics``).
"""

from __future__ import annotations

import json
import time

from .. import metrics
from .problems import MEDIA_TYPE

_BODY_METHODS = {b"POST", b"PUT", b"PATCH"}
_METHODS = {"GET", "HEAD", "POST", "PUT", "PATCH", "DELETE", "OPTIONS"}


class BodyLimit:
    def __init__(self, app, max_bytes: int):
        self.app = app
        self.max_bytes = max_bytes

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http" or scope["method"].encode() not in _BODY_METHODS:
            return await self.app(scope, receive, send)
        for name, value in scope["headers"]:
            if name == b"content-length":
                try:
                    declared = int(value)
                except ValueError:
                    return await _too_large(scope, send, "Content-Length is not a number", 400, "bad-request")
                if declared > self.max_bytes:
                    return await _too_large(scope, send, self._detail(declared))
        chunks, size = [], 0
        while True:
            message = await receive()
            if message["type"] == "http.disconnect":
                return
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > self.max_bytes:
                return await _too_large(scope, send, self._detail(size))
            chunks.append(chunk)
            if not message.get("more_body", False):
                break
        return await self.app(scope, replay_body(b"".join(chunks), receive), send)

    def _detail(self, size: int) -> str:
        return (f"the request body ({size} bytes or more) exceeds the limit of {self.max_bytes} bytes: "
                "send fewer trials per request")


def replay_body(body: bytes, receive):
    """An ASGI ``receive`` that gives ``body`` (read already) in one message, then whatever ``receive`` gives."""
    sent = False

    async def replay():
        nonlocal sent
        if sent:
            return await receive()
        sent = True
        return {"type": "http.request", "body": body, "more_body": False}
    return replay


async def _too_large(scope, send, detail: str, status: int = 413, code: str = "body-too-large") -> None:
    body = json.dumps({"type": f"/problems/{code}", "title": "Content Too Large" if status == 413 else "Bad Request",
                       "status": status, "detail": detail, "code": code, "instance": scope.get("path")}).encode()
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", MEDIA_TYPE.encode()), (b"content-length", str(len(body)).encode()),
                            (b"connection", b"close")]})
    await send({"type": "http.response.body", "body": body})


# prometheus_client's labels() costs more than the observation; keep the children per label set.
_CHILDREN: dict[tuple[str, str, str], tuple] = {}


def observe_request(method: str, route: str, status: int, seconds: float) -> None:
    """Count and time one answered request (``route``: its template, or "unmatched")."""
    key = (method if method in _METHODS else "OTHER", route, str(status))  # bounded label values
    children = _CHILDREN.get(key)
    if children is None:
        children = (metrics.HTTP_REQUESTS.labels(*key), metrics.HTTP_LATENCY.labels(*key[:2]))
        _CHILDREN[key] = children
    children[0].inc()
    children[1].observe(seconds)


class Metrics:
    def __init__(self, app):
        self.app = app

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        start = time.perf_counter()
        status = 500

        async def send_and_note(message):
            nonlocal status
            if message["type"] == "http.response.start":
                status = message["status"]
            await send(message)

        try:
            await self.app(scope, receive, send_and_note)
        finally:
            route = scope.get("route")
            observe_request(scope["method"], getattr(route, "path", None) or "unmatched", status,
                            time.perf_counter() - start)
