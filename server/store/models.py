"""The tables. The transcript (``trials`` plus the override rows of ``decisions``) is the truth;
``student_states`` is a cache of it that ``teachd replay`` can rebuild.

Invariants the store keeps:

* ``trials`` is append-only. Within a student ``seq`` runs 1, 2, 3... in the
  order the trials were applied, and ``trial_id`` (the client's) is unique.
* ``decisions`` is append-only; ``seq`` runs 0 (the first assignment), 1, 2...
  ``trial_count`` is the number of trials in the transcript when it was made.
  A correction (voiding a trial) marks the decisions it recomputes
  ``superseded_at`` / ``superseded_by`` and stores their replacements under
  the same ``seq``: a ``seq`` is unique among the current (not superseded)
  decisions only.
* A voided trial keeps its row and place (``voided_at``, ``void_reason``,
  ``voided_by``; verdict ``voided``); only its void columns are ever set after
  it is judged.
* ``student_states.appended`` is the transcript's length (the last ``seq``);
  ``state`` is the engine state after its first ``trial_count`` trials
  (``trial_count <= appended``). The trials after ``trial_count`` are durable
  and await the teacher: their ``verdict`` and ``assigned_level`` are null
  until the decision over them is stored.
* ``student_states.version`` grows by one with every change to the snapshot
  (a decision, an override, trials judged, archiving); appending trials alone
  does not change it. A decision is stored only if the version it was computed
  from is still the stored one (optimistic concurrency, ``server.service``).
* Nothing is ever deleted: archiving a student sets ``archived_at`` (and
  ``last_archived_at``), unarchiving clears it and sets ``unarchived_at``.
  The same holds for cohorts.
* A student's ``cohort_id`` names a cohort of its tenant (checked when it is
  created; cohorts are never deleted, so no foreign key is needed, and none
  can be added to ``students`` on SQLite without rebuilding the table), and
  ``prior_version`` the version of that cohort's prior its stored config
  carries (null: it started from the flat prior). Both are fixed at creation.
* ``cohort_priors`` is append-only; ``version`` runs 1, 2, 3... per cohort, and
  the highest is the cohort's current prior.
* A student's *finish* is the moment a fit of its cohort reads its belief at: its
  first graduation (the first current decision ``graduate``) when it graduated,
  else its archive, at ``archived_trials`` trials (the transcript's length when
  it was last archived). ``finished_beliefs`` caches the belief there, one row
  per student, valid only for the finish it names by time (``finished_at``: the
  graduate decision's ``created_at`` or ``last_archived_at``); like the
  snapshot, a replay to the finish rebuilds it.

Integer keys are 64-bit on PostgreSQL and SQLite's rowid alias there.
Timestamps are UTC; JSON columns hold strict JSON (no NaN).
"""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import (
    JSON,
    BigInteger,
    Boolean,
    Float,
    ForeignKey,
    Index,
    Integer,
    MetaData,
    String,
    Text,
    UniqueConstraint,
    false,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column

from .types import Id, UTCDateTime

NAMING = {"ix": "ix_%(column_0_label)s", "uq": "uq_%(table_name)s_%(column_0_N_name)s",
          "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s", "pk": "pk_%(table_name)s"}


class Base(DeclarativeBase):
    metadata = MetaData(naming_convention=NAMING)
    type_annotation_map = {dict[str, Any]: JSON, datetime: UTCDateTime}  # noqa: RUF012 - SQLAlchemy's hook


class Tenant(Base):
    __tablename__ = "tenants"

    id: Mapped[int] = mapped_column(Id, primary_key=True)
    name: Mapped[str] = mapped_column(String(64), unique=True)
    created_at: Mapped[datetime]


class ApiKey(Base):
    """A key is ``tdk_<key_id>_<secret>``; only sha256(secret) is stored."""

    __tablename__ = "api_keys"

    id: Mapped[int] = mapped_column(Id, primary_key=True)
    key_id: Mapped[str] = mapped_column(String(32), unique=True)
    tenant_id: Mapped[int] = mapped_column(ForeignKey("tenants.id"), index=True)
    secret_sha256: Mapped[str] = mapped_column(String(64))
    label: Mapped[str | None] = mapped_column(String(128))
    created_at: Mapped[datetime]
    revoked_at: Mapped[datetime | None]
    #: What the key may do: ``read``, ``write`` (and read) or ``admin`` (everything); ``records.SCOPES``.
    scope: Mapped[str] = mapped_column(String(16), server_default="admin")


class Student(Base):
    __tablename__ = "students"
    __table_args__ = (UniqueConstraint("tenant_id", "student_id"),)

    id: Mapped[int] = mapped_column(Id, primary_key=True)
    tenant_id: Mapped[int] = mapped_column(ForeignKey("tenants.id"))
    student_id: Mapped[str] = mapped_column(String(128))
    #: The resolved ``StudentConfig`` (every default explicit).
    config: Mapped[dict[str, Any]]
    config_sha256: Mapped[str] = mapped_column(String(64))
    metadata_: Mapped[dict[str, Any]] = mapped_column("metadata")
    created_at: Mapped[datetime]
    archived_at: Mapped[datetime | None]
    #: The audit of archiving: when it was last archived (kept after an unarchive) and last unarchived.
    last_archived_at: Mapped[datetime | None]
    unarchived_at: Mapped[datetime | None]
    #: The cohort it belongs to (``Cohort.cohort_id``, same tenant) and the version of the cohort's prior its
    #: config carries; both null outside a cohort, ``prior_version`` null before the cohort's first fit.
    cohort_id: Mapped[str | None] = mapped_column(String(128))
    prior_version: Mapped[int | None] = mapped_column(Integer)
    #: The trials in its transcript when it was last archived (kept after an unarchive, as ``last_archived_at``):
    #: where an archived student's finish is (``FinishedBelief``). Null: never archived since migration 0007.
    archived_trials: Mapped[int | None] = mapped_column(Integer)


class Cohort(Base):
    """Students of one line taught one way: the config part they share, and when the prior is refit."""

    __tablename__ = "cohorts"
    __table_args__ = (UniqueConstraint("tenant_id", "cohort_id"),)

    id: Mapped[int] = mapped_column(Id, primary_key=True)
    tenant_id: Mapped[int] = mapped_column(ForeignKey("tenants.id"))
    cohort_id: Mapped[str] = mapped_column(String(128))
    #: The shared part of its students' configs, resolved (curriculum, teacher, estimator, decide_every, the
    #: counting rules, applies): ``service.cohorts.SHARED``.
    config: Mapped[dict[str, Any]]
    #: Refit the prior after every this many newly finished students (0: only when asked).
    refit_every: Mapped[int] = mapped_column(Integer)
    metadata_: Mapped[dict[str, Any]] = mapped_column("metadata")
    created_at: Mapped[datetime]
    archived_at: Mapped[datetime | None]
    unarchived_at: Mapped[datetime | None]


class CohortPrior(Base):
    """One version of a cohort's learned prior, with the data it was fit on."""

    __tablename__ = "cohort_priors"
    __table_args__ = (UniqueConstraint("cohort_pk", "version"),)

    id: Mapped[int] = mapped_column(Id, primary_key=True)
    cohort_pk: Mapped[int] = mapped_column(ForeignKey("cohorts.id"))
    version: Mapped[int] = mapped_column(Integer)
    #: ``teaching.priors.Prior`` as JSON: what a new student's ``teacher.params.prior`` becomes.
    prior: Mapped[dict[str, Any]]
    #: The students it was fit on: ``[{"student_id", "mean": {param: ...}, "sd": {...}}]`` (natural units).
    fit_on: Mapped[list[Any]] = mapped_column(JSON)
    fitted_at: Mapped[datetime]
    #: What asked for it: ``auto`` (a refit after ``refit_every`` finished students), ``api:<key id>``, ``cli``.
    trigger: Mapped[str] = mapped_column(String(128))


class StudentState(Base):
    """The snapshot: one row per student, rewritten (never appended) on every change."""

    __tablename__ = "student_states"

    student_pk: Mapped[int] = mapped_column(ForeignKey("students.id"), primary_key=True)
    version: Mapped[int] = mapped_column(BigInteger)
    #: The engine state as JSON text: stored byte for byte, so replay can compare it exactly.
    state: Mapped[str] = mapped_column(Text)
    level: Mapped[int] = mapped_column(Integer)
    decision_seq: Mapped[int] = mapped_column(Integer)
    #: Trials judged by the teacher: the snapshot is the state after exactly these.
    trial_count: Mapped[int] = mapped_column(Integer)
    #: Trials in the transcript; those after ``trial_count`` await the teacher.
    appended: Mapped[int] = mapped_column(Integer)
    graduated: Mapped[bool] = mapped_column(Boolean)
    updated_at: Mapped[datetime]


class FinishedBelief(Base):
    """A cohort student's engine state at its finish, whose ``teacher`` part is the belief a fit reads: a cache,
    written when the finish is stored (the graduating step's state when the graduation was its last decision; the
    snapshot at an archive with no trial awaiting the teacher) or by the first fit that replays the transcript to
    the finish. Valid only while ``finished_at`` names the student's current finish."""

    __tablename__ = "finished_beliefs"

    student_pk: Mapped[int] = mapped_column(ForeignKey("students.id"), primary_key=True)
    #: ``graduated`` (its first graduation) or ``archived`` (stopped by its trainer before any graduation).
    how: Mapped[str] = mapped_column(String(16))
    #: The trials of its transcript the belief is after, and the decision in force then.
    trial_count: Mapped[int] = mapped_column(Integer)
    decision_seq: Mapped[int] = mapped_column(Integer)
    #: The finish it is for: the graduate decision's ``created_at``, or the archive's ``last_archived_at``.
    finished_at: Mapped[datetime]
    #: An engine state as JSON text (``teacher`` is the belief at the finish; its other fields may be later).
    state: Mapped[str] = mapped_column(Text)


class Trial(Base):
    __tablename__ = "trials"
    __table_args__ = (UniqueConstraint("student_pk", "trial_id"), UniqueConstraint("student_pk", "seq"))

    id: Mapped[int] = mapped_column(Id, primary_key=True)
    student_pk: Mapped[int] = mapped_column(ForeignKey("students.id"))
    seq: Mapped[int] = mapped_column(Integer)
    trial_id: Mapped[str] = mapped_column(String(128))
    #: The client's session (a lab's run of trials) the trial belongs to; null when it sent none.
    session_id: Mapped[str | None] = mapped_column(String(128))
    #: sha256 of the trial's canonical body: a repeated id with another body is refused.
    body_sha256: Mapped[str] = mapped_column(String(64))
    #: The grid level the trial ran at (from ``difficulty`` when only that was reported).
    level: Mapped[int] = mapped_column(Integer)
    #: Continuous curricula: the difficulty exactly as reported (null when only a level was).
    difficulty: Mapped[float | None] = mapped_column(Float)
    outcome: Mapped[str] = mapped_column(String(16))
    #: How the teacher judged it (``VERDICTS``) and the assignment it met; null while it awaits the teacher.
    verdict: Mapped[str | None] = mapped_column(String(16))
    assigned_level: Mapped[int | None] = mapped_column(Integer)
    #: The client marked a block end after this trial (the engine's rule 5).
    block_end: Mapped[bool] = mapped_column(Boolean, server_default=false())
    #: The seq of the assignment the client ran the trial under (the engine's rule 7); null: it did not say.
    assignment_seq: Mapped[int | None] = mapped_column(Integer)
    #: That assignment was decided by the client's own engine (a rig teaching through an outage).
    assignment_local: Mapped[bool] = mapped_column(Boolean, server_default=false())
    #: The client's own engine decided after this trial: that decision's seq and level (null: it did not).
    local_decision_seq: Mapped[int | None] = mapped_column(Integer)
    local_decision_level: Mapped[int | None] = mapped_column(Integer)
    started_at: Mapped[datetime | None]
    ended_at: Mapped[datetime | None]
    response_time_s: Mapped[float | None] = mapped_column(Float)
    rig_id: Mapped[str | None] = mapped_column(String(128))
    params: Mapped[dict[str, Any] | None]
    received_at: Mapped[datetime]
    #: A correction took the trial out of the count: when, why, and by whom.
    voided_at: Mapped[datetime | None]
    void_reason: Mapped[str | None] = mapped_column(Text)
    voided_by: Mapped[str | None] = mapped_column(String(128))


class Decision(Base):
    __tablename__ = "decisions"
    __table_args__ = (UniqueConstraint("student_pk", "request_id"),)

    id: Mapped[int] = mapped_column(Id, primary_key=True)
    student_pk: Mapped[int] = mapped_column(ForeignKey("students.id"))
    seq: Mapped[int] = mapped_column(Integer)
    action: Mapped[str] = mapped_column(String(16))
    level: Mapped[int] = mapped_column(Integer)
    previous_level: Mapped[int] = mapped_column(Integer)
    estimate: Mapped[dict[str, Any]]
    graduated: Mapped[bool] = mapped_column(Boolean)
    trial_count: Mapped[int] = mapped_column(Integer)
    reason: Mapped[str | None] = mapped_column(Text)
    difficulty: Mapped[float | None] = mapped_column(Float)
    increment: Mapped[float | None] = mapped_column(Float)
    #: The client's id of an override request, so a retried override is applied once.
    request_id: Mapped[str | None] = mapped_column(String(128))
    created_at: Mapped[datetime]
    #: A correction recomputed it away (when, and the trial id of the void) or made it (``recomputed_by``).
    superseded_at: Mapped[datetime | None]
    superseded_by: Mapped[str | None] = mapped_column(String(128))
    recomputed_by: Mapped[str | None] = mapped_column(String(128))


Index("ix_students_tenant_archived", Student.tenant_id, Student.archived_at)
Index("ix_students_tenant_cohort", Student.tenant_id, Student.cohort_id)
#: One current decision per seq; superseded ones keep theirs.
CURRENT_DECISION = Decision.__table__.c.superseded_at.is_(None)
Index("uq_decisions_current_seq", Decision.student_pk, Decision.seq, unique=True,
      sqlite_where=CURRENT_DECISION, postgresql_where=CURRENT_DECISION)
Index("ix_trials_student_session", Trial.student_pk, Trial.session_id, Trial.seq)

TABLES = Base.metadata.tables
