"""The roster: every student of a tenant with the flags a person needs, filtered, sorted and paged; the
progress grid; trials to each level. Read by the dashboard's pages and by their ``/v1`` data endpoints alike.

Filtering and sorting run over ``Store.roster`` (one read of every student's
light columns), then only the page's students have their transcripts read
(``Store.histories``): the off-level flag and the grid's cells come from
those. So the flags that need no transcript (idle, stuck, graduated) can be
filtered on across the whole roster; "off-level" is shown per student.
"""

from __future__ import annotations

import math
import statistics
from collections import Counter
from dataclasses import dataclass, field
from datetime import UTC, datetime, timedelta

from ..store import NotFound, Store
from ..store.roster import STUCK_DECISIONS, History, RosterRow

#: "Idle": no trial for this long.
IDLE_AFTER = timedelta(days=1)
#: "Off-level": at least this share of the last ``OFF_LEVEL_WINDOW`` trials ran at another level than assigned.
OFF_LEVEL_SHARE = 0.2
OFF_LEVEL_WINDOW = 50
SORTS = ("id", "progress", "level", "trials", "last_trial", "success", "teacher")
FLAGS = ("idle", "stuck", "graduated", "active")


@dataclass(frozen=True)
class RosterQuery:
    """What a person asked for; every field is a URL query parameter of the page and of ``/v1/roster``."""

    q: str = ""  # a substring of the id or of a metadata value
    teacher: str = ""
    tag: str = ""  # key:value, a metadata entry
    flag: str = ""  # one of FLAGS
    sort: str = "id"
    desc: bool = False
    offset: int = 0
    limit: int = 50
    cohort: str = ""  # only the students of this cohort


@dataclass
class Entry:
    row: RosterRow
    progress: float
    idle: bool
    stuck: bool
    off_level: int = 0  # off-level trials among the last OFF_LEVEL_WINDOW
    recent: int = 0  # trials looked at for off_level
    cells: list[Cell] = field(default_factory=list)

    @property
    def many_off_level(self) -> bool:
        return self.recent > 0 and self.off_level >= OFF_LEVEL_SHARE * self.recent

    @property
    def flags(self) -> list[str]:
        return [name for name, on in (("stuck", self.stuck), ("idle", self.idle),
                                      ("off-level", self.many_off_level)) if on]


@dataclass(frozen=True)
class Cell:
    """A session (or a block of trials) of the progress grid: the level most of its trials ran at (fill), the
    level assigned at its end (edge), and whether a decrement or an override fell in it (was made after one of
    its trials)."""

    first: int  # seq of its first trial
    last: int  # and of its last (a session's trials may be interleaved with another's)
    level: int
    assigned: int
    decrement: bool
    override: bool
    session_id: str | None = None  # a session's cell: its id (None: a block, or the trials without a session)


@dataclass(frozen=True)
class RosterView:
    entries: list[Entry]
    total: int  # students that match
    students: int  # students of the tenant
    query: RosterQuery
    block: int  # trials per grid cell (0: no cells)


def progress(row: RosterRow) -> float:
    """Progress to graduation in [0, 1]: the level over N (or the difficulty over the top), 1 when graduated."""
    if row.graduated:
        return 1.0
    if row.curriculum == "continuous" and row.high:
        return max(0.0, min(1.0, (row.difficulty or 0.0) / row.high))
    return (row.level - 1) / max(1, (row.levels or 1) - 1) if row.levels and row.levels > 1 else 0.0


def entry(row: RosterRow, now: datetime) -> Entry:
    idle = row.last_trial_at is None or now - row.last_trial_at > IDLE_AFTER
    stuck = not row.graduated and row.level_before is not None and row.level <= row.level_before
    return Entry(row, progress(row), idle, stuck)


def _matches(e: Entry, query: RosterQuery) -> bool:
    row = e.row
    if query.q:
        needle = query.q.lower()
        if needle not in row.student_id.lower() and not any(needle in str(v).lower() for v in row.metadata.values()):
            return False
    if query.teacher and row.teacher != query.teacher:
        return False
    if query.cohort and row.cohort != query.cohort:
        return False
    if query.tag:
        key, _, value = query.tag.partition(":")
        if str(row.metadata.get(key, "\0")) != value:
            return False
    return {"": True, "idle": e.idle, "stuck": e.stuck, "graduated": row.graduated,
            "active": not e.idle}.get(query.flag, True)


def _sort_key(query: RosterQuery):
    def missing_last(value):  # None sorts after everything, either way round
        return (value is None) != query.desc, value if value is not None else 0

    keys = {"id": lambda e: e.row.student_id, "progress": lambda e: (e.progress, e.row.trials),
            "level": lambda e: (e.row.level, e.row.difficulty or 0.0), "trials": lambda e: e.row.trials,
            "last_trial": lambda e: missing_last(e.row.last_trial_at),
            "success": lambda e: missing_last(e.row.success), "teacher": lambda e: e.row.teacher}
    return keys[query.sort]


def roster_view(store: Store, tenant_id: int, query: RosterQuery, block: int = 0, now: datetime | None = None
                ) -> RosterView:
    """The page of the roster ``query`` asks for; with ``block``, each entry's progress-grid cells (``cells``: a
    cell per session, or per ``block`` trials for a student whose trials carry none; -1: blocks sized so that
    the longest transcript fills about 40 cells)."""
    now = now or datetime.now(UTC)
    rows = store.roster(tenant_id)
    if block < 0:
        block = block_size(max([1, *(r.trials for r in rows)]))
    entries = [entry(r, now) for r in rows]
    matching = [e for e in entries if _matches(e, query)]
    matching.sort(key=lambda e: e.row.student_id)  # a stable order among equals
    matching.sort(key=_sort_key(query), reverse=query.desc)
    page = matching[query.offset:query.offset + query.limit]
    histories = store.histories(tenant_id, [e.row.pk for e in page])
    for e in page:
        history = histories.get(e.row.pk, History([], []))
        recent = history.trials[-OFF_LEVEL_WINDOW:]
        e.recent = len(recent)
        e.off_level = sum(1 for t in recent if t[4] == "off_level")
        if block:
            e.cells = cells(history, block)
    return RosterView(page, len(matching), len(rows), query, block)


def cells(history: History, block: int) -> list[Cell]:
    """The progress grid's cells of one student: a cell per session, in the order the sessions began, when its
    trials carry session ids (the trials without one are one more, as in ``Store.session_summaries``); a cell
    per ``block`` trials otherwise."""
    trials = history.trials
    groups: dict[str | None, list] = {}
    if any(t[5] is not None for t in trials):
        for t in trials:
            groups.setdefault(t[5], []).append(t)
        chunks = list(groups.values())  # a dict keeps the order its keys came in: the sessions' first trials
    else:
        chunks = [trials[start:start + block] for start in range(0, len(trials), block)]
    where = {t[0]: i for i, chunk in enumerate(chunks) for t in chunk}  # seq -> its cell
    decrement, override = [False] * len(chunks), [False] * len(chunks)
    for _, action, _, trial_count in history.decisions:  # a decision follows the trial it was made after
        i = where.get(trial_count)
        if i is not None:
            decrement[i] |= action == "decrement"
            override[i] |= action == "override"
    out = []
    for i, chunk in enumerate(chunks):
        level = Counter(t[1] for t in chunk).most_common(1)[0][0]
        assigned = next((t[2] for t in reversed(chunk) if t[2] is not None), level)
        out.append(Cell(chunk[0][0], chunk[-1][0], level, assigned, decrement[i], override[i],
                        chunk[0][5] if groups else None))
    return out


def block_size(trials: int, columns: int = 40) -> int:
    """Trials per grid cell so that ``trials`` fit in about ``columns`` cells, rounded to 5, 10, 25, 50..."""
    need = max(1, math.ceil(trials / columns))
    for size in (5, 10, 25, 50, 100, 250, 500, 1000):
        if size >= need:
            return size
    return need


def trials_to_levels(history: History) -> dict[int, int]:
    """Level -> the number of trials after which the student first had it assigned (0: its start level)."""
    reached: dict[int, int] = {}
    for _, _, level, trial_count in history.decisions:
        for lv in range(1, level + 1):
            reached.setdefault(lv, trial_count)
    return reached


@dataclass(frozen=True)
class Compared:
    name: str  # a student's id, or a group's "key: value"
    reached: dict[int, int]  # level -> trials after which it was first assigned (a group's: the median)
    levels: int | None
    graduated: bool  # a group's: all of its students
    students: int = 1  # a group's: how many; reached counts those that reached the level
    group: bool = False


#: At most this many students are read into the groups of a compare (their decisions, not their trials).
MAX_GROUPED = 2000


def compare(store: Store, tenant_id: int, student_ids: list[str]) -> list[Compared]:
    """Trials to each level of these students, in the order given; ``NotFound`` for an id of no student of the
    tenant (as every student read)."""
    rows = {r.student_id: r for r in store.roster(tenant_id, include_archived=True)}
    missing = [s for s in student_ids if s not in rows]
    if missing:
        raise NotFound(f"no student {missing[0]!r}")
    chosen = [rows[s] for s in dict.fromkeys(student_ids)]
    histories = store.histories(tenant_id, [r.pk for r in chosen], with_trials=False)
    return [Compared(r.student_id, trials_to_levels(histories.get(r.pk, History([], []))), r.levels, r.graduated)
            for r in chosen]


def compare_groups(store: Store, tenant_id: int, key: str) -> list[Compared]:
    """Trials to each level per group of students with the same metadata ``key`` (a rig, a line): the median
    over the group's students that reached each level; the first ``MAX_GROUPED`` students with the key."""
    groups: dict[str, list[RosterRow]] = {}
    for row in store.roster(tenant_id):
        if key in row.metadata and sum(map(len, groups.values())) < MAX_GROUPED:
            groups.setdefault(f"{key}: {row.metadata[key]}", []).append(row)
    return _grouped(store, tenant_id, groups)


def compare_cohorts(store: Store, tenant_id: int) -> list[Compared]:
    """``compare_groups`` with a group per cohort (``PUT /v1/cohorts``), named ``cohort <id>``."""
    groups: dict[str, list[RosterRow]] = {}
    for row in store.roster(tenant_id):
        if row.cohort is not None and sum(map(len, groups.values())) < MAX_GROUPED:
            groups.setdefault(f"cohort {row.cohort}", []).append(row)
    return _grouped(store, tenant_id, groups)


def _grouped(store: Store, tenant_id: int, groups: dict[str, list[RosterRow]]) -> list[Compared]:
    histories = store.histories(tenant_id, [r.pk for rows in groups.values() for r in rows], with_trials=False)
    out = []
    for name, rows in sorted(groups.items()):
        reached: dict[int, list[int]] = {}
        for r in rows:
            for level, trials in trials_to_levels(histories.get(r.pk, History([], []))).items():
                reached.setdefault(level, []).append(trials)
        out.append(Compared(name, {lv: int(statistics.median(t)) for lv, t in sorted(reached.items())},
                            max((r.levels or 0 for r in rows), default=None) or None,
                            all(r.graduated for r in rows), len(rows), group=True))
    return out


__all__ = [
    "FLAGS",
    "SORTS",
    "STUCK_DECISIONS",
    "Cell",
    "Compared",
    "Entry",
    "RosterQuery",
    "RosterView",
    "block_size",
    "cells",
    "compare",
    "compare_cohorts",
    "compare_groups",
    "roster_view",
    "trials_to_levels",
]
