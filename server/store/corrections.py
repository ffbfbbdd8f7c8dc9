"""Corrections: void a trial, with its audit trail (a part of ``Store``).

A void never deletes: the trial keeps its row and place in the transcript and
gains ``voided_at`` / ``void_reason`` / ``voided_by`` (verdict ``voided``); the
decisions the corrected transcript recomputes are marked ``superseded_at`` /
``superseded_by`` (the voided trial's id) and their replacements are stored
under the same seqs with ``recomputed_by``. ``void_tx`` writes all of it, with
the new snapshot, in one short transaction under the student's lock, after a
replay computed with no lock held: if the head moved meanwhile by anything but
trials, it writes nothing and the caller replays again (optimistic
concurrency, as ``commit_tx``); trials posted meanwhile go back to the teacher.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime
from typing import TYPE_CHECKING

from sqlalchemy import Connection, and_, insert, select, update

from ..teaching.engine import BLOCK_END, DecisionRecord
from .core import archived
from .records import Head, Step, Voided
from .statements import CURRENT, DECISION_COLUMNS, D, T
from .tenants import now
from .transcript import Transcript, decision_row, head_from_row

if TYPE_CHECKING:
    from .writer import Tx


@dataclass(frozen=True)
class VoidBasis:
    """What a void's replay was computed from, besides its head: the trial's seq, the trials voided already, and
    the last decision in force then."""

    seq: int
    voided: frozenset[int]
    decision_seq: int


@dataclass(frozen=True)
class TrialVoid:
    """Where a trial is in the transcript, and its void if it has one."""

    seq: int
    voided_at: datetime | None
    reason: str | None
    by: str | None


class Corrections(Transcript):
    def trial_void(self, pk: int, trial_id: str) -> TrialVoid | None:
        """The trial with this client id (None: the student has none)."""
        with self.guard(), self.db.read() as conn:
            row = conn.execute(select(T.c.seq, T.c.voided_at, T.c.void_reason, T.c.voided_by)
                               .where(T.c.student_pk == pk, T.c.trial_id == trial_id)).first()
        return None if row is None else TrialVoid(*row)

    def void_of(self, pk: int, trial_id: str) -> Voided:
        """A stored void, answered again: the trial's void and the decisions it superseded and made."""
        with self.guard(), self.db.read() as conn:
            return _voided(conn, pk, trial_id)

    def void_tx(self, tenant_id: int, student_id: str, read: Head, basis: VoidBasis, trial_id: str, reason: str,
                by: str | None, step: Step) -> Tx[Voided | None]:
        """Void trial ``basis.seq`` (``trial_id``), under the student's lock. ``step`` is the replay of the
        corrected transcript of the trials judged at ``read`` (a verdict per trial from the voided one to
        ``read.judged``, the decisions from the first it changes, the new state); every current decision from
        ``step.decisions[0].seq`` on (none changed: from the state's next seq) is superseded.

        The head may have moved since ``read`` by trials alone (posts, settles): the replay still holds for the
        transcript up to ``read.judged``, so it is stored there and the trials after it are handed back to the
        teacher (their verdicts null, the decisions they made superseded), who judges them from the corrected
        state. Anything else that moved it (another void, an override, a block end of its own) and the replay no
        longer holds: None, nothing written. ``Conflict`` when the student was archived meanwhile."""
        first = step.decisions[0].seq if step.decisions else step.state["seq"] + 1

        def tx(conn: Connection) -> Voided | None:
            row = self.sql.lock_head.first(conn, {"tenant_id": tenant_id, "student_id": student_id})
            if row is None:
                raise self.missing(conn, tenant_id, student_id)
            head = head_from_row(row, {})
            if head.archived:
                raise archived(student_id, "corrections")
            if head.version != read.version and not _moved_by_trials_alone(conn, head.pk, read, basis):
                return None
            at = now()
            if not self._write_snapshot(conn, head, step, at):
                return None
            if head.judged > read.judged:  # judged since from the uncorrected state: the teacher judges them again
                conn.execute(update(T).where(T.c.student_pk == head.pk, T.c.seq > read.judged,
                                             T.c.seq <= head.judged).values(verdict=None, assigned_level=None))
            marked = conn.execute(update(T).where(T.c.student_pk == head.pk, T.c.seq == basis.seq,
                                                  T.c.voided_at.is_(None))
                                  .values(voided_at=at, void_reason=reason, voided_by=by)).rowcount
            assert marked == 1, "a trial is voided once: another void fails the checks above"
            self.sql.update_verdict.executemany(conn, [
                {"pk": head.pk, "at": basis.seq + i, "verdict": v, "assigned_level": level}
                for i, (v, level) in enumerate(step.verdicts)])
            conn.execute(update(D).where(D.c.student_pk == head.pk, CURRENT, D.c.seq >= first)
                         .values(superseded_at=at, superseded_by=trial_id))
            if step.decisions:
                conn.execute(insert(D), [{**decision_row(head.pk, d, at), "recomputed_by": trial_id}
                                         for d in step.decisions])
            return _voided(conn, head.pk, trial_id)
        return tx


def _moved_by_trials_alone(conn: Connection, pk: int, read: Head, basis: VoidBasis) -> bool:
    """Whether everything stored since ``read`` (at decision ``basis.decision_seq``) is trials and what they
    decided: no trial voided since, and every decision since taken on trials after ``read.judged`` by the teacher
    (at most at a block end a trial carries), none an override or a block end of its own."""
    voided = conn.execute(select(T.c.seq).where(T.c.student_pk == pk, T.c.voided_at.is_not(None))).scalars().all()
    if set(voided) != basis.voided:
        return False
    since = conn.execute(select(D.c.action, D.c.trial_count, D.c.reason, T.c.block_end)
                         .outerjoin(T, and_(T.c.student_pk == D.c.student_pk, T.c.seq == D.c.trial_count))
                         .where(D.c.student_pk == pk, CURRENT, D.c.seq > basis.decision_seq)).all()
    return all(action != "override" and trial_count > read.judged and (reason is None or (reason == BLOCK_END
               and block_end)) for action, trial_count, reason, block_end in since)


def _voided(conn: Connection, pk: int, trial_id: str) -> Voided:
    trial = conn.execute(select(T.c.seq, T.c.voided_at, T.c.void_reason, T.c.voided_by)
                         .where(T.c.student_pk == pk, T.c.trial_id == trial_id)).one()

    def decisions(column) -> list[DecisionRecord]:
        rows = conn.execute(select(*DECISION_COLUMNS).where(D.c.student_pk == pk, column == trial_id)
                            .order_by(D.c.seq)).all()
        return [DecisionRecord(*r) for r in rows]
    return Voided(trial_id=trial_id, seq=trial.seq, voided_at=trial.voided_at, reason=trial.void_reason,
                  by=trial.voided_by, superseded=decisions(D.c.superseded_by), decisions=decisions(D.c.recomputed_by))
