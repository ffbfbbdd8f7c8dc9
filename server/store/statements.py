"""The store's statements, built once at import (building a statement costs more than running a cached one).

``Statements`` compiles the ones the trial post runs into ``Prepared`` form for one dialect.
"""

from __future__ import annotations

from typing import cast

from sqlalchemy import String, Table, and_, any_, bindparam, column, func, insert, select, update
from sqlalchemy.dialects import postgresql, sqlite
from sqlalchemy.sql import Select

from .models import Cohort, CohortPrior, Decision, FinishedBelief, Student, StudentState, Tenant, Trial
from .prepared import Prepared

S, ST, T, D, TENANTS = (cast(Table, m.__table__) for m in (Student, StudentState, Trial, Decision, Tenant))
COHORTS, PRIORS, FINISHES = (cast(Table, m.__table__) for m in (Cohort, CohortPrior, FinishedBelief))

#: A decision as stored, in ``DecisionRecord``'s field order.
DECISION_COLUMNS = [D.c.seq, D.c.action, D.c.level, D.c.previous_level, D.c.estimate, D.c.graduated,
                    D.c.trial_count, D.c.reason, D.c.difficulty, D.c.increment, D.c.created_at, D.c.superseded_at,
                    D.c.superseded_by, D.c.recomputed_by]
#: The decisions in force (a correction's superseded ones are history).
CURRENT = D.c.superseded_at.is_(None)
TRIAL_COLUMNS = [T.c.seq, T.c.trial_id, T.c.session_id, T.c.level, T.c.difficulty, T.c.outcome, T.c.verdict,
                 T.c.assigned_level, T.c.started_at, T.c.ended_at, T.c.response_time_s, T.c.rig_id, T.c.params,
                 T.c.received_at, T.c.voided_at, T.c.void_reason, T.c.voided_by, T.c.assignment_seq,
                 T.c.assignment_local]
#: Columns a correction sets later: never in an insert (they start null).
_LATER = {"id", "voided_at", "void_reason", "voided_by", "superseded_at", "superseded_by", "recomputed_by"}
SNAPSHOT_KEYS = ("version", "state", "level", "decision_seq", "trial_count", "graduated", "updated_at")


def student_query(with_state: bool = False):
    """A student with its snapshot's counters and the decision in force (columns prefixed ``a_``)."""
    cols = [S.c.id, S.c.student_id, S.c.config, S.c.config_sha256, S.c.metadata, S.c.created_at,
            S.c.archived_at, S.c.last_archived_at, S.c.unarchived_at, S.c.cohort_id, S.c.prior_version,
            ST.c.version, ST.c.trial_count,
            ST.c.appended, ST.c.decision_seq,
            *(c.label(f"a_{c.name}") for c in DECISION_COLUMNS)]
    if with_state:
        cols.append(ST.c.state)
    return (select(*cols).join(ST, ST.c.student_pk == S.c.id)
            .join(D, and_(D.c.student_pk == S.c.id, D.c.seq == ST.c.decision_seq, CURRENT)))


def _select_student(lock: bool, with_state: bool):
    q = student_query(with_state).where(S.c.tenant_id == bindparam("tenant_id"),
                                        S.c.student_id == bindparam("student_id"))
    return q.with_for_update(of=[ST]) if lock else q


SELECT_STUDENT = {(lock, st): _select_student(lock, st) for lock in (False, True) for st in (False, True)}

#: The write head: what a decision is computed from (read without a lock).
_HEAD = (select(S.c.id, S.c.config_sha256, S.c.archived_at, ST.c.version, ST.c.state, ST.c.trial_count,
                ST.c.appended)
         .join(ST, ST.c.student_pk == S.c.id)
         .where(S.c.tenant_id == bindparam("tenant_id"), S.c.student_id == bindparam("student_id")))
_HEAD_BY_PK = (select(S.c.id, S.c.config_sha256, S.c.archived_at, ST.c.version, ST.c.state, ST.c.trial_count,
                      ST.c.appended)
               .join(ST, ST.c.student_pk == S.c.id).where(S.c.id == bindparam("pk")))
# A student's writes serialise on its snapshot row alone. Never also on its ``students`` row: inserting a trial
# or a decision takes a key-share lock there (the foreign key), and a writer holding the snapshot row would
# wait for it behind one holding ``students`` FOR UPDATE: a deadlock.
_LOCK_HEAD = {rows: (_HEAD.with_for_update(of=[ST]) if rows else _HEAD) for rows in (False, True)}


def _known_trials(dialect: str):
    """The stored (trial id, body hash) among a list of ids, as one statement text whatever the list's length
    (an expanding IN is compiled, and on PostgreSQL planned, afresh for every length). ``ids``: a JSON array
    on SQLite, an array on PostgreSQL."""
    if dialect == "postgresql":
        ids = any_(bindparam("ids", type_=postgresql.ARRAY(String)))
        return select(T.c.trial_id, T.c.body_sha256).where(T.c.student_pk == bindparam("pk"), T.c.trial_id == ids)
    each: Select = select(column("value")).select_from(func.json_each(bindparam("ids", type_=String)))
    return select(T.c.trial_id, T.c.body_sha256).where(T.c.student_pk == bindparam("pk"), T.c.trial_id.in_(each))


_SELECT_KNOWN_TRIAL = select(T.c.trial_id, T.c.body_sha256).where(T.c.student_pk == bindparam("pk"),
                                                                  T.c.trial_id == bindparam("trial_id"))
SELECT_BACKLOG = (select(T.c.seq, T.c.level, T.c.outcome, T.c.block_end, T.c.assignment_seq, T.c.assignment_local,
                         T.c.local_decision_seq, T.c.local_decision_level)
                  .where(T.c.student_pk == bindparam("pk"), T.c.seq > bindparam("after"))
                  .order_by(T.c.seq).limit(bindparam("limit")))
#: A snapshot write that succeeds only from the version it was computed on; with ``appended``, also only on
#: the transcript length it was computed on (trials appended in the same write).
_UPDATE_SNAPSHOT = update(ST).where(ST.c.student_pk == bindparam("pk"), ST.c.version == bindparam("expected"))
_UPDATE_SNAPSHOT_APPENDING = _UPDATE_SNAPSHOT.where(ST.c.appended == bindparam("expected_appended"))
_UPDATE_VERDICT = update(T).where(T.c.student_pk == bindparam("pk"), T.c.seq == bindparam("at"))
_BUMP_APPENDED = update(ST).where(ST.c.student_pk == bindparam("pk"))
#: A decision reopened by trials run under the assignment before it (the engine's rule 7): its new version is
#: stored beside it. ``superseded_by`` stays null (a void's names the voided trial).
_SUPERSEDE_REOPENED = update(D).where(D.c.student_pk == bindparam("pk"), D.c.seq == bindparam("seq"), CURRENT)


def insert_ignore(dialect: str, table):
    """INSERT ... ON CONFLICT DO NOTHING (both backends): a concurrent creator wins, we then read its row."""
    module = postgresql if dialect == "postgresql" else sqlite
    return module.insert(table).on_conflict_do_nothing()


class Statements:
    """The statements of the trial post and of decisions, prepared for one dialect."""

    def __init__(self, dialect, locks_rows: bool):
        self.head_by_pk = Prepared(_HEAD_BY_PK, dialect)
        self.lock_head = Prepared(_LOCK_HEAD[locks_rows], dialect)
        self.known_trial = Prepared(_SELECT_KNOWN_TRIAL, dialect)
        self.insert_trial = Prepared(insert(T), dialect, [c.name for c in T.c if c.name not in _LATER])
        self.insert_decision = Prepared(insert(D), dialect, [c.name for c in D.c if c.name not in _LATER])
        self.update_snapshot = Prepared(_UPDATE_SNAPSHOT, dialect, SNAPSHOT_KEYS)
        self.update_snapshot_appending = Prepared(_UPDATE_SNAPSHOT_APPENDING, dialect, (*SNAPSHOT_KEYS, "appended"))
        self.known_trials = Prepared(_known_trials(dialect.name), dialect)
        self.update_verdict = Prepared(_UPDATE_VERDICT, dialect, ["verdict", "assigned_level"])
        self.bump_appended = Prepared(_BUMP_APPENDED, dialect, ["appended", "updated_at"])
        self.supersede_reopened = Prepared(_SUPERSEDE_REOPENED, dialect, ["superseded_at"])
