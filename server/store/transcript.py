"""The transcript: the write head, appends, conditional snapshot writes, pages (a part of ``Store``).

The writes here are the primitives of ``server.service``'s use cases:

* ``append_commit_tx``: new trials, their verdicts, the decisions they made and
  the new snapshot, in one write, only if neither the snapshot's version nor
  the transcript's length moved since the head was read (the common case: a
  post to a student with nothing awaiting the teacher).
* ``append_tx``: make trials durable before the teacher has judged them (their
  verdicts null); positions are taken under the student's lock.
* ``commit_tx``: the teacher's work over stored trials (verdicts, decisions, the
  snapshot), only if the snapshot's version is the one it was computed from.

Pages (``list_trials``, ``list_decisions``, and ``Students.list_students``) are
bounded by count and, given ``max_bytes``, by size (``read_page``).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterator, Sequence
from datetime import datetime
from typing import TYPE_CHECKING, Any

from sqlalchemy import Connection, LargeBinary, Row, Text, cast, func, select
from sqlalchemy.sql import ColumnElement, Select

from .. import metrics
from ..teaching.engine import DecisionRecord
from . import direct
from .core import StoreCore, archived
from .errors import AlreadyStored, Conflict, InvalidInput
from .prepared import driver
from .records import Appended, Head, NewTrial, Page, PendingTrial, Step, TrialRecord
from .statements import CURRENT, DECISION_COLUMNS, SELECT_BACKLOG, TRIAL_COLUMNS, D, T
from .tenants import now

if TYPE_CHECKING:
    from .writer import Tx

MAX_PAGE = 1000
#: What an item of a page carries besides its free-form JSON, about (its fixed fields, as JSON).
TRIAL_BYTES, DECISION_BYTES = 300, 300


class Transcript(StoreCore):
    # -- the write head -------------------------------------------------------------
    async def head(self, tenant_id: int, student_id: str, trial_ids: Sequence[str] = ()) -> Head:
        """The student's head, and which of ``trial_ids`` are stored already, in one statement (``direct``).

        No lock is taken: a decision computed from the head is stored only if the head has not moved
        (``append_commit``, ``commit_tx``). PostgreSQL: on the event loop (``pgasync``). SQLite: on the
        writer's connection, between its writes. A separate reading connection would find its page cache
        dropped after every write (WAL readers drop it whenever the database changed): 87 us a read instead
        of 29 (measured here), where the writer's cache is always warm.
        """
        if self.pg is not None:
            with self.guard():
                found = await self.pg.fetchone(direct.HEAD, {"tenant_id": tenant_id, "student_id": student_id,
                                                             "ids": json.dumps(list(trial_ids))})
            known = found[7] if found is not None else None
        else:
            found = await self.write_async(lambda conn: driver(conn).execute(
                direct.SQLITE_HEAD, (json.dumps(list(trial_ids)), tenant_id, student_id)).fetchone())
            known = json.loads(found[7]) if found is not None else None
        if found is None:
            raise await self.read_async(self.missing_student, tenant_id, student_id)
        return head_from_row(found[:7], dict(known or ()))

    def head_of(self, pk: int) -> Head:
        with self.guard(), self.db.read() as conn:
            return head_from_row(self.sql.head_by_pk.first(conn, {"pk": pk}), {})

    def backlog(self, pk: int, after: int, limit: int) -> list[PendingTrial]:
        """Stored trials after position ``after`` (those awaiting the teacher), oldest first."""
        with self.guard(), self.db.read() as conn:
            rows = conn.execute(SELECT_BACKLOG, {"pk": pk, "after": after, "limit": limit}).all()
        return [PendingTrial(*r) for r in rows]

    def _known(self, conn: Connection, pk: int, trial_ids: Sequence[str]) -> dict[str, str]:
        if len(trial_ids) == 1:
            return dict(self.sql.known_trial.all(conn, {"pk": pk, "trial_id": trial_ids[0]}))
        ids = list(trial_ids) if self.dialect == "postgresql" else json.dumps(list(trial_ids))
        return dict(self.sql.known_trials.all(conn, {"pk": pk, "ids": ids}))

    # -- writes -------------------------------------------------------------------------
    async def append_commit(self, head: Head, trials: Sequence[tuple[NewTrial, str]], block_end: bool, step: Step
                            ) -> datetime | None:
        """``append_commit_tx``, run: on PostgreSQL as one statement (``direct.APPEND_COMMIT``).

        ``AlreadyStored`` (nothing written) when one of the trials' ids is stored already: the head's ``known``
        was not read (a cached head), so the database's unique key is what tells.
        """
        try:
            if self.pg is None:
                return await self.write_async(self.append_commit_tx(head, trials, block_end, step))
            at = now()
            params = direct.append_commit_params(head.pk, head.version, head.appended, trials, block_end,
                                                 step.verdicts, step.decisions, step.state, step.state_text, at,
                                                 step.reopened)
            statement = direct.APPEND_COMMIT if step.reopened is None else direct.APPEND_COMMIT_REOPENING
            with self.guard():
                found = await self.pg.fetchone(statement, params, writes=True)
            return at if found is not None and found[0] else None
        except self.db.dbapi.IntegrityError:
            raise AlreadyStored("a trial id of the batch is stored already") from None

    def append_commit_tx(self, head: Head, trials: Sequence[tuple[NewTrial, str]], block_end: bool,
                         step: Step) -> Tx[datetime | None]:
        """Trials (each with its body's hash) judged by ``step``, stored with it in one write: the time stored
        (the decisions' ``created_at``), or None (nothing written) when the head moved since it was read."""
        def tx(conn: Connection) -> datetime | None:
            at = now()
            appended = head.appended + len(trials)
            if not self._write_snapshot(conn, head, step, at, appended):
                return None
            self.sql.insert_trial.executemany(conn, _trial_rows(head, trials, block_end, step.verdicts, at))
            self._insert_decisions(conn, head.pk, step, at)
            return at
        return tx

    def append_tx(self, tenant_id: int, student_id: str, trials: Sequence[tuple[NewTrial, str]],
                  block_end: bool) -> Tx[Appended]:
        """Store trials not yet judged, after the transcript's end (under the student's lock); repeats of
        stored ids are acknowledged, another body under a stored id is ``Conflict`` (nothing written)."""
        submitted = time.perf_counter()

        def tx(conn: Connection) -> Appended:
            row = self.sql.lock_head.first(conn, {"tenant_id": tenant_id, "student_id": student_id})
            metrics.LOCK_WAIT_SECONDS.observe(time.perf_counter() - submitted)
            if row is None:
                raise self.missing(conn, tenant_id, student_id)
            known = self._known(conn, row[0], [t.trial_id for t, _ in trials])
            head = head_from_row(row, known)
            if head.archived:
                raise archived(student_id, "more trials")
            fresh = new_trials(trials, known)
            if fresh:
                at = now()
                self.sql.insert_trial.executemany(conn, _trial_rows(head, fresh, block_end, None, at))
                self.sql.bump_appended.execute(conn, {"pk": head.pk, "appended": head.appended + len(fresh),
                                                      "updated_at": at}).close()
            return Appended(first_seq=head.appended + 1, count=len(fresh), duplicates=len(trials) - len(fresh),
                            head=head)
        return tx

    def commit_tx(self, head: Head, step: Step, request_id: str | None = None) -> Tx[datetime | None]:
        """The teacher's work over the stored trials after ``head.judged``: their verdicts, the decisions, the
        new snapshot; the time stored, or None (nothing written) when the snapshot moved since ``head`` was
        read."""
        def tx(conn: Connection) -> datetime | None:
            at = now()
            if not self._write_snapshot(conn, head, step, at):
                return None
            if step.verdicts:
                self.sql.update_verdict.executemany(conn, [
                    {"pk": head.pk, "at": head.judged + i + 1, "verdict": v, "assigned_level": level}
                    for i, (v, level) in enumerate(step.verdicts)])
            self._insert_decisions(conn, head.pk, step, at, request_id)
            return at
        return tx

    def _write_snapshot(self, conn: Connection, head: Head, step: Step, at: datetime,
                        appended: int | None = None) -> bool:
        state = step.state
        values = {"pk": head.pk, "expected": head.version, "version": head.version + 1, "state": step.state_text,
                  "level": state["level"], "decision_seq": state["seq"], "trial_count": state["trial_count"],
                  "graduated": state["graduated"], "updated_at": at}
        if appended is None:
            cursor = self.sql.update_snapshot.execute(conn, values)
        else:
            values.update(appended=appended, expected_appended=head.appended)
            cursor = self.sql.update_snapshot_appending.execute(conn, values)
        written = cursor.rowcount == 1
        cursor.close()
        return written

    def _insert_decisions(self, conn: Connection, pk: int, step: Step, at: datetime,
                          request_id: str | None = None) -> None:
        """The step's decisions; the version of one it reopened (the engine's rule 7) superseded first."""
        if step.reopened is not None:
            self.sql.supersede_reopened.execute(conn, {"pk": pk, "seq": step.reopened, "superseded_at": at}).close()
        if step.decisions:
            self.sql.insert_decision.executemany(conn, [decision_row(pk, d, at, request_id) for d in step.decisions])

    # -- reads ------------------------------------------------------------------------------
    def request_applied(self, pk: int, request_id: str) -> bool:
        """Whether a decision with this client request id (an override's, a block end's) is stored."""
        with self.guard(), self.db.read() as conn:
            return conn.execute(select(D.c.seq).where(D.c.student_pk == pk, D.c.request_id == request_id)
                                ).first() is not None

    def judged(self, pk: int, first_seq: int, last_seq: int
               ) -> tuple[list[tuple[str | None, int | None]], list[DecisionRecord]]:
        """The (verdict, assigned level) of trials ``first_seq..last_seq`` and the decisions they made (those
        taken after one of them), for the answer to a post whose trials were judged after they were stored."""
        with self.guard(), self.db.read() as conn:
            verdicts = conn.execute(select(T.c.verdict, T.c.assigned_level).where(
                T.c.student_pk == pk, T.c.seq >= first_seq, T.c.seq <= last_seq).order_by(T.c.seq)).all()
            decisions = conn.execute(select(*DECISION_COLUMNS).where(
                D.c.student_pk == pk, D.c.trial_count >= first_seq, D.c.trial_count <= last_seq,
                D.c.action != "override", CURRENT).order_by(D.c.seq)).all()
        return [(v, a) for v, a in verdicts], [DecisionRecord(*d) for d in decisions]

    def list_trials(self, tenant_id: int, student_id: str, *, after: int = 0, limit: int = 100,
                    max_bytes: int | None = None) -> Page[TrialRecord]:
        """Trials after position ``after``, oldest first: ``limit`` at most, and, given ``max_bytes``, ending
        once their size passes it (``read_page``)."""
        limit = check_limit(limit)
        with self.guard(), self.db.read() as conn:
            row = self.require(conn, tenant_id, student_id)
            q = select(*TRIAL_COLUMNS).where(T.c.student_pk == row.id, T.c.seq > after)
            rows, more = read_page(conn, q, T.c.seq, limit, max_bytes,
                                   json_bytes(self.dialect, T.c.params) + TRIAL_BYTES)
        items = [TrialRecord(*r[:len(TRIAL_COLUMNS)]) for r in rows]
        return Page(items=items, count=row.appended, next_after=items[-1].seq if more else None)

    def list_decisions(self, tenant_id: int, student_id: str, *, after: int = -1, limit: int = 100,
                       max_bytes: int | None = None, superseded: bool = False) -> Page[DecisionRecord]:
        """The current decisions after ``after`` (a seq), as ``list_trials``.

        ``superseded``: every decision stored, those a correction superseded too, in the order they were stored
        (a seq then appears twice: the superseded decision, later its replacement); ``after`` and ``next_after``
        are then the cursor of that order, not a seq.
        """
        limit = check_limit(limit)
        size = json_bytes(self.dialect, D.c.estimate) + DECISION_BYTES
        with self.guard(), self.db.read() as conn:
            row = self.require(conn, tenant_id, student_id)
            if not superseded:
                q = select(*DECISION_COLUMNS).where(D.c.student_pk == row.id, CURRENT, D.c.seq > after)
                rows, more = read_page(conn, q, D.c.seq, limit, max_bytes, size)
                items = [DecisionRecord(*r[:len(DECISION_COLUMNS)]) for r in rows]
                return Page(items=items, count=row.decision_seq + 1, next_after=items[-1].seq if more else None)
            q = select(*DECISION_COLUMNS, D.c.id).where(D.c.student_pk == row.id, D.c.id > after)
            rows, more = read_page(conn, q, D.c.id, limit, max_bytes, size)
            count = conn.execute(select(func.count()).select_from(D).where(D.c.student_pk == row.id)).scalar_one()
        items = [DecisionRecord(*r[:len(DECISION_COLUMNS)]) for r in rows]
        return Page(items=items, count=count, next_after=rows[-1].id if more else None)

    def iter_pages(self, lister: Callable[..., Page], tenant_id: int, student_id: str, after: int,
                   page: int = MAX_PAGE, max_bytes: int | None = None) -> Iterator[list]:
        """Every page after ``after``, each read in its own short transaction (for exports), each bounded by
        ``page`` items and ``max_bytes``, so an export holds one page in memory whatever its length.

        The first page is read before the generator is returned, so a missing
        student raises here rather than in the middle of a streamed response.
        """
        first = lister(tenant_id, student_id, after=after, limit=page, max_bytes=max_bytes)

        def pages():
            current = first
            while True:
                yield current.items
                if current.next_after is None:
                    return
                current = lister(tenant_id, student_id, after=current.next_after, limit=page, max_bytes=max_bytes)
        return pages()

    def transcript(self, pk: int, judged: int) -> tuple[list[Any], list[DecisionRecord]]:
        """The first ``judged`` trials (seq, level, outcome, verdict, assigned_level, block_end, voided_at,
        assignment_seq) and every decision, superseded ones too (by seq, each seq's superseded ones first), for
        replay."""
        with self.guard(), self.db.read() as conn:
            trials = conn.execute(select(T.c.seq, T.c.level, T.c.outcome, T.c.verdict, T.c.assigned_level,
                                         T.c.block_end, T.c.voided_at, T.c.assignment_seq, T.c.assignment_local,
                                         T.c.local_decision_seq, T.c.local_decision_level)
                                  .where(T.c.student_pk == pk, T.c.seq <= judged).order_by(T.c.seq)).all()
            stored = conn.execute(select(*DECISION_COLUMNS).where(D.c.student_pk == pk).order_by(D.c.seq, D.c.id)
                                  ).all()
        return list(trials), [DecisionRecord(*d) for d in stored]


def new_trials(trials: Sequence[tuple[NewTrial, str]], known: dict[str, str]) -> list[tuple[NewTrial, str]]:
    """The trials whose ids are not stored; ``Conflict`` for a stored id with another body."""
    fresh = []
    for trial, digest in trials:
        stored = known.get(trial.trial_id)
        if stored is None:
            fresh.append((trial, digest))
        elif stored != digest:
            raise Conflict(f"trial_id {trial.trial_id!r} is already stored with a different body; a retry must "
                           "resend the same body, a new trial needs a new id", code="trial-id-reused")
    return fresh


def head_from_row(row: Any, known: dict[str, str]) -> Head:
    pk, sha, archived_at, version, state, judged, appended = row
    return Head(pk=pk, config_sha256=sha, archived=archived_at is not None, version=version, state=state,
                judged=judged, appended=appended, known=known)


def _trial_rows(head: Head, trials: Sequence[tuple[NewTrial, str]], block_end: bool,
                verdicts: Sequence[tuple[str, int]] | None, at: datetime) -> list[dict[str, Any]]:
    last = len(trials) - 1
    return [{"student_pk": head.pk, "seq": head.appended + i + 1, "trial_id": t.trial_id, "body_sha256": digest,
             "session_id": t.session_id, "level": t.level, "difficulty": t.difficulty, "outcome": t.outcome,
             "verdict": verdicts[i][0] if verdicts else None, "assigned_level": verdicts[i][1] if verdicts else None,
             "block_end": block_end and i == last, "assignment_seq": t.assignment_seq,
             "assignment_local": t.assignment_local,
             "local_decision_seq": t.local_decision and t.local_decision[0],
             "local_decision_level": t.local_decision and t.local_decision[1],
             "started_at": t.started_at, "ended_at": t.ended_at,
             "response_time_s": t.response_time_s, "rig_id": t.rig_id, "params": t.params, "received_at": at}
            for i, (t, digest) in enumerate(trials)]


def decision_row(pk: int, d: DecisionRecord, at: datetime, request_id: str | None = None) -> dict[str, Any]:
    return {"student_pk": pk, "seq": d.seq, "action": d.action, "level": d.level, "previous_level": d.previous_level,
            "estimate": d.estimate, "graduated": d.graduated, "trial_count": d.trial_count, "reason": d.reason,
            "difficulty": d.difficulty, "increment": d.increment, "request_id": request_id, "created_at": at}


def json_bytes(dialect: str, column: Any) -> ColumnElement[int]:
    """The size of a JSON column's value as stored text, in bytes (0 for NULL), computed by the database."""
    if dialect == "postgresql":
        return func.coalesce(func.octet_length(cast(column, Text)), 0)
    return func.coalesce(func.length(cast(column, LargeBinary)), 0)


def read_page(conn: Connection, q: Select, key: Any, limit: int, max_bytes: int | None, size: ColumnElement[int]
              ) -> tuple[Sequence[Row], bool]:
    """The rows of ``q`` after its cursor, by ``key``: ``limit`` at most and, given ``max_bytes``, only those
    that start within the budget (the row that spends it is the page's last; a page has one row at least); and
    whether more rows follow.

    The budget is applied by the database (a running sum of each row's ``size`` over the ``limit + 1`` next
    rows), so rows past it are never fetched: a page of large rows costs memory for the page only.
    """
    q = q.order_by(key).limit(limit + 1)
    if max_bytes is None:
        rows = conn.execute(q).all()
        return rows[:limit], len(rows) > limit
    inner = q.add_columns(size.label("page_bytes")).subquery()
    ordered = inner.c[key.name]
    before = func.sum(inner.c.page_bytes).over(order_by=ordered) - inner.c.page_bytes
    ranked = select(*inner.c, before.label("page_before"), func.count().over().label("page_rows")).subquery()
    keep = [c for c in ranked.c if c.name not in ("page_bytes", "page_before")]
    rows = conn.execute(select(*keep).where(ranked.c.page_before < max_bytes).order_by(ranked.c[key.name])).all()
    more = len(rows) > limit or (bool(rows) and len(rows) < rows[0].page_rows)
    return rows[:limit], more


def check_limit(limit: int) -> int:
    if not 1 <= limit <= MAX_PAGE:
        raise InvalidInput(f"limit: {limit} is outside 1..{MAX_PAGE}")
    return limit
