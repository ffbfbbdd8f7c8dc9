"""Errors as RFC 9457 problem details: every refusal names the problem and what to do.

The store's refusals map to one status each; request validation gives 422
with every error listed; anything unexpected is logged with its traceback and
answered 500 (a bug: nothing expected reaches it, and the transaction rolled
back, so nothing was half written).
"""

from __future__ import annotations

import logging
from http import HTTPStatus
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from ..store import Conflict, InvalidInput, NotFound, SchemaMismatch, StoreError, Unavailable

log = logging.getLogger(__name__)
MEDIA_TYPE = "application/problem+json"

_STORE_STATUS: list[tuple[type[StoreError], int]] = [
    (NotFound, 404), (Conflict, 409), (InvalidInput, 422), (Unavailable, 503), (SchemaMismatch, 503)]
_HTTP_CODES = {400: "bad-request", 401: "unauthorized", 403: "forbidden", 404: "not-found",
               405: "method-not-allowed", 406: "not-acceptable", 409: "conflict", 413: "body-too-large",
               415: "unsupported-media-type", 422: "invalid-input", 503: "unavailable"}


class ProblemError(Exception):
    """Raise from an endpoint or dependency to answer with a problem."""

    def __init__(self, status: int, code: str, detail: str, headers: dict[str, str] | None = None):
        super().__init__(detail)
        self.status, self.code, self.detail, self.headers = status, code, detail, headers


def problem(status: int, code: str, detail: str, instance: str | None = None,
            errors: list[dict[str, Any]] | None = None, headers: dict[str, str] | None = None) -> JSONResponse:
    body: dict[str, Any] = {"type": f"/problems/{code}", "title": _title(status), "status": status,
                            "detail": detail, "code": code, "instance": instance}
    if errors is not None:
        body["errors"] = errors
    return JSONResponse(body, status_code=status, media_type=MEDIA_TYPE, headers=headers)


def store_problem(exc: StoreError, instance: str) -> JSONResponse:
    """The answer to a store refusal: one status per kind (503s say when to retry)."""
    status = next((s for cls, s in _STORE_STATUS if isinstance(exc, cls)), 500)
    headers = {"Retry-After": "1"} if status == 503 else None
    return problem(status, exc.code, exc.message, instance, headers=headers)


def unexpected(instance: str) -> JSONResponse:
    """The answer to a bug (the caller logs it with its traceback)."""
    return problem(500, "internal-error", "an unexpected error; nothing was written. It is logged on the server: "
                   "please report it", instance)


def _title(status: int) -> str:
    try:
        return HTTPStatus(status).phrase
    except ValueError:
        return "Error"


def _allowed_methods(request: Request) -> list[str]:
    from starlette.routing import Match

    def leaves(routes):
        """Every route with methods, inside the routers the app includes too."""
        for route in routes:
            if getattr(route, "methods", None):
                yield route
            inner = getattr(route, "original_router", None)  # FastAPI keeps an included router whole
            if inner is not None:
                yield from leaves(inner.routes)

    methods: set[str] = set()
    for route in leaves(request.app.router.routes):
        match, _ = route.matches({**request.scope, "method": "GET"})
        if match != Match.NONE:
            methods |= set(route.methods)
    methods.discard("HEAD")  # served for every GET, but not part of the documented contract
    return sorted(methods)


def install(app: FastAPI) -> None:
    """Register the handlers that turn every error into a problem response."""

    @app.exception_handler(StoreError)
    async def _store(request: Request, exc: StoreError):
        return store_problem(exc, request.url.path)

    @app.exception_handler(ProblemError)
    async def _problem(request: Request, exc: ProblemError):
        return problem(exc.status, exc.code, exc.detail, request.url.path, headers=exc.headers)

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError):
        errors = [{"loc": [str(x) for x in e.get("loc", ())], "msg": str(e.get("msg", "")),
                   "type": str(e.get("type", ""))} for e in exc.errors()]
        first = errors[0] if errors else {"loc": [], "msg": "invalid request"}
        where = ".".join(first["loc"]) or "request"
        more = f" (and {len(errors) - 1} more: see errors)" if len(errors) > 1 else ""
        return problem(422, "invalid-input", f"{where}: {first['msg']}{more}", request.url.path, errors=errors)

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException):
        code = _HTTP_CODES.get(exc.status_code, "error")
        detail = exc.detail if isinstance(exc.detail, str) else _title(exc.status_code)
        headers = exc.headers
        if exc.status_code == 404 and detail == "Not Found":
            detail = f"no resource at {request.url.path}; see /docs for the API"
        if exc.status_code == 405:
            # Starlette names the methods of the first route on the path only; a path has a route per method.
            allowed = _allowed_methods(request)
            headers = {**(headers or {}), "Allow": ", ".join(allowed)}
            detail = f"{request.method} is not allowed on {request.url.path}; allowed: {', '.join(allowed)}"
        return problem(exc.status_code, code, detail, request.url.path, headers=dict(headers) if headers else None)

    @app.exception_handler(Exception)
    async def _unexpected(request: Request, exc: Exception):
        log.exception("unhandled error", extra={"path": request.url.path, "method": request.method})
        return unexpected(request.url.path)
