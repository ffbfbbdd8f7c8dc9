"""Students: create, read, list, archive and unarchive (a part of ``Store``)."""

from __future__ import annotations

import functools
import json
import logging
from datetime import timedelta
from typing import TYPE_CHECKING, Any

from sqlalchemy import Connection, Row, func, insert, select, update

from ..teaching.engine import DecisionRecord
from .cohorts import note_archive
from .core import StoreCore
from .errors import Conflict, InvalidInput
from .records import Page, StudentRecord, canonical_json, dump_state
from .statements import DECISION_COLUMNS, ST, TENANTS, D, S, insert_ignore, student_query
from .tenants import now
from .transcript import check_limit, decision_row, json_bytes, read_page

if TYPE_CHECKING:
    from .writer import Tx

log = logging.getLogger(__name__)
#: What a student in a list carries besides its JSON columns, about (ids, counters, times, the assignment).
STUDENT_BYTES = 600


@functools.cache
def _inserts(dialect: str) -> tuple[Any, Any, Any]:
    """The three inserts of a new student, built once: values given as parameters reuse the compiled
    statement, where ``.values(...)`` would build (and key) a new statement per student."""
    return insert_ignore(dialect, S).returning(S.c.id), insert(ST), insert(D)


class Students(StoreCore):
    def insert_student_tx(self, tenant_id: int, student_id: str, config: dict[str, Any], config_sha256: str,
                          metadata: dict[str, Any], first: DecisionRecord, state: dict[str, Any],
                          cohort_id: str | None = None, prior_version: int | None = None
                          ) -> Tx[tuple[StudentRecord, bool]]:
        """Create the student with its first decision and state, or confirm it when the stored config (``as_sent``),
        metadata and cohort are the same. The transaction returns (record, created); ``Conflict`` when the student
        exists with another config, metadata or cohort, or is archived, or when its cohort is archived (a new
        student only); ``NotFound`` when the cohort does not exist. ``prior_version``: the version of the cohort's
        prior that ``config`` carries."""
        try:
            metadata = json.loads(canonical_json(metadata))  # strict JSON: a copy, and no NaN
        except (TypeError, ValueError) as exc:
            raise InvalidInput(f"metadata: not strict JSON ({exc})") from None

        def tx(conn: Connection) -> tuple[StudentRecord, bool]:
            existing = self.student_row(conn, tenant_id, student_id)
            if existing is None:
                if cohort_id is not None:
                    self.open_cohort(conn, tenant_id, cohort_id)
                created = now()
                student, snapshot, decision = _inserts(self.dialect)
                pk = conn.execute(student, {"tenant_id": tenant_id, "student_id": student_id, "config": config,
                                            "config_sha256": config_sha256, "metadata": metadata,
                                            "created_at": created, "cohort_id": cohort_id,
                                            "prior_version": prior_version}).scalar()
                if pk is not None:
                    conn.execute(snapshot, {"student_pk": pk, "version": 1, "state": dump_state(state),
                                            "level": first.level, "decision_seq": 0, "trial_count": 0,
                                            "appended": 0, "graduated": False, "updated_at": created})
                    conn.execute(decision, decision_row(pk, first, created))
                    log.info("student created", extra={"tenant_id": tenant_id, "student_id": student_id})
                    return record(self.require(conn, tenant_id, student_id)), True
                existing = self.require(conn, tenant_id, student_id)  # created by a concurrent request
            _confirm_same(existing, student_id, as_sent(config, prior_version), metadata, cohort_id)
            return record(existing), False
        return tx

    def get_student(self, tenant_id: int, student_id: str) -> StudentRecord:
        with self.guard(), self.db.read() as conn:
            return record(self.require(conn, tenant_id, student_id))

    def student_config(self, pk: int) -> dict[str, Any]:
        """A student's stored (resolved) config, by its primary key."""
        with self.guard(), self.db.read() as conn:
            return conn.execute(select(S.c.config).where(S.c.id == pk)).scalar_one()

    def list_students(self, tenant_id: int, *, after: str | None = None, limit: int = 100,
                      include_archived: bool = False, max_bytes: int | None = None, cohort_id: str | None = None
                      ) -> Page[StudentRecord]:
        """Students by id (ascending), of one cohort if given; ``after`` is the last id of the previous page.
        ``limit`` at most and, given ``max_bytes``, ending once their size (metadata, config, assignment) passes
        it (``read_page``)."""
        limit = check_limit(limit)
        where = [S.c.tenant_id == tenant_id]
        if cohort_id is not None:
            where.append(S.c.cohort_id == cohort_id)
        if not include_archived:
            where.append(S.c.archived_at.is_(None))
        size = (json_bytes(self.dialect, S.c.metadata) + json_bytes(self.dialect, S.c.config)
                + json_bytes(self.dialect, D.c.estimate) + STUDENT_BYTES)
        with self.guard(), self.db.read() as conn:
            count = conn.execute(select(func.count()).select_from(S).where(*where)).scalar_one()
            q = student_query().where(*where)
            if after is not None:
                q = q.where(S.c.student_id > after)
            rows, more = read_page(conn, q, S.c.student_id, limit, max_bytes, size)
        items = [record(r) for r in rows]
        return Page(items=items, count=count, next_after=items[-1].student_id if more else None)

    def archive_student(self, tenant_id: int, student_id: str) -> StudentRecord:
        """Archive (idempotent): it stays readable with all its data and takes no more trials."""
        return self.write(self.archive_student_tx(tenant_id, student_id))

    def archive_student_tx(self, tenant_id: int, student_id: str) -> Tx[StudentRecord]:
        def tx(conn: Connection) -> StudentRecord:
            row = self.require(conn, tenant_id, student_id, lock=True)
            if row.archived_at is None:
                at = now()
                conn.execute(update(S).where(S.c.id == row.id).values(archived_at=at, last_archived_at=at,
                                                                      archived_trials=row.appended))
                conn.execute(update(ST).where(ST.c.student_pk == row.id).values(version=ST.c.version + 1))
                if row.cohort_id is not None:
                    note_archive(conn, row, at)
                row = self.require(conn, tenant_id, student_id)
                log.info("student archived", extra={"tenant_id": tenant_id, "student_id": student_id})
            return record(row)
        return tx

    def unarchive_student_tx(self, tenant_id: int, student_id: str) -> Tx[StudentRecord]:
        """Undo an archive (idempotent): it takes trials again; ``last_archived_at`` keeps when it was archived.
        The version moves, as on archiving, so no write computed before it lands after it unseen."""
        def tx(conn: Connection) -> StudentRecord:
            row = self.require(conn, tenant_id, student_id, lock=True)
            if row.archived_at is not None:
                conn.execute(update(S).where(S.c.id == row.id).values(archived_at=None, unarchived_at=now()))
                conn.execute(update(ST).where(ST.c.student_pk == row.id).values(version=ST.c.version + 1))
                row = self.require(conn, tenant_id, student_id)
                log.info("student unarchived", extra={"tenant_id": tenant_id, "student_id": student_id})
            return record(row)
        return tx

    def find_student(self, student_id: str, tenant: str | None = None) -> list[tuple[int, str]]:
        """(tenant id, tenant name) of every student with this id (in ``tenant`` if given)."""
        q = (select(TENANTS.c.id, TENANTS.c.name).join(S, S.c.tenant_id == TENANTS.c.id)
             .where(S.c.student_id == student_id))
        if tenant is not None:
            q = q.where(TENANTS.c.name == tenant)
        with self.guard(), self.db.read() as conn:
            return [(r[0], r[1]) for r in conn.execute(q)]

    def all_students(self, tenant: str | None = None) -> list[tuple[int, str]]:
        """(tenant id, student id) of every student, archived too (in ``tenant`` if given)."""
        q = select(S.c.tenant_id, S.c.student_id).order_by(S.c.tenant_id, S.c.student_id)
        if tenant is not None:
            q = q.join(TENANTS, TENANTS.c.id == S.c.tenant_id).where(TENANTS.c.name == tenant)
        with self.guard(), self.db.read() as conn:
            return [(r[0], r[1]) for r in conn.execute(q)]

    def unsettled(self, idle_s: float | None = None) -> list[tuple[int, int]]:
        """(tenant id, student pk) of every student with trials awaiting the teacher; ``idle_s``: only those whose
        snapshot was last written longer ago than that (work a stopped process left)."""
        q = (select(S.c.tenant_id, S.c.id).join(ST, ST.c.student_pk == S.c.id)
             .where(ST.c.trial_count < ST.c.appended))
        if idle_s is not None:
            q = q.where(ST.c.updated_at < now() - timedelta(seconds=idle_s))
        with self.guard(), self.db.read() as conn:
            return [(r[0], r[1]) for r in conn.execute(q)]


def record(row: Row) -> StudentRecord:
    assignment = DecisionRecord(*(getattr(row, f"a_{c.name}") for c in DECISION_COLUMNS))
    return StudentRecord(student_id=row.student_id, config=row.config, config_sha256=row.config_sha256,
                         metadata=row.metadata, created_at=row.created_at, archived_at=row.archived_at,
                         last_archived_at=row.last_archived_at, unarchived_at=row.unarchived_at,
                         trial_count=row.appended, judged=row.trial_count, version=row.version,
                         assignment=assignment, cohort_id=row.cohort_id, prior_version=row.prior_version)


def as_sent(config: dict[str, Any], prior_version: int | None) -> dict[str, Any]:
    """A stored config as its client sent it: without the cohort's prior that creation put into
    ``teacher.params.prior`` (``prior_version`` set), which a repeated PUT after a refit would not carry again."""
    if prior_version is None:
        return config
    params = {k: v for k, v in config["teacher"]["params"].items() if k != "prior"}
    return {**config, "teacher": {**config["teacher"], "params": params}}


def _confirm_same(row: Row, student_id: str, cfg: dict[str, Any], metadata: dict[str, Any],
                  cohort_id: str | None) -> None:
    if row.archived_at is not None:
        raise Conflict(f"student {student_id!r} is archived; its id cannot be reused", code="archived")
    stored = as_sent(row.config, row.prior_version)
    differ = [k for k in sorted(set(cfg) | set(stored)) if cfg.get(k) != stored.get(k)]
    if metadata != row.metadata:
        differ.append("metadata")
    if cohort_id != row.cohort_id:
        differ.append("cohort")
    if differ:
        raise Conflict(f"student {student_id!r} exists with a different {', '.join(differ)}; a student's config "
                       "is fixed: use a new student id", code="student-exists")
