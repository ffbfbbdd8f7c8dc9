"""Reads over many students of a tenant at once, for the dashboard and its ``/v1`` data endpoints (a part of
``Store``).

``roster`` is one statement over the tenant's students: the light columns of
each (no config, no state), the time of its last trial and the level it had
``STUCK_DECISIONS`` decisions ago, each an indexed lookup per student, so
10,000 students are read in one pass. ``histories`` reads the trials'
levels (and sessions) and the decisions of a page of students (tens), what the progress grid
and the flags that need a transcript are drawn from. ``activity`` is the
cheap aggregate a page polls to know whether anything changed.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from functools import cached_property
from typing import Any

from sqlalchemy import Text, and_, cast, func, select
from sqlalchemy.orm import aliased

from .core import StoreCore
from .statements import CURRENT, ST, D, S, T

#: "Stuck": the level in force is no higher than it was this many decisions ago.
STUCK_DECISIONS = 10


@dataclass(frozen=True)
class RosterRow:
    """One student as the roster (the dashboard's students page) lists it."""

    pk: int
    student_id: str
    metadata_json: str  # decoded when asked (``metadata``): most rows of a roster are never shown
    teacher: str
    curriculum: str  # discrete | continuous
    levels: int | None  # N of a discrete curriculum
    high: float | None  # the top difficulty of a continuous one
    level: int
    difficulty: float | None
    graduated: bool
    trials: int
    decisions: int
    action: str  # the decision in force
    success: float | None  # the teacher's success estimate in the decision in force
    last_trial_at: datetime | None
    level_before: int | None  # the level STUCK_DECISIONS decisions ago (None: fewer decisions)
    archived: bool
    cohort: str | None = None  # the cohort it belongs to

    @cached_property
    def metadata(self) -> dict[str, Any]:
        return json.loads(self.metadata_json) if self.metadata_json else {}


@dataclass(frozen=True)
class History:
    """A student's trials (seq, level run, level assigned, outcome, verdict, session_id) and decisions (seq,
    action, level, trial_count), oldest first."""

    trials: list[tuple[int, int, int | None, str, str | None, str | None]]
    decisions: list[tuple[int, str, int, int]]


class Roster(StoreCore):
    def roster(self, tenant_id: int, include_archived: bool = False) -> list[RosterRow]:
        """Every student of the tenant (not archived unless asked), by id."""
        last, before = aliased(T), aliased(D)
        cfg = S.c.config
        q = (select(S.c.id, S.c.student_id, cast(S.c.metadata, Text), cfg[("teacher", "name")].as_string(),
                    cfg[("curriculum", "kind")].as_string(), cfg[("curriculum", "levels")].as_integer(),
                    cfg[("curriculum", "high")].as_float(), D.c.level, D.c.difficulty, D.c.graduated,
                    ST.c.appended, ST.c.decision_seq, D.c.action, D.c.estimate["success"].as_float(),
                    func.coalesce(last.c.ended_at, last.c.received_at), before.c.level,
                    S.c.archived_at.is_not(None), S.c.cohort_id)
             .join(ST, ST.c.student_pk == S.c.id)
             .join(D, and_(D.c.student_pk == S.c.id, D.c.seq == ST.c.decision_seq, CURRENT))
             .outerjoin(last, and_(last.c.student_pk == S.c.id, last.c.seq == ST.c.appended))
             .outerjoin(before, and_(before.c.student_pk == S.c.id, before.c.superseded_at.is_(None),
                                     before.c.seq == ST.c.decision_seq - STUCK_DECISIONS))
             .where(S.c.tenant_id == tenant_id).order_by(S.c.student_id))
        if not include_archived:
            q = q.where(S.c.archived_at.is_(None))
        with self.guard(), self.db.read() as conn:
            rows = conn.execute(q).all()
        return [RosterRow(r[0], r[1], r[2] or "", r[3] or "?", r[4] or "discrete", r[5], r[6], r[7], r[8], r[9],
                          r[10], r[11] + 1, r[12], r[13], _aware(r[14]), r[15], bool(r[16]), r[17]) for r in rows]

    def histories(self, tenant_id: int, pks: Sequence[int], with_trials: bool = True) -> dict[int, History]:
        """The trials' levels (unless not ``with_trials``) and the decisions of these students (by primary key)
        that belong to the tenant."""
        pks = list(pks)
        if not pks:
            return {}
        mine = select(S.c.id).where(S.c.tenant_id == tenant_id, S.c.id.in_(pks)).scalar_subquery()
        with self.guard(), self.db.read() as conn:
            trials = [] if not with_trials else conn.execute(
                select(T.c.student_pk, T.c.seq, T.c.level, T.c.assigned_level, T.c.outcome, T.c.verdict,
                       T.c.session_id)
                .where(T.c.student_pk.in_(mine)).order_by(T.c.student_pk, T.c.seq)).all()
            decisions = conn.execute(select(D.c.student_pk, D.c.seq, D.c.action, D.c.level, D.c.trial_count)
                                     .where(D.c.student_pk.in_(mine), CURRENT)  # a void's superseded: history
                                     .order_by(D.c.student_pk, D.c.seq)).all()
        out: dict[int, History] = {}
        for t in trials:
            out.setdefault(t[0], History([], [])).trials.append((t[1], t[2], t[3], t[4], t[5], t[6]))
        for d in decisions:
            out.setdefault(d[0], History([], [])).decisions.append((d[1], d[2], d[3], d[4]))
        return out

    def activity(self, tenant_id: int) -> tuple[int, int, int]:
        """(students, trials, snapshot versions) summed over the tenant: any trial, decision, override, new
        student or archive changes it."""
        q = (select(func.count(), func.coalesce(func.sum(ST.c.appended), 0), func.coalesce(func.sum(ST.c.version), 0))
             .select_from(S).join(ST, ST.c.student_pk == S.c.id).where(S.c.tenant_id == tenant_id))
        with self.guard(), self.db.read() as conn:
            n, trials, versions = conn.execute(q).one()
        return int(n), int(trials), int(versions)


def _aware(value: Any) -> datetime | None:
    """``coalesce`` loses the column type (and SQLite its zone): restore the UTC datetime."""
    if value is None:
        return None
    if isinstance(value, str):
        value = datetime.fromisoformat(value)
    return value.replace(tzinfo=UTC) if value.tzinfo is None else value.astimezone(UTC)
