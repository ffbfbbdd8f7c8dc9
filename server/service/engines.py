"""Engines by config, and what their work costs (so cheap work is not sent to the pool).

An ``Engine`` holds no student state, only a config and the teacher built
from it, so one per config hash serves every student with that config, on
every thread. ``Engines`` also keeps, per config, moving averages of the CPU
seconds (the computing thread's own: wall time would count a busy machine's
waits as cost) of a trial's work that decides nothing and of a decision. Work
that cannot cost more than ``INLINE_S`` even if every block it could complete
decides (``expected_cost``) runs where it is asked for (a pool hand-off costs
more than an Adaptive decision); anything else goes to the ``ComputePool``,
with its expected cost, so that cheap work overtakes planning there; work expected to cost at least
``REMOTE_S`` (a planner's decision) may be computed in a compute thread's child process (``ChildProcess``),
which shares no GIL with request handling. Counting
decisions apart matters: a planner whose blocks are long spends nearly nothing
on most trials, and an average per trial would let its next decision run on
the event loop.
"""

from __future__ import annotations

import asyncio
import functools
import time
from collections import OrderedDict
from collections.abc import Callable
from threading import Lock
from typing import Any, TypeVar

from .. import metrics
from ..store import Conflict, Store
from ..teaching.config import stored_config
from ..teaching.engine import Engine
from .compute import ComputePool
from .processes import ChildProcess

R = TypeVar("R")
INLINE_S = 0.002  # at most this long a post holds the event loop for its teacher
REMOTE_S = 0.010  # work expected to cost this much CPU is worth a child process (pickling costs ~0.1-1 ms)
_SIZE = 1024
_ALPHA = 0.2  # weight of the newest sample in the moving average


class Engines:
    def __init__(self, store: Store, pool: ComputePool):
        self.store = store
        self.pool = pool
        self._engines: OrderedDict[str, Engine] = OrderedDict()
        # Per config hash, moving averages of CPU seconds: a trial's work that decides nothing, and a decision.
        self._trial_cost: dict[str, float] = {}
        self._decision_cost: dict[str, float] = {}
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
            engine = Engine(stored_config(config))
        except ValueError as exc:  # a stored config this version cannot run (a teacher removed, say)
            raise Conflict(f"this version of teachd cannot run the student's stored config: {exc}",
                           code="config-unsupported") from None
        with self._lock:
            self._engines[sha] = engine
            while len(self._engines) > _SIZE:
                self._engines.popitem(last=False)
        return engine

    def expected_cost(self, engine: Engine, sha: str, trials: int) -> float | None:
        """CPU seconds the work over ``trials`` trials may take: every trial's own cost, and as many decisions
        as the trials could complete (one per ``decide_every``, and one more for a block already part full or
        ended early), each at the config's cost of a decision. None until both are measured."""
        trial, decision = self._trial_cost.get(sha), self._decision_cost.get(sha)
        if trial is None or decision is None:
            return None
        decisions = trials // engine.config.decide_every + 1
        return trial * trials + decision * decisions

    def run(self, tenant: Any, engine: Engine, sha: str, trials: int, fn: Callable[..., R], *args: Any
            ) -> asyncio.Future[R]:
        """``fn(engine, *args)``, work over ``trials`` trials of ``engine`` (``fn``: a module-level function or
        a method of ``Engine``, so that a child process can run it): done already when it cannot cost more
        than ``INLINE_S`` (``expected_cost``), else running in the pool (its future, for the event loop)."""
        expected = self.expected_cost(engine, sha, trials)
        if expected is not None and expected <= INLINE_S:
            future: asyncio.Future[R] = asyncio.get_running_loop().create_future()
            try:
                future.set_result(self._measured(engine, sha, trials, "inline", _here, engine, fn, args))
            except Exception as exc:  # noqa: BLE001 - the caller awaits it like the pool's
                future.set_exception(exc)
            return future
        remote = None  # worth a process: a config whose decisions are measured expensive, or this work
        if self._decision_cost.get(sha, 0.0) >= REMOTE_S or (expected is not None and expected >= REMOTE_S):
            remote = functools.partial(self._remote, engine, sha, trials, fn, args)
        here = functools.partial(self._measured, engine, sha, trials, "thread", _here, engine, fn, args)
        return asyncio.wrap_future(self.pool.submit(tenant, here, cost=expected, remote=remote))

    def _remote(self, engine: Engine, sha: str, trials: int, fn: Callable[..., R], args: tuple,
                child: ChildProcess) -> R:
        return self._measured(engine, sha, trials, "process", child.call, sha, engine.config, fn, args)

    def _measured(self, engine: Engine, sha: str, trials: int, where: str, call: Callable[..., tuple[R, float]],
                  *args: Any) -> R:
        """``call(*args)``'s result; it answers (result, CPU seconds of the work, ``where`` it ran)."""
        t0 = time.perf_counter()
        result, cpu = call(*args)
        metrics.child(metrics.ENGINE_SECONDS, engine.config.teacher.name).observe(time.perf_counter() - t0)
        metrics.child(metrics.ENGINE_JOBS, where).inc()
        decisions = len(getattr(result, "decisions", ()))
        if decisions:  # a decision's cost, including its trials' (an upper bound: what inlining needs)
            _average(self._decision_cost, sha, cpu / decisions)
        else:
            _average(self._trial_cost, sha, cpu / max(trials, 1))
        return result


def _here(engine: Engine, fn: Callable[..., R], args: tuple) -> tuple[R, float]:
    c0 = time.thread_time()
    result = fn(engine, *args)
    return result, time.thread_time() - c0


def _average(costs: dict[str, float], sha: str, sample: float) -> None:
    previous = costs.get(sha)
    costs[sha] = sample if previous is None else previous + _ALPHA * (sample - previous)
