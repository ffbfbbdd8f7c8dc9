"""Where teachers compute: ``ComputePool``, off the event loop and off every database lock.

A decision of POMCP costs tens of milliseconds to seconds of CPU; it must
delay neither another student's writes nor the answers to other requests.
So the use cases compute with no lock held (``server.service``) and hand the
expensive work to this pool:

* **Every core.** One thread per core. Work that may be computed elsewhere
  (``remote``: an engine's work measured expensive, see ``Engines``) goes to
  the thread's own child process (``ChildProcess``, when ``processes``), so a
  planner shares no GIL with request handling; until the child is ready, and
  for every other job, the thread computes it itself.
* **Below request handling.** Each thread, and each child process, lowers its
  CPU priority (Linux nice +10), so on a busy machine the event loop, which
  answers every request, is scheduled first; the pool takes what it leaves.
* **Cheap work first.** A job expected to take under ``QUICK_S`` of CPU (an
  Adaptive decision over a large batch, say) waits in a queue of its own that
  the threads serve before any planning: it never queues behind POMCP.
* **Fair across tenants.** Other jobs queue per tenant and the threads take
  tenants in turn, so a tenant with a thousand jobs queued delays another
  tenant's job by at most the jobs already running; ``per_tenant`` caps the
  threads one tenant may hold at once (default: all of them, so a lone tenant
  gets every core).
"""

from __future__ import annotations

import logging
import os
import threading
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future
from typing import Any

from .processes import ChildProcess

log = logging.getLogger(__name__)
NICE = 10
QUICK_S = 0.005


class ComputePool:
    def __init__(self, workers: int | None = None, per_tenant: int | None = None, nice: int = NICE,
                 processes: bool = False):
        self.workers = max(1, workers or os.cpu_count() or 1)
        self.per_tenant = max(1, min(per_tenant or self.workers, self.workers))
        self.nice = nice
        self.processes = processes
        self._children = [ChildProcess(nice, f"teachd-compute-{i}") for i in range(self.workers)]
        self._cond = threading.Condition()
        self._queues: dict[Any, deque] = {}
        self._turns: deque = deque()  # tenants with jobs queued, in turn
        self._quick: deque = deque()  # (tenant, job) expected to be cheap: served first
        self._running: dict[Any, int] = {}
        self._closed = False
        self._threads: list[threading.Thread] = []

    def submit(self, tenant: Any, fn: Callable[..., Any], *args: Any, cost: float | None = None,
               remote: Callable[[ChildProcess], Any] | None = None) -> Future:
        """Run ``fn(*args)`` on a pool thread in ``tenant``'s turn (``cost``: the CPU seconds expected, if
        known; under ``QUICK_S``, ahead of every turn); the future holds its result. ``remote``: the same work
        computed by a ready child process, used instead when the pool has ``processes``."""
        future: Future = Future()
        job = (future, fn, args, remote if self.processes else None)
        with self._cond:
            if self._closed:
                raise RuntimeError("the compute pool is closed")
            if not self._threads:
                self._start()
            if cost is not None and cost < QUICK_S:
                self._quick.append((tenant, job))
                self._cond.notify()
                return future
            queue = self._queues.get(tenant)
            if queue is None:
                queue = self._queues[tenant] = deque()
                self._turns.append(tenant)
            queue.append(job)
            self._cond.notify()
        return future

    def queued(self) -> int:
        with self._cond:
            return len(self._quick) + sum(len(q) for q in self._queues.values())

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()
        for t in self._threads:
            t.join(timeout=30)
        for child in self._children:
            child.stop()

    def _start(self) -> None:
        for i in range(self.workers):
            t = threading.Thread(target=self._loop, args=(self._children[i],), name=f"teachd-compute-{i}",
                                 daemon=True)
            t.start()
            self._threads.append(t)

    def _next(self):
        """The next job (the caller holds the lock): a quick one, else the first tenant in turn below its cap."""
        if self._quick:
            tenant, job = self._quick.popleft()
            self._running[tenant] = self._running.get(tenant, 0) + 1
            return tenant, job
        for _ in range(len(self._turns)):
            tenant = self._turns.popleft()
            queue = self._queues[tenant]
            if self._running.get(tenant, 0) >= self.per_tenant:
                self._turns.append(tenant)
                continue
            job = queue.popleft()
            if queue:
                self._turns.append(tenant)
            else:
                del self._queues[tenant]
            self._running[tenant] = self._running.get(tenant, 0) + 1
            return tenant, job
        return None

    def _loop(self, child: ChildProcess) -> None:
        try:  # Linux: nice is per thread; elsewhere this lowers the whole process, so only where it is per thread
            if self.nice and hasattr(os, "setpriority") and os.uname().sysname == "Linux":
                os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), self.nice)
        except OSError:  # pragma: no cover - not permitted here: run at the normal priority
            log.debug("could not lower the compute threads' priority")
        while True:
            with self._cond:
                picked = self._next()
                while picked is None:
                    if self._closed:
                        return
                    self._cond.wait()
                    picked = self._next()
            tenant, (future, fn, args, remote) = picked
            try:
                if future.set_running_or_notify_cancel():
                    try:
                        future.set_result(remote(child) if remote is not None and child.ready() else fn(*args))
                    except BaseException as exc:  # noqa: BLE001 - handed to whoever awaits the future
                        future.set_exception(exc)
            finally:
                with self._cond:
                    self._running[tenant] -= 1
                    if not self._running[tenant]:
                        del self._running[tenant]
                    self._cond.notify()
