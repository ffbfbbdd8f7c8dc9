"""``TeachingService``: the use cases of teachd, each owning read -> decide -> conditional write.

The API calls these and nothing else that writes; the store below them only
persists. No use case holds a database lock while a teacher computes:

* **create** a student: resolve its config (every default explicit), refuse
  one over the compute budget, compute decision 0, store it all;
* **post trials** (``trials``): durable, judged, answered within the wait
  budget or marked ``decision_pending``;
* **override** and **end a block**: a decision at the transcript's end, after
  the trials that await the teacher are judged;
* **read the assignment**, waiting for a pending decision (``wait_s``), and
  what a rig is told with it (``delivery``: the level's task parameters, when
  it applies);
* **archive**, **replay** (``replay``);
* **corrections** (``corrections``): void a trial (the decisions after it
  recomputed by replay, the old ones kept, superseded), unarchive a student;
* **cohorts** (``cohorts``): put, archive; a student created in a cohort
  (``create_cohort_student``) takes its shared config and current prior; the
  prior's fit, by hand or after every ``refit_every`` finished students.

The compute budget: a config whose one decision would run more than
``max_simulations`` planner simulations is refused when the student is
created (422, naming the parameter); the ``ComputePool`` shares the cores
fairly between tenants and runs below request handling.
"""

from __future__ import annotations

import asyncio
import json
import logging
import time
from dataclasses import replace
from typing import Any

from ..store import Conflict, InvalidInput, Store, StudentRecord, Unavailable
from ..store.core import archived
from ..store.records import sha256_of
from ..teaching.config import Delivery
from ..teaching.engine import (
    ConfigError,
    DecisionRecord,
    Engine,
    StateError,
    StudentConfig,
    assignment_of,
    resolve_config,
)
from .base import ServiceOptions
from .cohorts import Cohorts
from .compute import ComputePool
from .corrections import Corrections
from .engines import Engines
from .heads import HeadCache
from .settle import Settler, Step, count_decisions, graduates
from .trials import ATTEMPTS, PostTrials

log = logging.getLogger(__name__)
#: How often each process looks for trials left awaiting the teacher, and how long they must have had no write.
SWEEP_S, SWEEP_IDLE_S = 10.0, 30.0


class TeachingService(PostTrials, Corrections, Cohorts):
    def __init__(self, store: Store, options: ServiceOptions | None = None):
        options = options or ServiceOptions()
        self.store = store
        self.options = options
        self.wait_s = options.wait_s
        self.pool = ComputePool(options.compute_threads, options.tenant_compute_threads, options.compute_nice,
                                options.compute_processes)
        self.engines = Engines(store, self.pool)
        self.settler = Settler(store, self.engines, self.student_finished)
        self.heads = HeadCache()
        self._refits, self._refit_again, self._finishing = {}, set(), set()

    async def sweep(self, every_s: float = SWEEP_S, idle_s: float = SWEEP_IDLE_S) -> None:
        """Forever: every ``every_s``, settle the students whose trials have awaited the teacher with no write for
        ``idle_s`` (a worker that stopped, on this host or another, left them): pending work is found again
        without a client's help. Work this process started retries by itself (``Settler``)."""
        while True:
            await asyncio.sleep(every_s)
            try:
                await self.recover(idle_s)
            except Unavailable as exc:
                log.warning("sweeping for trials awaiting the teacher: %s", exc)

    async def close(self) -> None:
        await asyncio.gather(*self.cancel_refits(), return_exceptions=True)
        await self.settler.close()
        self.pool.close()

    async def recover(self, idle_s: float | None = None) -> int:
        """Settle every student with trials awaiting the teacher (a process stopped before judging them); ``idle_s``:
        only those whose head was last written longer ago than that."""
        unsettled = await self.store.read_async(self.store.unsettled, idle_s)
        for tenant_id, pk in unsettled:
            self.settler.settle(tenant_id, pk)
        if unsettled:
            log.info("settling students with trials awaiting the teacher", extra={"students": len(unsettled)})
        return len(unsettled)

    # -- students ------------------------------------------------------------------------
    async def create_student(self, tenant_id: int, student_id: str, config: StudentConfig,
                             metadata: dict[str, Any]) -> tuple[StudentRecord, bool]:
        """Create the student, or confirm it when the stored config and metadata are the same.

        Returns (record, created). ``Conflict`` when the student exists with
        another config or metadata, or is archived; ``InvalidInput`` when the
        config cannot run or is over the compute budget (the message names the field).
        """
        try:
            resolved = resolve_config(config)
        except ConfigError as exc:
            raise InvalidInput(str(exc)) from None
        return await self._insert_student(tenant_id, student_id, resolved.model_dump(mode="json"), metadata)

    async def create_cohort_student(self, tenant_id: int, student_id: str, cohort_id: str,
                                    given: dict[str, Any], metadata: dict[str, Any]) -> tuple[StudentRecord, bool]:
        """``create_student`` in a cohort: ``given`` holds the config fields the client sent (JSON; the seed
        among them), the cohort's shared part the rest, and its current prior, if any, goes into the teacher's
        parameters (``cohorts``). A repeat of the same body confirms the student whatever refits came since."""
        cfg, prior_version = await self.cohort_student_config(tenant_id, student_id, cohort_id, given)
        return await self._insert_student(tenant_id, student_id, cfg, metadata, cohort_id, prior_version)

    async def _insert_student(self, tenant_id: int, student_id: str, cfg: dict[str, Any], metadata: dict[str, Any],
                              cohort_id: str | None = None, prior_version: int | None = None
                              ) -> tuple[StudentRecord, bool]:
        sha = sha256_of(cfg)
        engine = self.engines.cached(sha) or self.engines.build(sha, cfg)
        self._check_budget(engine)
        first, state = engine.start()
        return await self.store.write_async(self.store.insert_student_tx(
            tenant_id, student_id, cfg, sha, metadata, first, state, cohort_id, prior_version))

    def _check_budget(self, engine: Engine) -> None:
        budget = getattr(engine.teacher.config, "simulation_budget", None)
        if budget is None:
            return
        name, simulations = budget()
        limit = self.options.max_simulations
        if simulations > limit:
            raise InvalidInput(f"teacher.params.{name}: {simulations} simulations per decision is over this "
                               f"server's compute budget of {limit} (TEACHD_MAX_SIMULATIONS); ask for fewer",
                               code="over-budget")

    async def archive_student(self, tenant_id: int, student_id: str) -> StudentRecord:
        """Archive (idempotent); a student of a cohort has finished (stopped by its trainer): its cohort's prior
        may be due a refit."""
        record = await self.store.write_async(self.store.archive_student_tx(tenant_id, student_id))
        if record.cohort_id is not None:
            self.refit_soon(tenant_id, record.cohort_id)
        return record

    # -- decisions at the transcript's end -------------------------------------------------
    async def override(self, tenant_id: int, student_id: str, level: int | None, reason: str,
                       request_id: str | None = None, difficulty: float | None = None) -> DecisionRecord:
        """A trainer sets the level, or on a continuous curriculum the difficulty (taken at its grid level, as a
        trial's is); recorded as a decision after the trials stored so far; a repeated ``request_id`` is
        applied once."""
        def decide(engine: Engine, state: dict[str, Any]) -> tuple[DecisionRecord | None, dict[str, Any]]:
            try:
                target = engine.grid_level(level, difficulty) if difficulty is not None or level is None else level
            except ValueError as exc:
                raise InvalidInput(str(exc)) from None
            try:
                return engine.override(state, target, reason)
            except ValueError as exc:
                if isinstance(exc, StateError):
                    raise
                raise InvalidInput(f"level: {exc}") from None
        decision = await self._decide_at_end(tenant_id, student_id, request_id, "overrides", decide)
        log.info("override", extra={"tenant_id": tenant_id, "student_id": student_id, "level": decision.level})
        return decision

    async def end_block(self, tenant_id: int, student_id: str, request_id: str | None = None) -> DecisionRecord:
        """A client marks the end of a block: the teacher decides now on the outcomes pending (the engine's
        rule 5; none pending: nothing changes). A repeated ``request_id`` (one namespace with overrides' ids) is
        applied once."""
        return await self._decide_at_end(tenant_id, student_id, request_id, "block ends",
                                         lambda engine, state: engine.end_block(state))

    async def _decide_at_end(self, tenant_id: int, student_id: str, request_id: str | None, what: str,
                             decide) -> DecisionRecord:
        """One decision at the end of the transcript, once the trials awaiting the teacher are judged; the
        assignment in force when the decision changes nothing (or its request id was applied)."""
        for _ in range(ATTEMPTS):
            head = await self.store.head(tenant_id, student_id)
            self.heads.saw(tenant_id, student_id, head.config_sha256)
            if head.archived:
                raise archived(student_id, what)
            state = json.loads(head.state)
            if request_id is not None and await self.store.read_async(self.store.request_applied, head.pk,
                                                                        request_id):
                return assignment_of(state)
            if not head.settled:
                await self.settler.settle(tenant_id, head.pk)
                continue
            engine = await self.engines.get(head.config_sha256, head.pk)
            try:
                decision, new_state = decide(engine, state)
            except StateError as exc:
                raise Conflict(str(exc), code="state-format") from None
            if decision is None:
                return assignment_of(state)
            step = Step(verdicts=[], decisions=[decision], state=new_state)
            at = await self.store.write_async(self.store.commit_tx(head, step, request_id))
            self.heads.drop(tenant_id, student_id)
            if at is not None:
                count_decisions(step)
                self.settler.changed(head.pk)
                if graduates(step):
                    self.student_finished(tenant_id, head.pk, step)
                return replace(decision, created_at=at)
        raise Unavailable("the student changed on every attempt; nothing was written: retry")

    # -- reading the assignment ---------------------------------------------------------------
    async def assignment(self, tenant_id: int, student_id: str, wait_s: float = 0.0
                         ) -> tuple[DecisionRecord, bool]:
        """The decision in force and whether trials still await the teacher; with ``wait_s``, first wait up to
        that long for them to be judged. Read from the decision in force, not the engine state (a planner's
        belief is tens of kB to parse)."""
        decision, pending, _ = await self.assigned(tenant_id, student_id, wait_s)
        return decision, pending

    async def assigned(self, tenant_id: int, student_id: str, wait_s: float = 0.0
                       ) -> tuple[DecisionRecord, bool, Delivery]:
        """``assignment``, with what a rig is told with it (``delivery``), from the same read."""
        record = await self.store.read_async(self.store.get_student, tenant_id, student_id)
        deadline = time.monotonic() + wait_s
        if record.judged < record.trial_count and wait_s > 0:
            pk = (await self.store.head(tenant_id, student_id)).pk
            self.settler.settle(tenant_id, pk)  # this process takes over if the poster's has gone
            while record.judged < record.trial_count and (left := deadline - time.monotonic()) > 0:
                await self.settler.wait_changed(pk, left)
                record = await self.store.read_async(self.store.get_student, tenant_id, student_id)
        return record.assignment, record.judged < record.trial_count, Delivery.of_config(record.config)

    async def delivery(self, tenant_id: int, student_id: str) -> Delivery:
        """What a rig is told with the student's assignments: the levels' task parameters and when an assignment
        applies. From its config, which never changes: read only when this process has never read the student's
        head or no longer has its engine (after a trial post, an override or a block end it has both, so the
        answer to a write needs no read after it)."""
        sha = self.heads.config_of(tenant_id, student_id)
        engine = self.engines.cached(sha) if sha is not None else None
        if engine is not None:
            return engine.delivery
        record = await self.store.read_async(self.store.get_student, tenant_id, student_id)
        return Delivery.of_config(record.config)

