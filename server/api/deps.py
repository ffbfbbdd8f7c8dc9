"""Dependencies as ``Annotated`` aliases: who is calling (and the store), path and paging parameters.

One dependency per request, deliberately: FastAPI's per-dependency overhead is
larger than what the dependencies themselves do, so the caller's key and the
store come together (``CallerDep``). The bearer security scheme is declared in
the OpenAPI document by ``openapi.py``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

from fastapi import Depends, Path, Query, Request

from ..store import MAX_PAGE, Principal, Store
from .auth import Authenticator, bearer_key
from .problems import ProblemError
from .schemas.common import ID_DESCRIPTION, ID_PATTERN

BEARER_SCHEME = "bearer"


@dataclass(frozen=True)
class Caller:
    """The authenticated caller and the store it acts on."""

    principal: Principal
    store: Store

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


async def get_caller(request: Request) -> Caller:
    reject_unknown_query(request)
    auth: Authenticator = request.app.state.auth
    store: Store = request.app.state.store
    if auth.dev:
        return Caller(auth.dev_principal, store)
    challenge = {"WWW-Authenticate": "Bearer"}
    key = bearer_key(request.headers.get("authorization"))
    if key is None:
        raise ProblemError(401, "missing-key", "send `Authorization: Bearer <key>`; create a key with "
                           "`teachd keys create --tenant NAME`", challenge)
    principal = await auth.principal(key)
    if principal is None:
        raise ProblemError(401, "invalid-key", "the key is unknown or revoked; `teachd keys list` shows the "
                           "keys, `teachd keys create` makes one", challenge)
    return Caller(principal, store)


CallerDep = Annotated[Caller, Depends(get_caller)]
StudentId = Annotated[str, Path(pattern=ID_PATTERN, description=f"the client's id of the student: {ID_DESCRIPTION}")]
Limit = Annotated[int, Query(ge=1, le=MAX_PAGE, description=f"items per page, 1 to {MAX_PAGE}")]
