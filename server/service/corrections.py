"""Corrections (a part of ``TeachingService``): void a wrongly entered trial; unarchive a student.

A void takes one trial out of the count and recomputes what followed it, as
the daemon would have decided had the trial never counted:

1. Read the head (no lock) and find the trial; an unknown id is 404, an
   archived student 409. A trial voided already answers its void again when
   the reason is the same (a retry), and 409 when it is another.
2. A trial still awaiting the teacher is judged first (``Settler``).
3. Replay the corrected transcript of the trials judged at that head
   (``Replay.replayed``: the one replay ``teachd replay`` checks with) in the
   compute pool, no lock held.
4. The decisions up to the voided trial come out as stored (replay is a pure
   function of the transcript; a difference there means the stored history
   does not replay, and nothing is written). From the first decision after it
   that the replay makes otherwise, the stored ones are superseded and the
   replayed ones stored under their seqs, with the new snapshot and the
   verdicts of the trials from the voided one on, in one short write under
   the student's lock (``Store.void_tx``). Trials posted and judged meanwhile
   do not invalidate the replay (it holds for the transcript up to the head it
   read): they go back to the teacher, who judges them from the corrected
   snapshot, so a void is never starved by a stream of posts. Anything else
   that moved the head (another void, an override, a block end of its own)
   sends it back to 1.

So a void keeps the post's guarantees: per student, the stored decisions are
those of a serial replay of the transcript, and every acknowledged trial stays.
"""

from __future__ import annotations

import asyncio
import json
import logging

from ..store import Conflict, InvalidInput, NotFound, Step, StudentRecord, Unavailable, VoidBasis, Voided
from ..teaching.engine import DecisionRecord
from .replay import Replay, differing

log = logging.getLogger(__name__)
#: Replays before a void is answered 503: only a head moved by something other than trials (another void, an
#: override, a block end of its own) sends a void back to replay.
VOID_ATTEMPTS = 8


class Corrections(Replay):
    async def void_trial(self, tenant_id: int, student_id: str, trial_id: str, reason: str, by: str | None
                         ) -> tuple[Voided, DecisionRecord, bool]:
        """Void the trial; (the void, the assignment in force after it, whether trials await the teacher)."""
        if not reason.strip():
            raise InvalidInput("reason: say why the trial is voided (it is kept, for the record)")
        store = self.store
        for _ in range(VOID_ATTEMPTS):
            head = await store.head(tenant_id, student_id)
            self.heads.saw(tenant_id, student_id, head.config_sha256)
            if head.archived:
                raise Conflict(f"student {student_id!r} is archived: unarchive it (POST /v1/students/{student_id}"
                               "/unarchive) to correct its transcript", code="archived")
            trial = await store.read_async(store.trial_void, head.pk, trial_id)
            if trial is None:
                raise NotFound(f"student {student_id!r} has no trial {trial_id!r}")
            if trial.voided_at is not None:
                if trial.reason != reason:
                    raise Conflict(f"trial {trial_id!r} was voided already, at {trial.voided_at.isoformat()}, "
                                   f"because {trial.reason!r}; a trial is voided once", code="already-voided")
                return await self._answer(tenant_id, student_id, await store.read_async(store.void_of, head.pk,
                                                                                        trial_id))
            if trial.seq > head.judged:  # it awaits the teacher: judged first, then corrected
                await self.settler.settle(tenant_id, head.pk)
                continue
            trials, stored = await store.read_async(store.transcript, head.pk, head.judged)
            basis = VoidBasis(seq=trial.seq, voided=frozenset(t.seq for t in trials if t.voided_at is not None),
                              decision_seq=json.loads(head.state)["seq"])
            stored = [d for d in stored if d.seq <= basis.decision_seq or d.superseded_at is not None]
            decisions, verdicts, state = await self.replayed(tenant_id, head.config_sha256, head.pk, trials, stored,
                                                             void=trial.seq)
            first = _first_recomputed([d for d in stored if d.superseded_at is None], decisions, trial.seq)
            step = Step(verdicts=[(v.verdict, v.assigned_level) for v in verdicts[trial.seq - 1:]],
                        decisions=decisions[first:], state=state)
            voided = await store.write_async(store.void_tx(tenant_id, student_id, head, basis, trial_id, reason,
                                                           by, step))
            self.heads.drop(tenant_id, student_id)
            if voided is not None:
                self.settler.changed(head.pk)
                # The trials after the replay's end, judged from the corrected state; answered within the wait
                # budget, as a post is (else the answer says decision_pending).
                await asyncio.wait([self.settler.settle(tenant_id, head.pk)], timeout=self.wait_s)
                log.info("trial voided", extra={"tenant_id": tenant_id, "student_id": student_id,
                                                "trial_id": trial_id, "superseded": len(voided.superseded)})
                return await self._answer(tenant_id, student_id, voided)
        raise Unavailable("the student changed on every attempt; nothing was written: retry")

    async def _answer(self, tenant_id: int, student_id: str, voided: Voided) -> tuple[Voided, DecisionRecord, bool]:
        record = await self.store.read_async(self.store.get_student, tenant_id, student_id)
        return voided, record.assignment, record.judged < record.trial_count

    async def unarchive_student(self, tenant_id: int, student_id: str) -> StudentRecord:
        """Undo an archive (idempotent): the student takes trials again, its data as it was."""
        record = await self.store.write_async(self.store.unarchive_student_tx(tenant_id, student_id))
        self.heads.drop(tenant_id, student_id)
        return record


def _first_recomputed(stored: list[DecisionRecord], replayed: list[DecisionRecord], seq: int) -> int:
    """The index of the first decision a void of trial ``seq`` changes: the first after the trial that the replay
    makes otherwise (the ones before it stand; a trial that counted nothing may change nothing). ``Conflict`` when
    a decision before the trial does not replay as stored (the history is not this engine's)."""
    for i, (s, r) in enumerate(zip(stored, replayed, strict=False)):
        if not differing(s, r):
            continue
        if s.trial_count >= seq:
            return i
        raise Conflict(f"decision {s.seq} does not replay as stored, so the decisions after the trial cannot "
                       "be recomputed: run `teachd replay` on the student; nothing was written",
                       code="replay-mismatch")
    return min(len(stored), len(replayed))
