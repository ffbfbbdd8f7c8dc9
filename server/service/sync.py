"""``SyncTeaching``: the service for synchronous callers (the command line, tests).

Each call runs the service's coroutine on one private event loop thread and
waits for it, so a synchronous program uses the very same use cases as the
daemon.
"""

from __future__ import annotations

import asyncio
import threading
from collections.abc import Callable
from typing import Any

from ..store import Store
from .base import ServiceOptions
from .teaching import TeachingService


class SyncTeaching:
    def __init__(self, store: Store, options: ServiceOptions | None = None):
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, name="teachd-sync-service", daemon=True)
        self._thread.start()
        self.service: TeachingService = self._call(_make, store, options or ServiceOptions())

    def _call(self, fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
        return asyncio.run_coroutine_threadsafe(fn(*args, **kwargs), self._loop).result()

    def __getattr__(self, name: str) -> Callable[..., Any]:
        method = getattr(self.service, name)
        if not asyncio.iscoroutinefunction(method):
            return method
        return lambda *args, **kwargs: self._call(method, *args, **kwargs)

    def close(self) -> None:
        self._call(self.service.close)
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(timeout=10)
        self._loop.close()


async def _make(store: Store, options: ServiceOptions) -> TeachingService:
    return TeachingService(store, options)
