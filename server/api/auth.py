"""Bearer keys: who a request acts for.

A verified key is trusted for ``key_cache_s`` seconds (default 5) before it is
checked against the database again, so the hot path costs no query; a revoked
key therefore stops working within that time on every worker. The cache is
keyed by a hash of the key, bounded, and holds successes only (a stream of
bad keys cannot grow it).

In ``--dev`` mode every request acts for the dev tenant and no key is read.
"""

from __future__ import annotations

import hashlib
import time
from collections import OrderedDict
from threading import Lock

from starlette.concurrency import run_in_threadpool

from ..store import Principal, Store

_CACHE_SIZE = 10_000


class Authenticator:
    def __init__(self, store: Store, ttl_s: float, dev_principal: Principal | None = None):
        self.store = store
        self.ttl_s = ttl_s
        self.dev_principal = dev_principal
        self._cache: OrderedDict[bytes, tuple[Principal, float]] = OrderedDict()
        self._lock = Lock()

    @property
    def dev(self) -> bool:
        return self.dev_principal is not None

    def cached(self, header: bytes | None) -> Principal | None:
        """The principal of an ``Authorization: Bearer <key>`` header verified less than ``ttl_s`` ago; None
        when the key is not in the cache (unknown, expired, never seen, or no bearer key at all)."""
        if not header:
            return None
        scheme, _, key = header.decode("latin-1").partition(" ")
        key = key.strip()
        if scheme.lower() != "bearer" or not key:
            return None
        digest = hashlib.sha256(key.encode("utf-8", "surrogatepass")).digest()
        with self._lock:
            hit = self._cache.get(digest)
        return hit[0] if hit is not None and hit[1] > time.monotonic() else None

    async def principal(self, key: str) -> Principal | None:
        digest = hashlib.sha256(key.encode("utf-8", "surrogatepass")).digest()
        now = time.monotonic()
        with self._lock:
            hit = self._cache.get(digest)
            if hit is not None and hit[1] > now:
                return hit[0]
        found = await run_in_threadpool(self.store.authenticate, key)
        if found is not None and self.ttl_s > 0:
            with self._lock:
                self._cache[digest] = (found, now + self.ttl_s)
                self._cache.move_to_end(digest)
                while len(self._cache) > _CACHE_SIZE:
                    self._cache.popitem(last=False)
        return found
