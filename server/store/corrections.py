"""Corrections: void a trial, with its audit trail (a part of ``Store``).

A void never deletes: the trial keeps its row and place in the transcript and
gains ``voided_at`` / ``void_reason`` / ``voided_by`` (verdict ``voided``); the
decisions the corrected transcript recomputes are marked ``superseded_at`` /
``superseded_by`` (the voided trial's id) and their replacements are stored
under the same seqs with ``recomputed_by``. ``void_tx`` writes all of it, with
the new snapshot, only if the snapshot's version is the one the replay started
from: the same optimistic concurrency as every other decision (``commit_tx``).
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime
from typing import TYPE_CHECKING

from sqlalchemy import Connection, insert, select, update

from ..teaching.engine import DecisionRecord
from .records import Head, Step, Voided
from .statements import CURRENT, DECISION_COLUMNS, D, T
from .tenants import now
from .transcript import Transcript, decision_row

if TYPE_CHECKING:
    from .writer import Tx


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

    def void_tx(self, head: Head, seq: int, trial_id: str, reason: str, by: str | None, step: Step
                ) -> Tx[Voided | None]:
        """Void trial ``seq`` (``trial_id``) over ``head``: ``step`` is the replay of the corrected transcript from
        that trial on (a verdict per trial ``seq..head.judged``, the decisions from the first recomputed one, the
        new state). Supersedes every current decision from ``step.decisions[0].seq`` on (none recomputed: from the
        state's next seq). None (nothing written) when the snapshot moved since ``head`` was read."""
        first = step.decisions[0].seq if step.decisions else step.state["seq"] + 1

        def tx(conn: Connection) -> Voided | None:
            at = now()
            if not self._write_snapshot(conn, head, step, at):
                return None
            marked = conn.execute(update(T).where(T.c.student_pk == head.pk, T.c.seq == seq, T.c.voided_at.is_(None))
                                  .values(voided_at=at, void_reason=reason, voided_by=by)).rowcount
            assert marked == 1, "a trial is voided once: every void moves the version this write was checked on"
            self.sql.update_verdict.executemany(conn, [
                {"pk": head.pk, "at": seq + i, "verdict": v, "assigned_level": level}
                for i, (v, level) in enumerate(step.verdicts)])
            conn.execute(update(D).where(D.c.student_pk == head.pk, CURRENT, D.c.seq >= first)
                         .values(superseded_at=at, superseded_by=trial_id))
            if step.decisions:
                conn.execute(insert(D), [{**decision_row(head.pk, d, at), "recomputed_by": trial_id}
                                         for d in step.decisions])
            return _voided(conn, head.pk, trial_id)
        return tx


def _voided(conn: Connection, pk: int, trial_id: str) -> Voided:
    trial = conn.execute(select(T.c.seq, T.c.voided_at, T.c.void_reason, T.c.voided_by)
                         .where(T.c.student_pk == pk, T.c.trial_id == trial_id)).one()

    def decisions(column) -> list[DecisionRecord]:
        rows = conn.execute(select(*DECISION_COLUMNS).where(D.c.student_pk == pk, column == trial_id)
                            .order_by(D.c.seq)).all()
        return [DecisionRecord(*r) for r in rows]
    return Voided(trial_id=trial_id, seq=trial.seq, voided_at=trial.voided_at, reason=trial.void_reason,
                  by=trial.voided_by, superseded=decisions(D.c.superseded_by), decisions=decisions(D.c.recomputed_by))
