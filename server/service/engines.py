"""Engines by config, and what their work costs (so cheap work is not sent to the pool).

An ``Engine`` holds no student state, only a config and the teacher built
from it, so one per config hash serves every student with that config, on
every thread. ``Engines`` also keeps, per config, a moving average of the
CPU seconds one trial's work takes (the computing thread's own CPU time: wall
time would count the waits of a busy machine as cost): work expected to
finish within ``INLINE_S`` runs where it is asked for (a pool hand-off costs
more than an Adaptive decision); anything else goes to the ``ComputePool``,
with its expected cost, so that cheap work overtakes planning there.
"""

from __future__ import annotations

import asyncio
import time
from collections import OrderedDict
from collections.abc import Callable
from threading import Lock
from typing import Any, TypeVar

from .. import metrics
from ..store import Conflict, Store
from ..teaching.engine import Engine, StudentConfig
from .compute import ComputePool

R = TypeVar("R")
INLINE_S = 0.0005
_SIZE = 1024
_ALPHA = 0.2  # weight of the newest sample in the moving average


class Engines:
    def __init__(self, store: Store, pool: ComputePool):
        self.store = store
        self.pool = pool
        self._engines: OrderedDict[str, Engine] = OrderedDict()
        self._cost: dict[str, float] = {}  # config hash -> seconds per trial of work
        self._lock = Lock()

    def cached(self, sha: str) -> Engine | None:
        with self._lock:
            engine = self._engines.get(sha)
            if engine is not None:
                self._engines.move_to_end(sha)
            return engine

    async def get(self, sha: str, pk: int) -> Engine:
        """The engine of student ``pk`` whose config hashes to ``sha``; its config is read only when this
        process has not built that engine yet."""
        engine = self.cached(sha)
        if engine is None:
            engine = self.build(sha, await self.store.read_async(self.store.student_config, pk))
        return engine

    def build(self, sha: str, config: dict[str, Any]) -> Engine:
        try:
            engine = Engine(StudentConfig.model_validate(config))
        except ValueError as exc:  # a stored config this version cannot run (a teacher removed, say)
            raise Conflict(f"this version of teachd cannot run the student's stored config: {exc}",
                           code="config-unsupported") from None
        with self._lock:
            self._engines[sha] = engine
            while len(self._engines) > _SIZE:
                self._engines.popitem(last=False)
        return engine

    def run(self, tenant: Any, engine: Engine, sha: str, trials: int, fn: Callable[..., R], *args: Any
            ) -> asyncio.Future[R]:
        """``fn(*args)``, work over ``trials`` trials of ``engine``: done already when cheap enough to run here,
        else running in the pool (its future, for the event loop)."""
        cost = self._cost.get(sha)
        if cost is not None and cost * max(trials, 1) <= INLINE_S:
            future: asyncio.Future[R] = asyncio.get_running_loop().create_future()
            try:
                future.set_result(self._timed(engine, sha, trials, fn, *args))
            except Exception as exc:  # noqa: BLE001 - the caller awaits it like the pool's
                future.set_exception(exc)
            return future
        expected = None if cost is None else cost * max(trials, 1)
        return asyncio.wrap_future(self.pool.submit(tenant, self._timed, engine, sha, trials, fn, *args,
                                                    cost=expected))

    def _timed(self, engine: Engine, sha: str, trials: int, fn: Callable[..., R], *args: Any) -> R:
        t0, c0 = time.perf_counter(), time.thread_time()
        result = fn(*args)
        cpu = time.thread_time() - c0
        metrics.child(metrics.ENGINE_SECONDS, engine.config.teacher.name).observe(time.perf_counter() - t0)
        per_trial = cpu / max(trials, 1)
        previous = self._cost.get(sha)
        self._cost[sha] = per_trial if previous is None else previous + _ALPHA * (per_trial - previous)
        return result
