"""The roster's views as JSON: ``/v1/roster`` (the students page and progress grid), ``/v1/activity``,
``/v1/compare``."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import BaseModel, Field

from ...service.roster import Cell, Compared, Entry, RosterView


class CellPublic(BaseModel):
    """A session of the student's trials, or (a student whose trials carry no `session_id`) a block of `block`
    trials."""

    first: int = Field(description="its first trial (seq)")
    last: int = Field(description="its last trial (seq); a session's trials may be interleaved with another's")
    level: int = Field(description="the level most of its trials ran at")
    assigned: int = Field(description="the level assigned at its end")
    decrement: bool = Field(description="a decrement was made after one of its trials")
    override: bool = Field(description="an override was made after one of its trials")
    session_id: str | None = Field(None, description="the session's id; null: a block of trials, or the trials "
                                   "sent without a session beside sessions")

    @classmethod
    def of(cls, c: Cell) -> CellPublic:
        return cls(first=c.first, last=c.last, level=c.level, assigned=c.assigned, decrement=c.decrement,
                   override=c.override, session_id=c.session_id)


class RosterEntryPublic(BaseModel):
    student_id: str
    cohort: str | None = Field(None, description="the cohort it belongs to")
    metadata: dict[str, Any]
    teacher: str
    level: int
    levels: int | None = Field(description="N of a discrete curriculum")
    difficulty: float | None
    high: float | None = Field(description="the top difficulty of a continuous curriculum")
    graduated: bool
    progress: float = Field(description="progress to graduation, 0 to 1")
    trials: int
    decisions: int
    decision: str = Field(description="the decision in force")
    success: float | None = Field(description="the teacher's success estimate in the decision in force")
    last_trial_at: datetime | None
    flags: list[str] = Field(description="stuck (no higher level than 10 decisions ago), idle (no trial for a "
                             "day), off-level (a fifth or more of the last 50 trials at another level)")
    cells: list[CellPublic] | None = Field(None, description="the progress grid's cells (with "
                                            "`block`): one per session, in the order they began, or per `block` "
                                            "trials for a student whose trials carry no session")

    @classmethod
    def of(cls, e: Entry, with_cells: bool) -> RosterEntryPublic:
        r = e.row
        return cls(student_id=r.student_id, cohort=r.cohort, metadata=r.metadata, teacher=r.teacher, level=r.level,
                   levels=r.levels,
                   difficulty=r.difficulty, high=r.high, graduated=r.graduated, progress=e.progress,
                   trials=r.trials, decisions=r.decisions, decision=r.action, success=r.success,
                   last_trial_at=r.last_trial_at, flags=e.flags,
                   cells=[CellPublic.of(c) for c in e.cells] if with_cells else None)


class RosterPublic(BaseModel):
    items: list[RosterEntryPublic]
    count: int = Field(description="students that match the filters")
    students: int = Field(description="students of the tenant (not archived)")
    offset: int

    @classmethod
    def of(cls, view: RosterView, with_cells: bool) -> RosterPublic:
        return cls(items=[RosterEntryPublic.of(e, with_cells) for e in view.entries], count=view.total,
                   students=view.students, offset=view.query.offset)


class ActivityPublic(BaseModel):
    """Changes whenever anything of the tenant changes: a page polls it and redraws when it does."""

    students: int
    trials: int
    token: str = Field(description="equal while nothing changed")


class ComparedPublic(BaseModel):
    name: str = Field(description="the student's id, or the group's `key: value`")
    group: bool = Field(description="a group of students (`by`), not one")
    students: int = Field(description="1, or the students of the group")
    trials_to_level: dict[str, int] = Field(description="level -> trials after which it was first assigned (a "
                                            "group's: the median over its students that reached the level)")
    levels: int | None
    graduated: bool = Field(description="a group's: every one of its students")

    @classmethod
    def of(cls, c: Compared) -> ComparedPublic:
        return cls(name=c.name, group=c.group, students=c.students, levels=c.levels, graduated=c.graduated,
                   trials_to_level={str(k): v for k, v in c.reached.items()})


class CompareList(BaseModel):
    items: list[ComparedPublic]
