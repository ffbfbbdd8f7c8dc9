"""The trial post, the use case that carries nearly all the load (a part of ``TeachingService``).

1. Read the student's head and which of the batch's ids are stored (no lock),
   unless this process stored that head last (``HeadCache``).
2. If no trial awaits the teacher, the engine works over the new trials from
   that head: here when it is cheap, in the ``ComputePool`` otherwise. If it
   finishes within the wait budget, the trials, their verdicts, the decisions
   and the new snapshot are stored in one write, conditional on the head
   (``Store.append_commit_tx``); a head that moved meanwhile means read again.
3. Otherwise (trials await already, the work outran the wait budget, or the
   head moved: another post or an override came first), the trials are made
   durable first (``Store.append_tx``) and the student is
   settled (``Settler``), using the work under way when the head still allows.
   If that ends within the wait budget the answer is the same as in 2;
   else the answer acknowledges the trials with the assignment that stands and
   ``decision_pending``, and the settle goes on; ``GET .../assignment?wait=S``
   picks the new assignment up.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from datetime import datetime
from typing import Any, NamedTuple

from .. import metrics
from ..store import AlreadyStored, Conflict, Head, InvalidInput, NewTrial, Step, Unavailable, new_trials
from ..store.core import archived
from ..teaching.engine import DecisionRecord, Engine, StateError, TrialObservation, assignment_of
from .base import ServiceCore
from .settle import Hint, count_decisions, graduates, judge

ATTEMPTS = 8  # reads of a head that keeps moving before a decision at the transcript's end is answered 503


class PostedTrial(NamedTuple):
    """What became of one trial of a post: its place, verdict and the assignment it met (a tuple: a post makes
    one per trial, at a fifth of a frozen dataclass's cost)."""

    trial_id: str
    seq: int | None  # None: a duplicate
    level: int  # the grid level it ran at
    outcome: str
    verdict: str | None  # a ``VERDICTS`` word, "duplicate", or None: it awaits the teacher
    assigned_level: int | None


@dataclass(frozen=True)
class TrialsPosted:
    """The answer to a trial post."""

    accepted: int
    duplicates: int
    counted: int
    decisions: list[DecisionRecord]
    assignment: DecisionRecord
    #: The trials are stored, but the teacher had not judged them within the wait budget: ``counted`` and
    #: ``decisions`` say nothing yet, ``assignment`` is the one that stood.
    decision_pending: bool = False
    #: One per trial sent, in the order sent.
    trials: list[PostedTrial] = field(default_factory=list)


class PostTrials(ServiceCore):
    async def post_trials(self, tenant_id: int, student_id: str, trials: Sequence[NewTrial],
                          block_end: bool = False) -> TrialsPosted:
        """Append new trials in order and have the teacher judge them; ``block_end``: the batch ends a block
        (the engine's rule 5)."""
        batch = checked_batch(trials)
        deadline = time.monotonic() + self.wait_s
        ids = [t.trial_id for t, _ in batch]
        cached = self.heads.get(tenant_id, student_id)
        work: asyncio.Future | None = None
        state: dict[str, Any] | str
        while True:
            if cached is not None:  # the head this process stored last: its version is checked on writing
                head, state = cached
            else:
                head = await self.store.head(tenant_id, student_id, ids)
                self.heads.saw(tenant_id, student_id, head.config_sha256)
                state = head.state  # parsed by the work (judge), off the event loop
            if head.archived:
                raise archived(student_id, "more trials")
            engine = await self.engines.get(head.config_sha256, head.pk)
            resolved = resolve_levels(engine, batch)
            fresh = new_trials(resolved, head.known)
            if not fresh:
                return self._repeats(head, trials, resolved)
            if not head.settled:
                break
            work = self.engines.run(tenant_id, engine, head.config_sha256, len(fresh), judge, state,
                                    observations_of(fresh, block_end))
            try:  # (work done here already needs no timer)
                step = work.result() if work.done() else await asyncio.wait_for(
                    asyncio.shield(work), max(0.0, deadline - time.monotonic()))
            except TimeoutError:
                break  # the work goes on; the trials are made durable below
            except StateError as exc:
                raise Conflict(str(exc), code="state-format") from None
            except ValueError as exc:
                raise InvalidInput(str(exc)) from None
            try:
                at = await self.store.append_commit(head, fresh, block_end, step)
            except AlreadyStored:  # a trial id the cached head did not know of: read the head and its ids
                at = None
            if at is not None:
                self.heads.stored(tenant_id, student_id, head, step, head.appended + len(fresh))
                self.settler.changed(head.pk)
                if graduates(step):
                    self.student_finished(tenant_id, head.pk, step)
                return self._applied(step, at, trials, resolved, fresh, head.appended + 1)
            self.heads.drop(tenant_id, student_id)  # stale: the posts that read it would fail their write too
            work = None
            if cached is None:
                # The head moved (another post, an override): store the trials in turn, then judge them.
                metrics.child(metrics.SNAPSHOT_CONFLICTS, "post").inc()
                break
            cached = None
        self.heads.drop(tenant_id, student_id)  # the trials will be appended: a cached head is stale now
        return await self._durable_first(tenant_id, student_id, trials, resolved, block_end, deadline,
                                         head, work, len(fresh))

    async def _durable_first(self, tenant_id: int, student_id: str, trials: Sequence[NewTrial],
                             resolved: list[tuple[NewTrial, str]], block_end: bool, deadline: float,
                             read: Head, work: asyncio.Future | None, computed: int) -> TrialsPosted:
        """Store the trials, then judge them (``Settler``); ``work``: the engine's work under way over the
        ``computed`` trials new to ``read``, used when exactly those were stored, right after ``read``."""
        if work is not None:  # its failure, if it fails, is the settle's to report (or nobody's, if unused)
            work.add_done_callback(lambda f: f.cancelled() or f.exception())
        sent = len(trials)
        appended = await self.store.write_async(self.store.append_tx(tenant_id, student_id, resolved, block_end))
        if not appended.count:
            return self._repeats(appended.head, trials, resolved)
        fresh = new_trials(resolved, appended.head.known)  # what append_tx stored (its checks passed)
        _count(appended.count, sent - appended.count)
        hint = None
        head = appended.head
        if (work is not None and head.settled and head.version == read.version
                and appended.first_seq == read.appended + 1 and appended.count == computed):
            hint = Hint(head=head, count=appended.count, work=work)
        # The trials are stored now: whatever fails from here (the settle, the reads of its result: the database
        # gone again, say) is answered as a decision still pending, never as "nothing was written".
        settle = self.settler.settle(tenant_id, head.pk, hint)
        last = appended.first_seq + appended.count - 1
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(asyncio.shield(settle), max(0.0, deadline - time.monotonic()))
        if settle.done() and settle.exception() is None:
            try:
                verdicts, decisions = await self.store.read_async(self.store.judged, head.pk, appended.first_seq,
                                                                  last)
                now = await self.store.read_async(self.store.head_of, head.pk)
            except Unavailable:
                verdicts = [(None, None)]
            if all(v is not None for v, _ in verdicts):
                return TrialsPosted(accepted=appended.count, duplicates=sent - appended.count,
                                    counted=sum(v == "counted" for v, _ in verdicts), decisions=decisions,
                                    assignment=assignment_of(json.loads(now.state)),
                                    trials=posted(trials, resolved, fresh, appended.first_seq, verdicts))
        metrics.DECISIONS_PENDING.inc()
        return TrialsPosted(accepted=appended.count, duplicates=sent - appended.count, counted=0, decisions=[],
                            assignment=assignment_of(json.loads(head.state)), decision_pending=True,
                            trials=posted(trials, resolved, fresh, appended.first_seq, None))

    def _repeats(self, head: Head, trials: Sequence[NewTrial], resolved: list[tuple[NewTrial, str]]
                 ) -> TrialsPosted:
        _count(0, len(trials))
        return TrialsPosted(0, len(trials), 0, [], assignment_of(json.loads(head.state)),
                            decision_pending=not head.settled, trials=posted(trials, resolved, [], 0, None))

    def _applied(self, step: Step, at: datetime, trials: Sequence[NewTrial], resolved: list[tuple[NewTrial, str]],
                 fresh: list[tuple[NewTrial, str]], first_seq: int) -> TrialsPosted:
        accepted, sent = len(fresh), len(trials)
        _count(accepted, sent - accepted)
        count_decisions(step)
        return TrialsPosted(accepted=accepted, duplicates=sent - accepted,
                            counted=sum(v == "counted" for v, _ in step.verdicts),
                            decisions=[replace(d, created_at=at) for d in step.decisions],
                            assignment=assignment_of(step.state),
                            trials=posted(trials, resolved, fresh, first_seq, step.verdicts))


def posted(sent: Sequence[NewTrial], resolved: list[tuple[NewTrial, str]], fresh: list[tuple[NewTrial, str]],
           first_seq: int, verdicts: Sequence[tuple[str | None, int | None]] | None) -> list[PostedTrial]:
    """Each trial sent, in order, with what became of it: ``fresh`` (stored from ``first_seq`` on) with its
    ``verdicts`` (None: they await the teacher); any other, and a repeat within the batch, a duplicate."""
    if len(fresh) == len(sent):  # the common post: every trial new, in the order sent
        judged = verdicts or [(None, None)] * len(fresh)
        return [PostedTrial(t.trial_id, first_seq + i, t.level or 0, t.outcome, verdict, assigned)
                for i, ((t, _), (verdict, assigned)) in enumerate(zip(fresh, judged, strict=True))]
    new = {t.trial_id: i for i, (t, _) in enumerate(fresh)}
    level = {t.trial_id: t.level for t, _ in resolved}
    out = []
    for t in sent:
        i = new.pop(t.trial_id, None)
        if i is None:
            out.append(PostedTrial(t.trial_id, None, level[t.trial_id] or 0, t.outcome, "duplicate", None))
        else:
            verdict, assigned = verdicts[i] if verdicts else (None, None)
            out.append(PostedTrial(t.trial_id, first_seq + i, fresh[i][0].level or 0, t.outcome, verdict,
                                   assigned))
    return out


def checked_batch(trials: Sequence[NewTrial]) -> list[tuple[NewTrial, str]]:
    """The batch without repeats of a trial id, each with its body's hash (same body: kept once; another
    body: Conflict); refusals name the trial."""
    if not trials:
        raise InvalidInput("trials: send at least one trial")
    seen: dict[str, str] = {}
    out = []
    for i, trial in enumerate(trials):
        if trial.difficulty is not None and not math.isfinite(trial.difficulty):
            raise InvalidInput(f"trials[{i}].difficulty: {trial.difficulty} is not a finite number; report the "
                               "difficulty delivered")
        digest = trial.body_sha256()
        known = seen.get(trial.trial_id)
        if known is None:
            seen[trial.trial_id] = digest
            out.append((trial, digest))
        elif known != digest:
            raise Conflict(f"trials[{i}]: trial_id {trial.trial_id!r} appears twice in this batch with different "
                           "bodies", code="trial-id-reused")
    return out


def resolve_levels(engine: Engine, batch: list[tuple[NewTrial, str]]) -> list[tuple[NewTrial, str]]:
    """Each trial with the grid level it ran at (from its level and/or difficulty); the digest is unchanged
    (it hashes what the client sent). ``InvalidInput`` names the first bad trial, before anything is written."""
    out = []
    for i, (trial, digest) in enumerate(batch):
        try:
            level = engine.trial_level(trial.level, trial.difficulty)
        except ValueError as exc:
            message = str(exc)
            where = f"trials[{i}]." if message.startswith(("level:", "difficulty:")) else f"trials[{i}]: "
            raise InvalidInput(where + message) from None
        out.append((trial if level == trial.level else replace(trial, level=level), digest))
    return out


def observations_of(trials: Sequence[tuple[NewTrial, str]], block_end: bool) -> list[TrialObservation]:
    out = [TrialObservation(t.level, t.outcome, assignment_seq=t.assignment_seq,  # type: ignore[arg-type]
                            assignment_local=t.assignment_local, local_decision=t.local_decision)
           for t, _ in trials]  # (levels resolved)
    if block_end and out:
        out[-1] = out[-1]._replace(block_end=True)
    return out


def _count(accepted: int, duplicates: int) -> None:
    if accepted:
        metrics.child(metrics.TRIALS, "accepted").inc(accepted)
    if duplicates:
        metrics.child(metrics.TRIALS, "duplicate").inc(duplicates)
