"""Bearer keys: who a request acts for.

A verified key is trusted for ``key_cache_s`` seconds (default 5) before it is
checked against the database again, so a trial post costs no key query; a revoked
key therefore stops working within that time on every worker. The cache is
keyed by a hash of the key, bounded, and holds successes only (a stream of
bad keys cannot grow it). Concurrent lookups of one key share one query.

In ``--dev`` mode every request acts for the dev tenant and no key is read.

``Authentication`` is the one place a key is read: a pure ASGI layer of the
app's middleware stack, in front of every ``/v1`` route, that refuses a
request without a valid key (401) before any route runs and hands the
principal on in the request's scope (``principal_of``).
"""

from __future__ import annotations

import asyncio
import hashlib
import time
from collections import OrderedDict
from threading import Lock

from starlette.concurrency import run_in_threadpool
from starlette.types import ASGIApp, Receive, Scope, Send

from ..store import Principal, Store, StoreError
from .problems import problem, store_problem

_CACHE_SIZE = 10_000
_SCOPE_KEY = "teachd.principal"
_CHALLENGE = {"WWW-Authenticate": "Bearer"}


class Authenticator:
    def __init__(self, store: Store, ttl_s: float, dev_principal: Principal | None = None):
        self.store = store
        self.ttl_s = ttl_s
        self.dev_principal = dev_principal
        self._cache: OrderedDict[bytes, tuple[Principal, float]] = OrderedDict()
        self._lock = Lock()
        self._lookups: dict[tuple[int, bytes], asyncio.Future] = {}  # (event loop, key digest) -> query

    @property
    def dev(self) -> bool:
        return self.dev_principal is not None

    def cached(self, key: str) -> Principal | None:
        """The principal of a key verified less than ``ttl_s`` ago; None when the cache cannot say."""
        with self._lock:
            hit = self._cache.get(_digest(key))
        return hit[0] if hit is not None and hit[1] > time.monotonic() else None

    async def principal(self, key: str) -> Principal | None:
        """The key's principal, from the cache or else the database; None for an unknown or revoked key.

        Concurrent lookups of one key share one query: when a key's cache entry expires under load, every
        request that holds it would otherwise query the database at once.
        """
        found = self.cached(key)
        if found is not None:
            return found
        digest = _digest(key)
        now = time.monotonic()
        slot = (id(asyncio.get_running_loop()), digest)
        lookup = self._lookups.get(slot)
        if lookup is None:
            lookup = self._lookups[slot] = asyncio.ensure_future(run_in_threadpool(self.store.authenticate, key))
            lookup.add_done_callback(lambda _: self._lookups.pop(slot, None))
        found = await asyncio.shield(lookup)  # one waiter cancelled does not cancel the others' lookup
        if found is not None and self.ttl_s > 0:
            with self._lock:
                self._cache[digest] = (found, now + self.ttl_s)
                self._cache.move_to_end(digest)
                while len(self._cache) > _CACHE_SIZE:
                    self._cache.popitem(last=False)
        return found


def bearer_key(header: str | None) -> str | None:
    """The key of an ``Authorization: Bearer <key>`` header; None when there is no such header."""
    scheme, _, key = (header or "").partition(" ")
    key = key.strip()
    return key if scheme.lower() == "bearer" and key else None


def _digest(key: str) -> bytes:
    return hashlib.sha256(key.encode("utf-8", "surrogatepass")).digest()


def principal_of(scope: Scope) -> Principal:
    """The principal ``Authentication`` found for this request."""
    return scope[_SCOPE_KEY]


class Authentication:
    """ASGI: every ``/v1`` request acts for the principal of its key (or ``--dev``'s); others get 401.

    ``app_state`` is the application's state: it holds the ``Authenticator``
    once the lifespan has started.
    """

    def __init__(self, app: ASGIApp, app_state):
        self.app = app
        self.app_state = app_state

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or not scope["path"].startswith("/v1/"):
            return await self.app(scope, receive, send)
        auth: Authenticator = self.app_state.auth
        if auth.dev:
            scope[_SCOPE_KEY] = auth.dev_principal
            return await self.app(scope, receive, send)
        header = None
        for name, value in scope["headers"]:
            if name == b"authorization":
                header = value.decode("latin-1")
                break
        key = bearer_key(header)
        if key is None:
            return await problem(401, "missing-key", "send `Authorization: Bearer <key>`; create a key with "
                                 "`teachd keys create --tenant NAME`", scope["path"], headers=_CHALLENGE
                                 )(scope, receive, send)
        try:
            principal = await auth.principal(key)
        except StoreError as exc:
            return await store_problem(exc, scope["path"])(scope, receive, send)
        if principal is None:
            return await problem(401, "invalid-key", "the key is unknown or revoked; `teachd keys list` shows the "
                                 "keys, `teachd keys create` makes one", scope["path"], headers=_CHALLENGE
                                 )(scope, receive, send)
        scope[_SCOPE_KEY] = principal
        await self.app(scope, receive, send)
