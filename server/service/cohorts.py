"""Cohorts (a part of ``TeachingService``): students of one line taught one way, and the prior learned from them.

* **put** a cohort: the config part its students share (``SHARED``: the
  curriculum, teacher, estimator, block size, counting rules and ``applies``),
  resolved once; ``refit_every``; metadata. The same body again is a no-op,
  another is 409, as for students.
* **a student in a cohort** (``cohort_student_config``): the cohort's shared
  part fills what the body leaves out, and what it gives must agree (409
  otherwise). When the cohort has a prior and its teacher has a belief a prior
  covers (``prior_params``), the current prior goes into the stored
  ``teacher.params.prior`` and its version into ``prior_version``: the
  student's decisions stay a pure function of its stored config and
  transcript, whatever later refits do.
* **fit** (``fit_cohort``): in the compute pool, read the cohort's finished
  students (graduated, or archived: stopped by the trainer), each one's belief
  at its finish (its first graduation, else its archive: kept by the store, or
  replayed from its transcript, ``fitting.state_at_finish``, and then kept),
  and fit (``fitting.fit``); then store the next version in a short write. The
  fit's CPU is never spent on the event loop, inside a write transaction or in
  the SQLite writer thread. What a fit reads depends on the transcripts alone,
  never on when it runs: a graduate taught on meanwhile is read at its
  graduation.
* **automatic refit** (``student_finished``): after a student's graduation is
  stored (its belief there is kept first, when the graduation was the stored
  step's last decision) or it is archived, a background task refits the cohort's prior when
  ``refit_every`` of its finished students are not in the current version
  yet. It runs after the answer's write and apart from it: a failed fit is
  logged and changes nothing else. Counting against the current version's
  students (not events) makes it catch up after a missed event (a graduation
  recomputed by a void, a process stopped), and the conditional store
  (``insert_prior_tx(conditional=True)``) keeps two workers that notice the
  same graduation from storing two versions.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

from pydantic import ValidationError

from ..store import CohortRecord, Conflict, FinishedStudent, InvalidInput, PriorRecord, Step, Store
from ..store.records import dump_state
from ..teaching.engine import ConfigError, StudentConfig, resolve_config
from ..teaching.priors import Prior
from . import fitting
from .base import ServiceCore
from .engines import Engines

log = logging.getLogger(__name__)
#: The part of a student's config its cohort fixes (every field but the seed).
SHARED = ("curriculum", "teacher", "estimator", "decide_every", "count_omission", "count_abort", "count_late",
          "applies")


@dataclass(frozen=True)
class PriorVersion:
    """A version of a cohort's prior with its summary per parameter (``fitting.summary``)."""

    record: PriorRecord
    summary: dict[str, dict[str, float]]
    broad: float


def shared_part(config: Mapping[str, Any]) -> dict[str, Any]:
    """The ``SHARED`` fields of a resolved config's JSON (those a config leaves out at their default stay out)."""
    return {k: config[k] for k in SHARED if k in config}


def _resolved(config: Mapping[str, Any] | StudentConfig) -> dict[str, Any]:
    try:
        model = config if isinstance(config, StudentConfig) else StudentConfig.model_validate(config)
        return resolve_config(model).model_dump(mode="json")
    except ConfigError as exc:
        raise InvalidInput(str(exc)) from None
    except ValidationError as exc:
        raise InvalidInput("; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors())
                           ) from None


def prior_versions(store: Store, tenant_id: int, cohort_id: str) -> tuple[CohortRecord, list[PriorVersion]]:
    """The cohort and every version of its prior, oldest first, each summarised."""
    cohort = store.get_cohort(tenant_id, cohort_id)
    return cohort, [summarised(cohort, r) for r in store.prior_history(tenant_id, cohort_id)]


def summarised(cohort: CohortRecord, record: PriorRecord) -> PriorVersion:
    """A version of the cohort's prior with its summary (a few milliseconds of draws)."""
    prior = Prior.model_validate(record.prior)
    belief = fitting.belief_of(cohort.config)
    return PriorVersion(record, fitting.summary(prior, belief.prior_bounds()) if belief else {}, prior.broad)


def _read_and_fit(store: Store, engines: Engines, tenant_id: int, cohort_id: str
                  ) -> tuple[fitting.Fit, list[FinishedStudent]]:
    """The fit on the cohort's finished students at their finishes, and those whose state there had to be
    replayed (for the store to keep)."""
    students, replayed = [], []
    for s in store.finished_students(tenant_id, cohort_id):
        if not s.state and fitting.belief_of(s.config) is not None:
            trials, stored = store.transcript(s.pk, s.trials)
            engine = engines.cached(s.config_sha256) or engines.build(s.config_sha256, s.config)
            state = fitting.state_at_finish(engine, trials, stored, s)
            s = replace(s, state=dump_state(state), decision_seq=state["seq"])
            replayed.append(s)
        students.append(s)
    return fitting.fit(students), replayed


class Cohorts(ServiceCore):
    _refits: dict[tuple[int, str], asyncio.Task]  # the refit running per cohort
    _refit_again: set[tuple[int, str]]  # cohorts with a student finished while their refit ran
    _finishing: set[asyncio.Task]  # the reads of finished students' cohorts under way

    async def put_cohort(self, tenant_id: int, cohort_id: str, config: StudentConfig, refit_every: int,
                         metadata: dict[str, Any]) -> tuple[CohortRecord, bool]:
        """Create the cohort, or confirm it (the same body again); ``config``'s seed is not part of it."""
        if "prior" in config.teacher.params:
            raise InvalidInput("teacher.params.prior: a cohort's prior is learned from its students (POST "
                               f"/v1/cohorts/{cohort_id}/prior/fit), not given: leave it out")
        if refit_every < 0:
            raise InvalidInput("refit_every: 0 (refit only when asked) or more")
        resolved = _resolved(config)
        planner = fitting.belief_of(resolved)
        if planner is not None and (why := planner.fit_refusal()):
            raise InvalidInput(why)
        shared = shared_part(resolved)
        return await self.store.write_async(self.store.put_cohort_tx(tenant_id, cohort_id, shared, refit_every,
                                                                     metadata))

    async def archive_cohort(self, tenant_id: int, cohort_id: str, archived: bool = True) -> CohortRecord:
        return await self.store.write_async(self.store.archive_cohort_tx(tenant_id, cohort_id, archived))

    async def cohort_student_config(self, tenant_id: int, student_id: str, cohort_id: str,
                                    given: Mapping[str, Any]) -> tuple[dict[str, Any], int | None]:
        """A new student's resolved config in the cohort, and the version of the cohort's prior it carries.

        ``given``: the config fields the client sent (its JSON), the seed among them; the cohort's shared
        part fills the others. ``Conflict`` (naming the fields) when a given one differs from the cohort's;
        ``NotFound`` when there is no such cohort. (An archived cohort is refused where a new student is stored,
        ``Store.insert_student_tx``: a repeated PUT of one of its students still confirms it.)"""
        cohort = await self.store.read_async(self.store.get_cohort, tenant_id, cohort_id)
        cfg = _resolved({**cohort.config, **given})
        differ = [k for k in SHARED if cfg.get(k) != cohort.config.get(k)]
        if differ:
            raise Conflict(f"student {student_id!r}: its {', '.join(differ)} differ from cohort {cohort_id!r}'s; a "
                           "cohort's students share them: leave them out of the body (GET "
                           f"/v1/cohorts/{cohort_id} shows them), or put the student in no cohort",
                           code="cohort-config")
        current = await self.store.read_async(self.store.current_prior, tenant_id, cohort_id)
        if current is None or fitting.belief_of(cfg) is None:
            return cfg, None
        teacher = {**cfg["teacher"], "params": {**cfg["teacher"]["params"], "prior": current.prior}}
        return _resolved({**cfg, "teacher": teacher}), current.version

    # -- the prior --------------------------------------------------------------------------
    async def fit_cohort(self, tenant_id: int, cohort_id: str, trigger: str, *, conditional: bool = False,
                         after: int | None = None) -> PriorRecord | None:
        """Fit the cohort's prior on its finished students and store it as the next version; ``Conflict`` when
        its teacher has no belief or too few students finished. ``conditional``: store it only if the latest
        version is still ``after`` (else None)."""
        store = self.store
        cohort = await store.read_async(store.get_cohort, tenant_id, cohort_id)
        if fitting.belief_of(cohort.config) is None:
            raise Conflict(f"cohort {cohort_id!r}: teacher {cohort.config['teacher']['name']!r} keeps no belief "
                           "over the student's parameters to learn a prior for; a cohort's prior needs a planner "
                           "(pomcp, pomcp-robust)", code="no-belief")
        try:  # the students' states (tens of kB each) are read, replayed and parsed in the pool, off the event loop
            fit, replayed = await asyncio.wrap_future(self.pool.submit(tenant_id, _read_and_fit, store, self.engines,
                                                                       tenant_id, cohort_id))
        except fitting.CannotFit as exc:
            raise Conflict(f"cohort {cohort_id!r}: {exc}", code="too-few-finished") from None
        if replayed:  # kept, so the next fit reads them at once (a cache: a failure costs that fit a replay only)
            try:
                await store.write_async(store.store_finished_beliefs_tx(replayed))
            except Exception:
                log.exception("keeping the replayed beliefs of finished students failed",
                              extra={"tenant_id": tenant_id, "cohort_id": cohort_id})
        return await store.write_async(store.insert_prior_tx(
            tenant_id, cohort_id, fit.prior.model_dump(mode="json"), fit.fit_on, trigger, after, conditional))

    def student_finished(self, tenant_id: int, pk: int, step: Step | None = None) -> None:
        """Student ``pk`` graduated (by ``step``, stored already) or was archived: in the background, keep its
        belief at the graduation when ``step`` ends with it (``Store.note_graduation_tx``; a fit replays to it
        otherwise), then refit its cohort's prior if that is due. Returns at once; one refit runs per cohort in a
        process (a later call while it runs has it check again once done)."""
        task = asyncio.ensure_future(self._refit_cohort_of(tenant_id, pk, step))
        self._finishing.add(task)  # the loop keeps only a weak reference to a task
        task.add_done_callback(self._finishing.discard)

    async def _refit_cohort_of(self, tenant_id: int, pk: int, step: Step | None = None) -> None:
        store = self.store
        try:
            found = await store.read_async(store.cohort_of, pk)
            last = step.decisions[-1] if step is not None and step.decisions else None
            if found is not None and step is not None and last is not None and last.action == "graduate":
                # The step's teacher state is the belief at the graduation only when no decision followed it.
                await store.write_async(store.note_graduation_tx(pk, last.seq, step.state_text))
        except Exception:
            log.exception("reading a finished student's cohort, or keeping its belief, failed",
                          extra={"student_pk": pk})
            return
        if found is not None:
            self.refit_soon(tenant_id, found[1])

    def refit_soon(self, tenant_id: int, cohort_id: str) -> None:
        """Refit the cohort's prior in the background if it is due (``refit_if_due``); one refit per cohort runs
        in a process, and a call while it runs has it check again once done."""
        key = (tenant_id, cohort_id)
        running = self._refits.get(key)
        if running is not None and not running.done():
            self._refit_again.add(key)
            return
        self._refits[key] = asyncio.ensure_future(self._refits_while_due(*key))

    async def _refits_while_due(self, tenant_id: int, cohort_id: str) -> None:
        key = (tenant_id, cohort_id)
        try:
            while True:
                self._refit_again.discard(key)
                try:
                    await self.refit_if_due(tenant_id, cohort_id)
                except Exception:
                    log.exception("the automatic refit of a cohort's prior failed; the prior stays as it was",
                                  extra={"tenant_id": tenant_id, "cohort_id": cohort_id})
                if key not in self._refit_again:
                    return
        finally:
            self._refits.pop(key, None)

    async def refit_if_due(self, tenant_id: int, cohort_id: str) -> PriorRecord | None:
        """Refit when ``refit_every`` (> 0) of the cohort's finished students are not in its current prior; the
        new version, or None when none was due (or another worker stored one first)."""
        store = self.store
        cohort = await store.read_async(store.get_cohort, tenant_id, cohort_id)
        if cohort.refit_every == 0 or fitting.belief_of(cohort.config) is None:
            return None
        current = await store.read_async(store.current_prior, tenant_id, cohort_id)
        fitted = {s["student_id"] for s in current.fit_on} if current is not None else set()
        finished = await store.read_async(store.finished_students, tenant_id, cohort_id, False)
        new = sum(s.student_id not in fitted for s in finished)
        if new < cohort.refit_every or len(finished) < fitting.MIN_STUDENTS:
            return None
        record = await self.fit_cohort(tenant_id, cohort_id, "auto", conditional=True,
                                       after=current.version if current is not None else None)
        if record is not None:
            log.info("cohort prior refit", extra={"tenant_id": tenant_id, "cohort_id": cohort_id,
                                                  "version": record.version})
        return record

    async def wait_refits(self) -> None:
        """Until the automatic refits started in this process are done (tests; a graceful stop)."""
        while running := [t for t in (*self._finishing, *self._refits.values()) if not t.done()]:
            await asyncio.gather(*running, return_exceptions=True)

    def cancel_refits(self) -> list[asyncio.Task]:
        """Cancel the automatic refits under way (the process stops); the tasks, to await."""
        running = [t for t in (*self._finishing, *self._refits.values()) if not t.done()]
        for t in running:
            t.cancel()
        return running
