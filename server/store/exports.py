"""What a lab analyses: trials exported with their session and place in it, per student or across a tenant, and
per-session summaries (a part of ``Store``).

A trial's ``trial_index`` is its position among the student's trials of the same ``session_id`` (from 1; the
trials without a session are one group, so a client that sends none gets ``trial_index == seq``). It is not
stored: an export numbers the rows as it reads them in transcript order, and asks the database only where it
starts within a student's transcript (``_Numbering``), so numbering costs one count per session an export
starts in the middle of, never a count per row.
"""

from __future__ import annotations

from collections.abc import Iterator
from datetime import datetime
from typing import Any

from sqlalchemy import Connection, case, func, select

from .core import StoreCore
from .records import ExportedTrial, SessionSummary
from .statements import CURRENT, TRIAL_COLUMNS, D, S, T
from .transcript import MAX_PAGE, TRIAL_BYTES, json_bytes, read_page

_EXPORT_COLUMNS = [T.c.id, S.c.student_id, *TRIAL_COLUMNS, T.c.student_pk]


class Exports(StoreCore):
    def export_pages(self, tenant_id: int, student_id: str | None = None, *, after: int = 0,
                     since: datetime | None = None, page: int = MAX_PAGE, max_bytes: int | None = None
                     ) -> Iterator[list[ExportedTrial]]:
        """Every trial of one student (``student_id``: those after seq ``after``, in transcript order) or of
        every student of the tenant (those after the row id ``after``, received at ``since`` or later, in the
        order they were stored), page by page: each page its own short read, bounded by ``page`` items and
        ``max_bytes`` (``read_page``), so an export holds one page in memory whatever its length.

        The first page is read before the generator is returned, so a missing student raises here rather than
        in the middle of a streamed response.
        """
        pk = None
        if student_id is not None:
            with self.guard(), self.db.read() as conn:
                pk = self.require(conn, tenant_id, student_id).id
        first = self._export_page(tenant_id, pk, after, since, page, max_bytes)

        def pages() -> Iterator[list[ExportedTrial]]:
            numbering = _Numbering(self)
            rows, more = first
            while True:
                yield [numbering.row(r) for r in rows]
                if not more:
                    return
                cursor = rows[-1].seq if pk is not None else rows[-1].id
                rows, more = self._export_page(tenant_id, pk, cursor, since, page, max_bytes)
        return pages()

    def _export_page(self, tenant_id: int, pk: int | None, after: int, since: datetime | None, limit: int,
                     max_bytes: int | None) -> tuple[Any, bool]:
        q = select(*_EXPORT_COLUMNS).join(S, S.c.id == T.c.student_pk)
        if pk is not None:
            q, key = q.where(T.c.student_pk == pk, T.c.seq > after), T.c.seq
        else:
            q, key = q.where(S.c.tenant_id == tenant_id, T.c.id > after), T.c.id
            if since is not None:
                q = q.where(T.c.received_at >= since)
        with self.guard(), self.db.read() as conn:
            return read_page(conn, q, key, limit, max_bytes, json_bytes(self.dialect, T.c.params) + TRIAL_BYTES)

    def sessions_before(self, student_pk: int, session_id: str | None, seq: int) -> int:
        """How many of the student's trials before ``seq`` belong to the session ``session_id``."""
        same = T.c.session_id.is_(None) if session_id is None else T.c.session_id == session_id
        with self.guard(), self.db.read() as conn:
            return conn.execute(select(func.count()).where(T.c.student_pk == student_pk, same, T.c.seq < seq)
                                ).scalar_one()

    def session_summaries(self, tenant_id: int, student_id: str) -> list[SessionSummary]:
        """One summary per session of the student, in the order the sessions began (their first trial)."""
        with self.guard(), self.db.read() as conn:
            pk = self.require(conn, tenant_id, student_id).id
            return _summaries(conn, pk)


def _summaries(conn: Connection, pk: int) -> list[SessionSummary]:
    def total(condition: Any) -> Any:
        return func.coalesce(func.sum(case((condition, 1), else_=0)), 0)

    def count(outcome: str) -> Any:  # a voided trial counts nothing: it is in trials, in none of the outcomes
        return total((T.c.outcome == outcome) & T.c.voided_at.is_(None))

    counted = T.c.verdict == "counted"
    rows = conn.execute(
        select(T.c.session_id, func.count(), count("success"), count("failure"), count("omission"),
               count("abort"), func.min(T.c.level), func.max(T.c.level), func.min(T.c.seq), func.max(T.c.seq),
               func.min(func.coalesce(T.c.started_at, T.c.received_at)),
               func.max(func.coalesce(T.c.ended_at, T.c.started_at, T.c.received_at)),
               total(counted), total(counted & (T.c.outcome == "success")), total(T.c.verdict == "off_level"))
        .where(T.c.student_pk == pk).group_by(T.c.session_id).order_by(func.min(T.c.seq))).all()
    # A decision follows the trial it was made after: the one whose seq is the decision's trial_count.
    made = conn.execute(
        select(T.c.session_id, total(D.c.action != "override"), total(D.c.action == "override"),
               total(D.c.action == "decrement"))
        .join(D, (D.c.student_pk == T.c.student_pk) & (D.c.trial_count == T.c.seq))
        .where(T.c.student_pk == pk, D.c.action != "init", CURRENT).group_by(T.c.session_id)).all()
    decided = {r[0]: (int(r[1]), int(r[2]), int(r[3])) for r in made}
    rigs: dict[str | None, list[str]] = {}
    for session, rig in conn.execute(select(T.c.session_id, T.c.rig_id).distinct()
                                     .where(T.c.student_pk == pk, T.c.rig_id.is_not(None))
                                     .order_by(T.c.rig_id)).all():
        rigs.setdefault(session, []).append(rig)
    out = []
    for r in rows:
        decisions, overrides, decrements = decided.get(r[0], (0, 0, 0))
        out.append(SessionSummary(
            session_id=r[0], trials=r[1], successes=int(r[2]), failures=int(r[3]), omissions=int(r[4]),
            aborts=int(r[5]), level_min=r[6], level_max=r[7], decisions=decisions, overrides=overrides,
            first_seq=r[8], last_seq=r[9], first_trial_at=r[10], last_trial_at=r[11],
            counted=int(r[12]), success_rate=int(r[13]) / int(r[12]) if r[12] else None, off_level=int(r[14]),
            decrements=decrements, rigs=rigs.get(r[0], [])))
    return out


class _Numbering:
    """``trial_index`` for rows read in transcript order per student (a tenant's export interleaves students).

    A student's counters hold while its rows come one seq after another; a row that does not follow the last
    one seen of its student (the export's first of it, past seq 1, or a gap) starts its session's count afresh
    from the database (``sessions_before``). A student read from seq 1 without a gap needs no count at all: a
    session first seen there has no trial before.
    """

    def __init__(self, exports: Exports):
        self.exports = exports
        self.last_seq: dict[int, int] = {}
        self.counts: dict[int, dict[str | None, int]] = {}
        self.from_start: set[int] = set()  # students whose every trial so far was seen

    def row(self, r: Any) -> ExportedTrial:
        pk, seq, session = r.student_pk, r.seq, r.session_id
        counts = self.counts.setdefault(pk, {})
        if seq != self.last_seq.get(pk, 0) + 1:
            counts.clear()
            self.from_start.discard(pk)
        elif seq == 1:
            self.from_start.add(pk)
        self.last_seq[pk] = seq
        if session not in counts:
            counts[session] = 0 if pk in self.from_start else self.exports.sessions_before(pk, session, seq)
        counts[session] += 1
        return ExportedTrial(cursor=r.id, student_id=r.student_id, seq=seq, trial_id=r.trial_id, session_id=session,
                             trial_index=counts[session], level=r.level, difficulty=r.difficulty, outcome=r.outcome,
                             verdict=r.verdict, assigned_level=r.assigned_level, started_at=r.started_at,
                             ended_at=r.ended_at, response_time_s=r.response_time_s, rig_id=r.rig_id,
                             params=r.params, received_at=r.received_at, voided_at=r.voided_at,
                             void_reason=r.void_reason, voided_by=r.voided_by, assignment_seq=r.assignment_seq,
                             assignment_local=r.assignment_local)
