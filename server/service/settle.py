"""Bringing a student's snapshot up to its transcript's end: ``Settler``.

Trials are durable before the teacher judges them (``Store.append_tx``). A
student whose transcript holds trials after its snapshot is *unsettled*;
``Settler.settle`` judges them: it reads the snapshot and the trials after it
(no lock), has the engine work over them in the ``ComputePool``, and stores
the result with ``Store.commit_tx``, which writes only if the snapshot has not
moved meanwhile; if it has, it reads again and recomputes. Decisions therefore
come out exactly as a serial replay of the transcript gives them, however many
workers race.

One settle runs per student in a process (later callers await the running
one). A settle that meets the database unavailable is tried again, backing
off to ``RETRY_MAX_S``, until it is done; trials a process left unjudged (it
stopped) are found by ``TeachingService.recover`` at start and by its sweep.
A settle may be given a *hint*: a computation already under way over exactly
the trials that await (a post whose decision outran its wait budget);
it is used when the snapshot is still the one it started from, and dropped
otherwise. Every stored result wakes whoever waits on the student
(``changed``); waiters in other processes poll.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import json
import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from .. import metrics
from ..store import Head, Step, Store, Unavailable
from ..teaching.engine import Engine, Observed, TrialObservation
from .engines import Engines

log = logging.getLogger(__name__)
CHUNK = 2000  # trials judged per round, at most
_POLL_S = 0.2
#: A settle that met the database unavailable is tried again after RETRY_S, doubling to RETRY_MAX_S, until it
#: is done: pending work resumes within about RETRY_MAX_S of the database's return, with no client's help.
RETRY_S, RETRY_MAX_S = 0.25, 2.0


@dataclass(frozen=True)
class Hint:
    """Work already running over the trials ``head.judged + 1 .. head.judged + count`` from ``head``."""

    head: Head
    count: int
    work: asyncio.Future


def step_of(observed: Observed) -> Step:
    return Step(verdicts=[(v.verdict, v.assigned_level) for v in observed.verdicts],
                decisions=list(observed.decisions), state=observed.state, reopened=observed.reopened)


def judge(engine: Engine, state: dict[str, Any] | str, observations: list[TrialObservation]) -> Step:
    """The engine's work over trials, as what is stored. Everything that costs in proportion to the state's
    size (a planner's belief: tens of kB) happens here, in the computing thread: parsing the stored state,
    and making the new one's JSON text; not on the event loop or in the SQLite writer, which every other
    request waits on."""
    step = step_of(engine.observe(json.loads(state) if isinstance(state, str) else state, observations))
    _ = step.state_text
    return step


class Settler:
    def __init__(self, store: Store, engines: Engines,
                 on_graduated: Callable[[int, int, Step], None] | None = None):
        self.store = store
        self.engines = engines
        #: Told (tenant id, student pk, the step) once a stored step graduated the student (``graduates``).
        self.on_graduated = on_graduated
        self._tasks: dict[int, asyncio.Task] = {}
        self._changed: dict[int, asyncio.Event] = {}
        self._retries: dict[int, asyncio.TimerHandle] = {}  # settles that failed on the database, due again

    def settle(self, tenant_id: int, pk: int, hint: Hint | None = None) -> asyncio.Task:
        """The running settle of student ``pk``, started if none runs in this process."""
        task = self._tasks.get(pk)
        if task is None or task.done():
            task = asyncio.ensure_future(self._run(tenant_id, pk, hint))
            self._tasks[pk] = task
            task.add_done_callback(functools.partial(self._done, tenant_id, pk, 0))
        return task

    def changed(self, pk: int) -> None:
        """Wake whoever waits on student ``pk`` (its snapshot was just stored)."""
        event = self._changed.pop(pk, None)
        if event is not None:
            event.set()

    async def wait_changed(self, pk: int, timeout: float) -> None:
        """Until the student's snapshot changes in this process, or ``timeout`` (at most a poll interval:
        other processes' writes are seen by polling)."""
        event = self._changed.get(pk)
        if event is None:
            event = self._changed[pk] = asyncio.Event()
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(event.wait(), min(timeout, _POLL_S))

    async def close(self) -> None:
        for timer in self._retries.values():
            timer.cancel()
        self._retries.clear()
        tasks = [t for t in self._tasks.values() if not t.done()]
        for t in tasks:
            t.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)

    def _done(self, tenant_id: int, pk: int, failures: int, task: asyncio.Task) -> None:
        if self._tasks.get(pk) is task:
            del self._tasks[pk]
        if task.cancelled() or task.exception() is None:
            return
        exc = task.exception()
        if isinstance(exc, Unavailable):  # the database went away: the work is found again when it is back
            delay = min(RETRY_MAX_S, RETRY_S * 2 ** failures)
            log.warning("settling a student met the database unavailable; trying again in %.1f s", delay,
                        extra={"student_pk": pk, "error": str(exc)})
            previous = self._retries.pop(pk, None)
            if previous is not None:
                previous.cancel()
            self._retries[pk] = asyncio.get_running_loop().call_later(delay, self._retry, tenant_id, pk,
                                                                       failures + 1)
            return
        log.error("settling a student failed; its trials stay stored and await the teacher", exc_info=exc,
                  extra={"student_pk": pk})

    def _retry(self, tenant_id: int, pk: int, failures: int) -> None:
        self._retries.pop(pk, None)
        if pk in self._tasks and not self._tasks[pk].done():
            return  # someone started it again meanwhile
        task = asyncio.ensure_future(self._run(tenant_id, pk, None))
        self._tasks[pk] = task
        task.add_done_callback(functools.partial(self._done, tenant_id, pk, failures))

    async def _run(self, tenant_id: int, pk: int, hint: Hint | None) -> Head:
        while True:
            head = await self.store.read_async(self.store.head_of, pk)
            if head.settled:
                return head
            work: asyncio.Future[Step]
            if hint is not None and hint.head.version == head.version and hint.head.judged == head.judged:
                work, hint = hint.work, None
            else:
                hint = None
                trials = await self.store.read_async(self.store.backlog, pk, head.judged, CHUNK)
                engine = await self.engines.get(head.config_sha256, pk)
                observations = [t.observation() for t in trials]
                work = self.engines.run(tenant_id, engine, head.config_sha256, len(observations), judge,
                                        head.state, observations)
            step = await work
            if await self.store.write_async(self.store.commit_tx(head, step)) is not None:
                count_decisions(step)
                self.changed(pk)
                if self.on_graduated is not None and graduates(step):
                    self.on_graduated(tenant_id, pk, step)
            else:
                metrics.child(metrics.SNAPSHOT_CONFLICTS, "settle").inc()


def graduates(step: Step) -> bool:
    """The step graduated its student (a teacher graduates a student once, until an override sends it back)."""
    return any(d.action == "graduate" for d in step.decisions)


def count_decisions(step: Step) -> None:
    for d in step.decisions:
        metrics.child(metrics.DECISIONS, d.action).inc()
