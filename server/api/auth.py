"""Bearer keys: who a request acts for.

A verified key is trusted for ``key_cache_s`` seconds (default 5) before it is
checked against the database again, so a trial post costs no key query. The
cache is keyed by a hash of the key, bounded, and holds successes only (a
stream of bad keys cannot grow it). Concurrent lookups of one key share one query.

Revocation reaches every worker through the database, not the cache's expiry:
each worker reads the number of revoked keys (``Store.revocations``, one
aggregate over the keys) when its last reading is older than
``revocation_check_s`` (default 0.1 s) and a request needs it; a changed number
empties the cache. A request is admitted only on a reading begun less than
``revocation_check_s`` before it, so a key revoked at time t is refused on
every worker from t + ``revocation_check_s`` on, at the cost of at most one
small query per worker per period while requests come (none when idle), shared
by the requests that arrive while it runs.

A key may have ``max_in_flight`` requests in flight at once in one worker
process; more get 429 with Retry-After (one rig or trainer cannot take every
connection and thread of a worker).

In ``--dev`` mode every request acts for the dev tenant and no key is read.

``Authentication`` is the one place a key is read: a pure ASGI layer of the
app's middleware stack, in front of every ``/v1`` route, that refuses a
request without a valid key (401) before any route runs and hands the
principal on in the request's scope (``principal_of``).

A person signs in to the dashboard with a key (``server.dashboard``) and then
holds a session cookie (``SESSION_COOKIE``; HttpOnly, SameSite=Strict): every
sign-in is a session of its own, which signing out ends (``sessions``). The
cookie stands for the key on the dashboard's pages and on the ``/v1`` reads
(GET, HEAD) the pages make; a ``/v1`` request that changes something needs the
``Authorization`` header, so a page of another site can never make a
signed-in browser change anything through the API (the dashboard's own forms
carry a CSRF token bound to the session). Sessions go through the same cache
and revocation checks as keys: a sign-out is a revocation. What a principal
may do is its key's scope, checked per route (``deps.caller_of``).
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
from .sessions import Sessions

_CACHE_SIZE = 10_000
_SCOPE_KEY = "teachd.principal"
_CHALLENGE = {"WWW-Authenticate": "Bearer"}
SESSION_COOKIE = "teachd_session"
_SAFE_METHODS = ("GET", "HEAD")


class Authenticator:
    def __init__(self, store: Store, ttl_s: float, dev_principal: Principal | None = None,
                 revocation_check_s: float = 0.1, max_in_flight: int = 0):
        self.store = store
        self.ttl_s = ttl_s
        self.dev_principal = dev_principal
        self.revocation_check_s = revocation_check_s
        self.max_in_flight = max_in_flight
        self.sessions = Sessions(store)
        # digest -> (principal, expiry, the revocation generation it was looked up under)
        self._cache: OrderedDict[bytes, tuple[Principal, float, int]] = OrderedDict()
        self._lock = Lock()
        self._lookups: dict[tuple[int, bytes], asyncio.Future] = {}  # (event loop, key digest) -> query
        self._generation = -1  # revocations counted at the last reading (-1: none yet)
        self._generation_read_at = -float("inf")  # when that reading began (monotonic)
        self._generation_reads: dict[int, asyncio.Future] = {}  # event loop -> the reading under way
        self._in_flight: dict[str, int] = {}  # key id (or tenant in --dev) -> requests in flight

    @property
    def dev(self) -> bool:
        return self.dev_principal is not None

    def cached(self, key: str, session: bool = False) -> Principal | None:
        """The principal of a key (or session token) verified less than ``ttl_s`` ago and since the last
        revocation seen; None when the cache cannot say."""
        with self._lock:
            hit = self._cache.get(_digest(key, session))
        return hit[0] if hit is not None and hit[1] > time.monotonic() and hit[2] == self._generation else None

    async def _revocations_seen(self) -> None:
        """Make sure revocations committed ``revocation_check_s`` ago or earlier are seen (module docstring)."""
        if time.monotonic() - self._generation_read_at < self.revocation_check_s:
            return
        slot = id(asyncio.get_running_loop())
        reading = self._generation_reads.get(slot)
        if reading is None:
            reading = self._generation_reads[slot] = asyncio.ensure_future(self._read_generation())
            reading.add_done_callback(lambda _: self._generation_reads.pop(slot, None))
        await asyncio.shield(reading)

    async def _read_generation(self) -> None:
        began = time.monotonic()
        generation = await run_in_threadpool(self.store.revocations)
        if generation != self._generation:
            with self._lock:
                self._cache.clear()
                self._generation = generation
        self._generation_read_at = max(self._generation_read_at, began)

    async def session(self, token: str) -> Principal | None:
        """The principal of a session token (``SESSION_COOKIE``), as ``principal`` finds a key's. A cached
        session may be used up to ``ttl_s`` past its expiry."""
        return await self.principal(token, session=True)

    async def principal(self, key: str, session: bool = False) -> Principal | None:
        """The key's principal, from the cache or else the database; None for an unknown or revoked key.

        Concurrent lookups of one key share one query: when a key's cache entry expires under load, every
        request that holds it would otherwise query the database at once.
        """
        await self._revocations_seen()
        found = self.cached(key, session)
        if found is not None:
            return found
        digest = _digest(key, session)
        now = time.monotonic()
        generation = self._generation  # what the query below can have missed, a later reading will not
        slot = (id(asyncio.get_running_loop()), digest)
        lookup = self._lookups.get(slot)
        if lookup is None:  # cached and looked up apart: a session token is never taken for a key, nor a key for one
            query = self.sessions.principal if session else self.store.authenticate
            lookup = self._lookups[slot] = asyncio.ensure_future(run_in_threadpool(query, key))
            lookup.add_done_callback(lambda _: self._lookups.pop(slot, None))
        found = await asyncio.shield(lookup)  # one waiter cancelled does not cancel the others' lookup
        if found is not None and self.ttl_s > 0:
            with self._lock:
                self._cache[digest] = (found, now + self.ttl_s, generation)
                self._cache.move_to_end(digest)
                while len(self._cache) > _CACHE_SIZE:
                    self._cache.popitem(last=False)
        return found

    def forget(self, token: str) -> None:
        """Drop a session from this worker's cache at once (signed out; the other workers see the revocation)."""
        with self._lock:
            self._cache.pop(_digest(token, session=True), None)

    def enter(self, principal: Principal) -> bool:
        """Count a request of ``principal``'s key in flight; False (and not counted) when it has its fill."""
        if not self.max_in_flight:
            return True
        who = principal.key_id or principal.tenant
        n = self._in_flight.get(who, 0)
        if n >= self.max_in_flight:
            return False
        self._in_flight[who] = n + 1
        return True

    def leave(self, principal: Principal) -> None:
        if not self.max_in_flight:
            return
        who = principal.key_id or principal.tenant
        n = self._in_flight.pop(who, 0) - 1
        if n > 0:
            self._in_flight[who] = n


def bearer_key(header: str | None) -> str | None:
    """The key of an ``Authorization: Bearer <key>`` header; None when there is no such header."""
    scheme, _, key = (header or "").partition(" ")
    key = key.strip()
    return key if scheme.lower() == "bearer" and key else None


def _digest(key: str, session: bool = False) -> bytes:
    return hashlib.sha256((b"session:" if session else b"key:") + key.encode("utf-8", "surrogatepass")).digest()


def principal_of(scope: Scope) -> Principal:
    """The principal ``Authentication`` found for this request."""
    return scope[_SCOPE_KEY]


def signed_in(scope: Scope) -> Principal | None:
    """The principal of a request outside ``/v1`` (a dashboard page): its session's, or None."""
    return scope.get(_SCOPE_KEY)


def session_cookie(scope: Scope) -> str | None:
    for name, value in scope["headers"]:
        if name == b"cookie":
            for part in value.decode("latin-1").split(";"):
                key, _, token = part.strip().partition("=")
                if key == SESSION_COOKIE and token:
                    return token
    return None


class Authentication:
    """ASGI: every ``/v1`` request acts for the principal of its key (or ``--dev``'s); others get 401.

    ``app_state`` is the application's state: it holds the ``Authenticator``
    once the lifespan has started.
    """

    def __init__(self, app: ASGIApp, app_state):
        self.app = app
        self.app_state = app_state

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        auth: Authenticator = self.app_state.auth
        if not scope["path"].startswith("/v1/"):
            return await self._page(auth, scope, receive, send)
        if auth.dev:
            return await self._admitted(auth, auth.dev_principal, scope, receive, send)
        header = None
        for name, value in scope["headers"]:
            if name == b"authorization":
                header = value.decode("latin-1")
                break
        key = bearer_key(header)
        token = session_cookie(scope) if key is None and scope["method"] in _SAFE_METHODS else None
        if token is not None:
            try:
                principal = await auth.session(token)
            except StoreError as exc:
                return await store_problem(exc, scope["path"])(scope, receive, send)
            if principal is None:
                return await problem(401, "invalid-session", "the session expired, was signed out or its key was "
                                     "revoked: sign in again at /login", scope["path"], headers=_CHALLENGE
                                     )(scope, receive, send)
            return await self._admitted(auth, principal, scope, receive, send)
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
        await self._admitted(auth, principal, scope, receive, send)

    async def _page(self, auth: Authenticator, scope: Scope, receive: Receive, send: Send) -> None:
        """Outside ``/v1``: the session's principal when there is a valid one (the page decides what to do
        without: the dashboard sends a person to /login); never a refusal here."""
        principal = auth.dev_principal
        token = None if principal is not None else session_cookie(scope)
        if token is not None:
            try:
                principal = await auth.session(token)
            except StoreError as exc:
                return await store_problem(exc, scope["path"])(scope, receive, send)
        if principal is None:
            return await self.app(scope, receive, send)
        await self._admitted(auth, principal, scope, receive, send)

    async def _admitted(self, auth: Authenticator, principal, scope: Scope, receive: Receive, send: Send) -> None:
        if not auth.enter(principal):
            return await problem(429, "too-many-requests", f"this key has {auth.max_in_flight} requests in flight "
                                 "already (TEACHD_KEY_MAX_IN_FLIGHT, per worker): wait for their answers, or "
                                 "retry after the time in Retry-After", scope["path"], headers={"Retry-After": "1"}
                                 )(scope, receive, send)
        scope[_SCOPE_KEY] = principal
        try:
            await self.app(scope, receive, send)
        finally:
            auth.leave(principal)
