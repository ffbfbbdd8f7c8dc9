"""The hot path: ``POST /v1/students/{student_id}/trials`` served straight from ASGI.

A rig or a trainer posts a trial per request, so this one route carries
nearly all the load, and FastAPI's machinery per request (its middleware
layers, route matching, dependency solving, body parsing and response
validation) costs as much CPU as the store and the teacher together. The
route is already written so that FastAPI adds nothing to its answer, so
``HotTrials`` serves the common, well-formed request itself:

* the path matches the route and the student id its pattern, with no query
  string;
* ``Content-Type: application/json`` and a ``Content-Length`` within the body
  limit;
* the caller is known: ``--dev``, or a valid key (``Authenticator.principal``:
  from its cache, or one query shared by every request holding that key);
* the body parses as JSON and validates as ``TrialBatch``: the same
  ``json.loads`` and the same model as FastAPI's handling of the route.

Anything else (a missing or unknown key, a malformed body, another route) goes to the
FastAPI app unchanged, with the body it has read replayed, so every refusal
is FastAPI's own, identical to what the route gave before. A store refusal
(404, 409, 422, 503) is answered with the same problem document as
``problems``' handler. The answer is the route's answer byte for byte, and
the request is counted in the same metrics; ``tests/api/test_hot.py`` checks
both against the FastAPI route.
"""

from __future__ import annotations

import json
import logging
import re
import time

from pydantic import ValidationError
from starlette.types import ASGIApp, Receive, Scope, Send

from ..store import StoreError
from . import problems
from .auth import bearer_key
from .middleware import observe_request, replay_body
from .routers.trials import post_batch
from .schemas.common import ID_PATTERN
from .schemas.trials import TrialBatch

log = logging.getLogger(__name__)

ROUTE = "/v1/students/{student_id}/trials"
_PATH = re.compile(r"/v1/students/([^/]+)/trials")
_STUDENT_ID = re.compile(ID_PATTERN)
_JSON = b"application/json"
_HEADERS = [(b"content-type", _JSON)]


class HotTrials:
    """ASGI: serves a well-formed, authenticated trial post; hands everything else to ``app``."""

    def __init__(self, app: ASGIApp, fastapi_app, max_body_bytes: int):
        self.app = app
        self.fastapi_app = fastapi_app  # its state holds the store and the authenticator once started
        self.max_body_bytes = max_body_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["method"] != "POST" or scope["query_string"]:
            return await self.app(scope, receive, send)
        match = _PATH.fullmatch(scope["path"])
        if match is None:
            return await self.app(scope, receive, send)
        start = time.perf_counter()
        length = authorization = None
        content_type = b""
        for name, value in scope["headers"]:
            if name == b"content-length":
                length = value
            elif name == b"content-type" and not content_type:  # the first, as Starlette's headers.get
                content_type = value
            elif name == b"authorization" and authorization is None:
                authorization = value
        student_id = match.group(1)
        state = self.fastapi_app.state
        auth = getattr(state, "auth", None)
        if (auth is None or length is None or not length.isdigit() or int(length) > self.max_body_bytes
                or content_type.partition(b";")[0].strip().lower() != _JSON
                or _STUDENT_ID.fullmatch(student_id) is None):
            return await self.app(scope, receive, send)
        if auth.dev:
            principal = auth.dev_principal
        else:
            key = bearer_key(authorization.decode("latin-1")) if authorization else None
            if key is None:
                return await self.app(scope, receive, send)
            try:
                principal = await auth.principal(key)
            except StoreError:  # the database is down: FastAPI's route answers (503) as it does for any route
                principal = None
            if principal is None:
                return await self.app(scope, receive, send)
        body, disconnected = await _read_body(receive)
        if disconnected:
            return
        try:
            batch = TrialBatch.model_validate(json.loads(body))
        except (ValueError, ValidationError, RecursionError):  # FastAPI's answer names the problem
            return await self.app(scope, replay_body(body, receive), send)
        status = 200
        try:
            answer = (await post_batch(state.store, principal.tenant_id, student_id, batch)).model_dump_json().encode()
            await send({"type": "http.response.start", "status": 200,
                        "headers": [(b"content-length", str(len(answer)).encode()), *_HEADERS]})
            await send({"type": "http.response.body", "body": answer})
        except StoreError as exc:
            response = problems.store_problem(exc, scope["path"])
            status = response.status_code
            await response(scope, receive, send)
        except Exception:
            log.exception("unhandled error", extra={"path": scope["path"], "method": "POST"})
            status = 500
            await problems.unexpected(scope["path"])(scope, receive, send)
        finally:
            observe_request("POST", ROUTE, status, time.perf_counter() - start)


async def _read_body(receive: Receive) -> tuple[bytes, bool]:
    chunks = []
    while True:
        message = await receive()
        if message["type"] == "http.disconnect":
            return b"", True
        chunks.append(message.get("body", b""))
        if not message.get("more_body", False):
            return b"".join(chunks), False

