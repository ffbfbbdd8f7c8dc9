"""Cohorts and their priors: create, read, list, archive and unarchive a cohort; its finished students; the
versions of its learned prior (a part of ``Store``).

A cohort's students are ``students`` rows whose ``cohort_id`` names it. Its
prior is append-only: a fit stores version ``n + 1`` under the cohort's row
lock, and ``insert_prior_tx`` can make that conditional on ``n`` still being
the latest, so that workers noticing the same finished student do not both
refit.
"""

from __future__ import annotations

import json
import logging
from typing import TYPE_CHECKING, Any

from sqlalchemy import Connection, Row, func, insert, literal, or_, select, update

from .core import StoreCore
from .errors import Conflict, InvalidInput
from .records import CohortRecord, FinishedStudent, Page, PriorRecord, canonical_json
from .statements import COHORTS, PRIORS, ST, S, insert_ignore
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
        """The cohort's students that graduated or were archived, by id; without ``with_state``, their ids and
        configs only (the refit check's read: a planner's state is tens of kB)."""
        cols = [S.c.student_id, S.c.config, ST.c.state if with_state else literal(""), ST.c.trial_count]
        q = (select(*cols).join(ST, ST.c.student_pk == S.c.id)
             .where(S.c.tenant_id == tenant_id, S.c.cohort_id == cohort_id, FINISHED).order_by(S.c.student_id))
        with self.guard(), self.db.read() as conn:
            self.cohort_row(conn, tenant_id, cohort_id)
            return [FinishedStudent(r[0], r[1], r[2] or "", r[3]) for r in conn.execute(q)]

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


def cohort_record(row: Row) -> CohortRecord:
    return CohortRecord(cohort_id=row.cohort_id, config=row.config, refit_every=row.refit_every,
                        metadata=row.metadata, created_at=row.created_at, archived_at=row.archived_at,
                        unarchived_at=row.unarchived_at, students=row.students, finished=row.finished,
                        prior_version=row.version)


def prior_record(row: Row) -> PriorRecord:
    return PriorRecord(version=row.version, prior=row.prior, fit_on=row.fit_on, fitted_at=row.fitted_at,
                       trigger=row.trigger)
