"""Pure ASGI middleware (no per-request task or copy beyond what each needs).

* ``BodyLimit``: a request body over the limit gets 413 before any endpoint
  runs. The body (at most the limit) is read whole, within ``timeout_s``
  (slower: 408), and handed on in one piece. A body is JSON on every ``/v1``
  route: one sent as anything else (curl ``-d``'s form encoding, MATLAB
  ``webwrite``'s, no Content-Type at all) gets 415 saying which header to send,
  one in another charset than UTF-8 415 too, one with a key twice in an object
  422 naming it (``bodies``); checked here, where the body is read, so no route
  can miss it. The
  dashboard's forms (``/login``, ``/logout``, ``/students/.../override``) are
  urlencoded, as a browser sends them, and check their own CSRF token.
* ``Stopping``: a request still running when a graceful stop gives up on it
  (uvicorn cancels it after ``shutdown_timeout_s``) answers 503 with
  Retry-After instead of uvicorn's bare 500.
* ``HeadAsGet``: HEAD on any GET route, answered as the GET without its body.
* ``Metrics``: counts and times every request by method, route template and
  status (``server.metrics``).

A graceful stop shortens the body deadline: every body still arriving when
it begins gets ``connections.DRAIN_GRACE_S`` more, then 503 (the stop would
otherwise wait on a slow client for its whole timeout, then cancel the request).
"""

from __future__ import annotations

import asyncio
import json
import time

from .. import metrics
from .bodies import duplicate_key, foreign_charset
from .connections import DRAIN
from .problems import MEDIA_TYPE, problem

_BODY_METHODS = {b"POST", b"PUT", b"PATCH"}
_METHODS = {"GET", "HEAD", "POST", "PUT", "PATCH", "DELETE", "OPTIONS"}


RETRY_AFTER_STOP = {"Retry-After": "1", "Connection": "close"}


class BodyLimit:
    def __init__(self, app, max_bytes: int, timeout_s: float = 10.0):
        self.app = app
        self.max_bytes = max_bytes
        self.timeout_s = timeout_s

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http" or scope["method"].encode() not in _BODY_METHODS:
            return await self.app(scope, receive, send)
        media = None
        for name, value in scope["headers"]:
            if name == b"content-type":
                media = value
            elif name == b"content-length":
                try:
                    declared = int(value)
                except ValueError:
                    return await _too_large(scope, send, "Content-Length is not a number", 400, "bad-request")
                if declared > self.max_bytes:
                    return await _too_large(scope, send, self._detail(declared))
        # One deadline for the whole body (a client trickling it a byte at a time holds nothing for long); a
        # graceful stop shortens it. Past it, the sweep of ``DRAIN`` cancels this task, which lands here.
        task = asyncio.current_task()
        assert task is not None
        DRAIN.watch(task, self.timeout_s)
        try:
            body = await self._read(receive)
        except asyncio.CancelledError:
            if not DRAIN.unwatch(task):
                raise  # not ours: the server's
            task.uncancel()
            if DRAIN.draining:
                return await problem(503, "shutting-down", "the server is stopping and the request body had not "
                                     "arrived: nothing of it was written; send it again", scope.get("path"),
                                     headers=RETRY_AFTER_STOP)(scope, receive, send)
            return await problem(408, "request-timeout", f"the request body did not arrive within {self.timeout_s:g} "
                                 "s; nothing of it was written", scope.get("path"),
                                 headers={"Connection": "close"})(scope, receive, send)
        DRAIN.unwatch(task)
        if body is None:
            return None  # the client went away
        if isinstance(body, int):
            return await _too_large(scope, send, self._detail(body))
        if body and scope.get("path", "").startswith("/v1/"):
            refusal = _refusal(media, body, scope.get("path"))
            if refusal is not None:
                return await refusal(scope, receive, send)
        return await self.app(scope, replay_body(body, receive), send)

    async def _read(self, receive) -> bytes | int | None:
        """The whole body; None if the client went away; past the limit, the size read so far."""
        chunks, size = [], 0
        while True:
            message = await receive()
            if message["type"] == "http.disconnect":
                return None
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > self.max_bytes:
                return size
            chunks.append(chunk)
            if not message.get("more_body", False):
                return b"".join(chunks)

    def _detail(self, size: int) -> str:
        return (f"the request body ({size} bytes or more) exceeds the limit of {self.max_bytes} bytes: "
                "send fewer trials per request")


def _is_json(media: bytes | None) -> bool:
    """``application/json`` or ``application/<anything>+json``, with any parameters (charset)."""
    if media is None:
        return False
    kind = media.split(b";", 1)[0].strip().lower()
    return kind == b"application/json" or (kind.startswith(b"application/") and kind.endswith(b"+json"))


def _refusal(media: bytes | None, body: bytes, path: str | None):
    """The answer to a ``/v1`` body that is not UTF-8 JSON with each key once per object (``bodies``); None
    for one that may go on to its route."""
    if media is None or not _is_json(media):
        return problem(415, "unsupported-media-type", _not_json(media), path)
    charset = foreign_charset(media)
    if charset is not None:
        return problem(415, "unsupported-media-type", f"the body must be JSON in UTF-8; this one came with "
                       f"charset={charset}: encode it as UTF-8 and send Content-Type: application/json (or "
                       "application/json; charset=utf-8); nothing was written", path)
    duplicate = duplicate_key(body)
    if duplicate is not None:
        where, key = duplicate
        loc = ["body", *where]
        return problem(422, "invalid-input", f"{'.'.join(loc)}: duplicate key {key!r}: a key may appear once in "
                       "an object (which of two would count is not for a parser to guess); nothing was written",
                       path, errors=[{"loc": loc, "msg": f"duplicate key {key!r}", "type": "duplicate_key"}])
    return None


def _not_json(media: bytes | None) -> str:
    got = "no Content-Type" if media is None else f"Content-Type: {media.decode('latin-1')[:80]}"
    hint = (" (what curl -d and MATLAB webwrite send by default)"
            if media is not None and b"x-www-form-urlencoded" in media.lower() else "")
    return (f"the body must be JSON sent with Content-Type: application/json; this one came with {got}{hint}. "
            "curl: add -H 'Content-Type: application/json'; MATLAB: webwrite(url, jsonencode(s), "
            "weboptions('MediaType', 'application/json')); nothing was written")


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


class Stopping:
    """A request that a graceful stop cancels (still running at uvicorn's ``timeout_graceful_shutdown``) answers
    503 with Retry-After before its connection closes, not the 500 uvicorn sends for any exception.

    Its outcome is unknown (a trial post may have stored its trials before the cancel), which a retry resolves:
    trials are idempotent by id, and a block end by its ``block_end_id``.
    """

    def __init__(self, app):
        self.app = app

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        started = False

        async def send_and_note(message):
            nonlocal started
            if message["type"] == "http.response.start":
                started = True
            await send(message)

        try:
            await self.app(scope, receive, send_and_note)
        except asyncio.CancelledError:
            if started:
                raise  # a streamed answer cut short: only closing the connection can say so
            # The request's own task, cancelled by the server to end it: answering is all that is left to do.
            await problem(503, "shutting-down", "the server stopped before this request finished, which may or may "
                          "not have been applied: send it again (trials with the same ids: a stored trial is "
                          "acknowledged, not applied twice)", scope.get("path"),
                          headers=RETRY_AFTER_STOP)(scope, receive, send)


class HeadAsGet:
    """HEAD on a GET route: the GET's status and headers, no body (RFC 9110 9.3.2). FastAPI declares GET only."""

    def __init__(self, app):
        self.app = app

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http" or scope["method"] != "HEAD":
            return await self.app(scope, receive, send)
        inner = {**scope, "method": "GET"}  # a copy: the server still sees HEAD and sends no body either

        async def headers_only(message):
            if message["type"] == "http.response.body":
                message = {**message, "body": b""}
            await send(message)
        try:
            await self.app(inner, receive, headers_only)
        finally:
            if "route" in inner:
                scope["route"] = inner["route"]  # for the metrics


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
