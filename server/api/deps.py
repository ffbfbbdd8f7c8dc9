"""Dependencies as ``Annotated`` aliases: who is calling (with the store and the service) and what its key's
scope must allow (``CallerDep`` reads, ``WriterDep`` writes, ``AdminDep`` administers), path and paging.

One dependency per request, deliberately: FastAPI's per-dependency overhead is
larger than what the dependencies themselves do, so the caller's principal,
the store and the service come together (``CallerDep``). The key was checked
already, by ``auth.Authentication`` in the middleware stack; the bearer
security scheme is declared in the OpenAPI document by ``openapi.py``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Annotated

from fastapi import Depends, Path, Query, Request
from fastapi.exceptions import RequestValidationError

from ..service import TeachingService
from ..store import MAX_PAGE, Principal, Store
from .auth import principal_of
from .problems import ProblemError
from .schemas.common import ID_DESCRIPTION, ID_PATTERN

BEARER_SCHEME = "bearer"


@dataclass(frozen=True)
class Caller:
    """The authenticated caller, the store it reads and the service it acts through."""

    principal: Principal
    store: Store
    service: TeachingService

    @property
    def tenant_id(self) -> int:
        return self.principal.tenant_id


_QUERY_NAMES: dict[int, frozenset[str]] = {}


def reject_unknown_query(request: Request) -> None:
    """A query parameter the route does not take is a 422, not silently ignored (``?limt=5`` is a mistake)."""
    if not request.scope.get("query_string"):
        return
    route = request.scope.get("route")
    names = _QUERY_NAMES.get(id(route))
    if names is None:
        dependant = getattr(route, "dependant", None)
        names = frozenset(p.alias for p in getattr(dependant, "query_params", ()))
        _QUERY_NAMES[id(route)] = names
    unknown = sorted(set(request.query_params) - names)
    if unknown:
        raise ProblemError(422, "invalid-input", f"unknown query parameter(s) {', '.join(map(repr, unknown))}; "
                           f"this endpoint takes {', '.join(sorted(names)) or 'none'}")


def caller_of(request: Request, scope: str = "read") -> Caller:
    """The caller of a request that passed ``Authentication``, with the store and the service; 403 when its key's
    scope does not allow ``scope`` (``store.SCOPES``)."""
    state = request.app.state
    principal = principal_of(request.scope)
    if not principal.allows(scope):
        raise ProblemError(403, "insufficient-scope", f"this key's scope is {principal.scope!r} and this needs "
                           f"{scope!r}: use a key made with `teachd keys create --scope {scope}`")
    return Caller(principal, state.store, state.service)


def _caller_with(scope: str):
    async def get_caller(request: Request) -> Caller:
        reject_unknown_query(request)
        return caller_of(request, scope)
    get_caller.scope = scope  # type: ignore[attr-defined]  # read by tests/api/test_scopes.py
    return get_caller


_STUDENT_ID = re.compile(ID_PATTERN)


def check_student_id(student_id: str) -> str:
    """What ``StudentId`` checks, for a route that reads its path itself: a 422 naming the pattern."""
    if _STUDENT_ID.fullmatch(student_id) is None:
        raise RequestValidationError([{"loc": ("path", "student_id"), "type": "string_pattern_mismatch",
                                       "msg": f"String should match pattern '{ID_PATTERN}'", "input": student_id}])
    return student_id


#: The caller of a route that reads (any key), writes (``write`` or ``admin``) or administers (``admin``).
CallerDep = Annotated[Caller, Depends(_caller_with("read"))]
WriterDep = Annotated[Caller, Depends(_caller_with("write"))]
AdminDep = Annotated[Caller, Depends(_caller_with("admin"))]
StudentId = Annotated[str, Path(pattern=ID_PATTERN, description=f"the client's id of the student: {ID_DESCRIPTION}")]
Limit = Annotated[int, Query(ge=1, le=MAX_PAGE, description=f"items per page, 1 to {MAX_PAGE}")]
