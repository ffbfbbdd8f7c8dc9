"""Cohorts and their priors: create, read, list, archive and unarchive a cohort; its finished students; the
versions of its learned prior (a part of ``Store``).

A cohort's students are ``students`` rows whose ``cohort_id`` names it. Its
prior is append-only: a fit stores version ``n + 1`` under the cohort's row
lock, and ``insert_prior_tx`` can make that conditional on ``n`` still being
the latest, so that workers noticing the same finished student do not both
refit.

A fit reads each finished student's belief at its *finish* (``models``: its
first graduation, else its archive), never as it stands now, so a prior is a
pure function of the transcripts whenever the fit runs. ``finished_students``
says where each finish is and gives the belief there when ``finished_beliefs``
holds it for that finish (``note_archive``, ``note_graduation_tx``,
``store_finished_beliefs_tx`` write it); the use case replays the others.
"""

from __future__ import annotations

import json
import logging
from typing import TYPE_CHECKING, Any

from sqlalchemy import Connection, Row, func, insert, or_, select, update

from .core import StoreCore
from .errors import Conflict, InvalidInput
from .records import CohortRecord, FinishedStudent, Page, PriorRecord, canonical_json
from .statements import COHORTS, CURRENT, FINISHES, PRIORS, ST, D, S, insert_ignore
from .tenants import now
from .transcript import check_limit

if TYPE_CHECKING:
    from .writer import Tx

log = logging.getLogger(__name__)
#: A student that finished: it graduated, or its trainer stopped it (archived).
FINISHED = or_(ST.c.graduated.is_(True), S.c.archived_at.is_not(None))


def _cohort_query():
    """A cohort with its students counted, those finished, and its current prior's version."""
    mine = (S.c.tenant_id == COHORTS.c.tenant_id) & (S.c.cohort_id == COHORTS.c.cohort_id)
    students = select(func.count()).select_from(S).where(mine).scalar_subquery()
    finished = (select(func.count()).select_from(S).join(ST, ST.c.student_pk == S.c.id).where(mine, FINISHED)
                .scalar_subquery())
    version = select(func.max(PRIORS.c.version)).where(PRIORS.c.cohort_pk == COHORTS.c.id).scalar_subquery()
    return select(COHORTS, students.label("students"), finished.label("finished"), version.label("version"))


class Cohorts(StoreCore):
    def put_cohort_tx(self, tenant_id: int, cohort_id: str, config: dict[str, Any], refit_every: int,
                      metadata: dict[str, Any]) -> Tx[tuple[CohortRecord, bool]]:
        """Create the cohort, or confirm it when its stored config, ``refit_every`` and metadata are the same;
        the transaction returns (record, created). ``Conflict`` when it exists otherwise, or is archived."""
        try:
            metadata = json.loads(canonical_json(metadata))  # strict JSON: a copy, and no NaN
        except (TypeError, ValueError) as exc:
            raise InvalidInput(f"metadata: not strict JSON ({exc})") from None

        def tx(conn: Connection) -> tuple[CohortRecord, bool]:
            pk = conn.execute(insert_ignore(self.dialect, COHORTS).returning(COHORTS.c.id), {
                "tenant_id": tenant_id, "cohort_id": cohort_id, "config": config, "refit_every": refit_every,
                "metadata": metadata, "created_at": now()}).scalar()
            row = self._cohort(conn, tenant_id, cohort_id)
            if pk is not None:
                log.info("cohort created", extra={"tenant_id": tenant_id, "cohort_id": cohort_id})
                return cohort_record(row), True
            if row.archived_at is not None:
                raise Conflict(f"cohort {cohort_id!r} is archived; unarchive it with POST "
                               f"/v1/cohorts/{cohort_id}/unarchive, or use a new cohort id", code="archived")
            differ = [name for name, value in (("config", config), ("refit_every", refit_every),
                                               ("metadata", metadata)) if getattr(row, name) != value]
            if differ:
                raise Conflict(f"cohort {cohort_id!r} exists with a different {', '.join(differ)}; a cohort's "
                               "shared config is fixed: use a new cohort id", code="cohort-exists")
            return cohort_record(row), False
        return tx

    def _cohort(self, conn: Connection, tenant_id: int, cohort_id: str) -> Row:
        self.cohort_row(conn, tenant_id, cohort_id)  # NotFound, saying how to create it
        q = _cohort_query().where(COHORTS.c.tenant_id == tenant_id, COHORTS.c.cohort_id == cohort_id)
        return conn.execute(q).one()

    def get_cohort(self, tenant_id: int, cohort_id: str) -> CohortRecord:
        with self.guard(), self.db.read() as conn:
            return cohort_record(self._cohort(conn, tenant_id, cohort_id))

    def list_cohorts(self, tenant_id: int, *, after: str | None = None, limit: int = 100,
                     include_archived: bool = False) -> Page[CohortRecord]:
        """Cohorts by id (ascending); ``after`` is the last id of the previous page."""
        limit = check_limit(limit)
        where = [COHORTS.c.tenant_id == tenant_id]
        if not include_archived:
            where.append(COHORTS.c.archived_at.is_(None))
        with self.guard(), self.db.read() as conn:
            count = conn.execute(select(func.count()).select_from(COHORTS).where(*where)).scalar_one()
            q = _cohort_query().where(*where)
            if after is not None:
                q = q.where(COHORTS.c.cohort_id > after)
            rows = conn.execute(q.order_by(COHORTS.c.cohort_id).limit(limit + 1)).all()
        items = [cohort_record(r) for r in rows[:limit]]
        return Page(items=items, count=count, next_after=items[-1].cohort_id if len(rows) > limit else None)

    def archive_cohort_tx(self, tenant_id: int, cohort_id: str, archived: bool = True) -> Tx[CohortRecord]:
        """Archive (idempotent): the cohort and its students stay readable, its prior can still be fit, and it
        takes no new students. ``archived`` False: undo it (idempotent too)."""
        def tx(conn: Connection) -> CohortRecord:
            row = self.cohort_row(conn, tenant_id, cohort_id, lock=True)
            if (row.archived_at is None) == archived:
                at = now()
                values = {"archived_at": at} if archived else {"archived_at": None, "unarchived_at": at}
                conn.execute(update(COHORTS).where(COHORTS.c.id == row.id).values(**values))
                log.info("cohort archived" if archived else "cohort unarchived",
                         extra={"tenant_id": tenant_id, "cohort_id": cohort_id})
            return cohort_record(self._cohort(conn, tenant_id, cohort_id))
        return tx

    # -- the prior ------------------------------------------------------------------------
    def current_prior(self, tenant_id: int, cohort_id: str) -> PriorRecord | None:
        """The cohort's latest prior (None: never fit); ``NotFound`` for no such cohort."""
        with self.guard(), self.db.read() as conn:
            pk = self.cohort_row(conn, tenant_id, cohort_id).id
            row = conn.execute(select(PRIORS).where(PRIORS.c.cohort_pk == pk)
                               .order_by(PRIORS.c.version.desc()).limit(1)).first()
        return None if row is None else prior_record(row)

    def prior_history(self, tenant_id: int, cohort_id: str) -> list[PriorRecord]:
        """Every version of the cohort's prior, oldest first."""
        with self.guard(), self.db.read() as conn:
            pk = self.cohort_row(conn, tenant_id, cohort_id).id
            rows = conn.execute(select(PRIORS).where(PRIORS.c.cohort_pk == pk).order_by(PRIORS.c.version)).all()
        return [prior_record(r) for r in rows]

    def finished_students(self, tenant_id: int, cohort_id: str, with_state: bool = True) -> list[FinishedStudent]:
        """The cohort's students that graduated or were archived, by id, each with its finish (``models``: where
        its belief is read) and, when ``finished_beliefs`` holds it for that finish, the state there (else
        ``state`` is "": replay the transcript to ``trials``). Without ``with_state``, their ids and configs only
        (the refit check's read: a planner's state is tens of kB)."""
        cols = [S.c.id, S.c.student_id, S.c.config, S.c.config_sha256, S.c.last_archived_at, S.c.archived_trials,
                ST.c.graduated, ST.c.trial_count, ST.c.appended]
        q = (select(*cols).join(ST, ST.c.student_pk == S.c.id)
             .where(S.c.tenant_id == tenant_id, S.c.cohort_id == cohort_id, FINISHED).order_by(S.c.student_id))
        with self.guard(), self.db.read() as conn:
            self.cohort_row(conn, tenant_id, cohort_id)
            rows = conn.execute(q).all()
            if not with_state:
                return [FinishedStudent(r.student_id, r.config, "", r.trial_count) for r in rows]
            pks = [r.id for r in rows]
            graduations: dict[int, Row] = {}
            for g in conn.execute(select(D.c.student_pk, D.c.seq, D.c.trial_count, D.c.created_at)
                                  .where(D.c.student_pk.in_(pks), D.c.action == "graduate", CURRENT)
                                  .order_by(D.c.student_pk, D.c.seq)):
                graduations.setdefault(g.student_pk, g)
            cached = {c.student_pk: c for c in conn.execute(select(FINISHES).where(FINISHES.c.student_pk.in_(pks)))}
        out = []
        for r in rows:
            grad = graduations.get(r.id)
            if grad is not None:
                how, trials, seq, at = "graduated", grad.trial_count, grad.seq, grad.created_at
            elif r.graduated:  # graduated by no current decision (cannot be stored today): read it where it stands
                how, trials, seq, at = "graduated", r.trial_count, None, None
            else:  # archived before any graduation; before migration 0007 its whole transcript (none since)
                how, seq, at = "archived", None, r.last_archived_at
                trials = r.archived_trials if r.archived_trials is not None else r.appended
            c = cached.get(r.id)
            if c is not None and at is not None and (c.how, c.trial_count, c.finished_at) == (how, trials, at):
                state, seq = c.state, c.decision_seq
            else:
                state = ""
            out.append(FinishedStudent(r.student_id, r.config, state, trials, pk=r.id, config_sha256=r.config_sha256,
                                       how=how, decision_seq=seq, finished_at=at))
        return out

    def store_finished_beliefs_tx(self, students: list[FinishedStudent]) -> Tx[None]:
        """Cache each student's state at its finish (a fit replayed its transcript there): ``finished_beliefs``."""
        def tx(conn: Connection) -> None:
            for s in students:
                if s.finished_at is None or s.decision_seq is None or not s.state:
                    continue
                _keep_finish(conn, s.pk, s.how, s.trials, s.decision_seq, s.finished_at, s.state)
        return tx

    def note_graduation_tx(self, pk: int, seq: int, state: str) -> Tx[bool]:
        """Cache ``state`` as student ``pk``'s belief at its graduation, decision ``seq``, if that is its first
        current graduation as the teacher made it (not one a void recomputed: the state is the live step's), and
        the cache does not hold it already. Whether it wrote."""
        def tx(conn: Connection) -> bool:
            first = conn.execute(select(D.c.seq, D.c.trial_count, D.c.created_at, D.c.recomputed_by)
                                 .where(D.c.student_pk == pk, D.c.action == "graduate", CURRENT)
                                 .order_by(D.c.seq).limit(1)).first()
            if first is None or first.seq != seq or first.recomputed_by is not None:
                return False
            held = conn.execute(select(FINISHES.c.how, FINISHES.c.finished_at).where(FINISHES.c.student_pk == pk)
                                ).first()
            if held is not None and (held.how, held.finished_at) == ("graduated", first.created_at):
                return False
            _keep_finish(conn, pk, "graduated", first.trial_count, seq, first.created_at, state)
            return True
        return tx

    def cohort_of(self, pk: int) -> tuple[int, str] | None:
        """(tenant id, cohort id) of student ``pk``; None outside a cohort."""
        with self.guard(), self.db.read() as conn:
            row = conn.execute(select(S.c.tenant_id, S.c.cohort_id).where(S.c.id == pk)).first()
        return None if row is None or row.cohort_id is None else (row.tenant_id, row.cohort_id)

    def insert_prior_tx(self, tenant_id: int, cohort_id: str, prior: dict[str, Any], fit_on: list[dict[str, Any]],
                        trigger: str, after: int | None = None, conditional: bool = False
                        ) -> Tx[PriorRecord | None]:
        """Store the next version of the cohort's prior; ``conditional``: only if the latest is still ``after``
        (None: none yet), else nothing is written and the transaction returns None."""
        def tx(conn: Connection) -> PriorRecord | None:
            pk = self.cohort_row(conn, tenant_id, cohort_id, lock=True).id
            latest = conn.execute(select(func.max(PRIORS.c.version)).where(PRIORS.c.cohort_pk == pk)).scalar()
            if conditional and latest != after:
                return None
            version = (latest or 0) + 1
            conn.execute(insert(PRIORS).values(cohort_pk=pk, version=version, prior=prior, fit_on=fit_on,
                                               fitted_at=now(), trigger=trigger))
            row = conn.execute(select(PRIORS).where(PRIORS.c.cohort_pk == pk, PRIORS.c.version == version)).one()
            log.info("cohort prior fit", extra={"tenant_id": tenant_id, "cohort_id": cohort_id, "version": version,
                                                "students": len(fit_on), "trigger": trigger})
            return prior_record(row)
        return tx


def note_archive(conn: Connection, row: Row, at: Any) -> None:
    """In the archive's transaction (student ``row``, ``student_query``'s, read before it): a student archived
    before any graduation finishes here, at the transcript's length; its snapshot is the belief there when no trial
    awaits the teacher (else a fit replays to it). A graduate's finish stays its graduation."""
    if row.a_graduated:
        return
    if row.trial_count == row.appended:
        state = conn.execute(select(ST.c.state).where(ST.c.student_pk == row.id)).scalar_one()
        _keep_finish(conn, row.id, "archived", row.appended, row.decision_seq, at, state)
    else:
        conn.execute(FINISHES.delete().where(FINISHES.c.student_pk == row.id))


def _keep_finish(conn: Connection, pk: int, how: str, trial_count: int, decision_seq: int, finished_at: Any,
                 state: str) -> None:
    """``finished_beliefs``' one row for student ``pk``: its state at this finish, in place of any earlier."""
    conn.execute(FINISHES.delete().where(FINISHES.c.student_pk == pk))
    conn.execute(insert(FINISHES).values(student_pk=pk, how=how, trial_count=trial_count, decision_seq=decision_seq,
                                         finished_at=finished_at, state=state))


def cohort_record(row: Row) -> CohortRecord:
    return CohortRecord(cohort_id=row.cohort_id, config=row.config, refit_every=row.refit_every,
                        metadata=row.metadata, created_at=row.created_at, archived_at=row.archived_at,
                        unarchived_at=row.unarchived_at, students=row.students, finished=row.finished,
                        prior_version=row.version)


def prior_record(row: Row) -> PriorRecord:
    return PriorRecord(version=row.version, prior=row.prior, fit_on=row.fit_on, fitted_at=row.fitted_at,
                       trigger=row.trigger)
