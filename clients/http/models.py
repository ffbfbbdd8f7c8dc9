"""What the client sends and gets back: typed, frozen, tolerant of fields a newer daemon adds."""

from __future__ import annotations

import dataclasses
import uuid
from dataclasses import dataclass, field
from datetime import datetime
from typing import Any, Generic, Literal, TypeVar

Outcome = Literal["success", "failure", "omission", "abort"]
#: Verdicts of trials stored but not counted: the teacher learnt nothing from them.
REFUSED_VERDICTS = ("off_level", "not_counted")
T = TypeVar("T")


def _take(cls, doc: dict[str, Any]) -> dict[str, Any]:
    names = {f.name for f in dataclasses.fields(cls)}
    return {k: v for k, v in doc.items() if k in names}


def _time(value: str | None) -> datetime | None:
    return None if value is None else datetime.fromisoformat(value)


@dataclass(frozen=True)
class Trial:
    """One trial as run. ``trial_id`` is made (a UUID) when not given, once, so every retry sends the same.

    A continuous curriculum's trial reports the ``difficulty`` delivered (``level=None``, or the level too).
    """

    level: int | None
    outcome: Outcome
    trial_id: str = field(default_factory=lambda: uuid.uuid4().hex)
    started_at: datetime | str | None = None
    ended_at: datetime | str | None = None
    response_time_s: float | None = None
    rig_id: str | None = None
    params: dict[str, Any] | None = None
    difficulty: float | None = None
    session_id: str | None = None
    #: The seq of the assignment the trial ran under; None: the client fills it in from the assignments it was
    #: answered (``TeachdClient``), or the daemon judges the trial against the one in force.
    assignment_seq: int | None = None

    def to_json(self) -> dict[str, Any]:
        doc: dict[str, Any] = {"trial_id": self.trial_id, "outcome": self.outcome}
        if self.level is not None:
            doc["level"] = self.level
        for name in ("started_at", "ended_at"):
            value = getattr(self, name)
            if value is not None:
                doc[name] = value.isoformat() if isinstance(value, datetime) else value
        for name in ("response_time_s", "rig_id", "params", "difficulty", "session_id", "assignment_seq"):
            value = getattr(self, name)
            if value is not None:
                doc[name] = value
        return doc


@dataclass(frozen=True)
class Assignment:
    """The decision in force: run ``level`` next."""

    level: int
    decision: str
    previous_level: int
    estimate: dict[str, Any]
    seq: int
    graduated: bool
    trial_count: int
    reason: str | None = None
    difficulty: float | None = None
    increment: float | None = None
    #: Trials are stored that the teacher has not judged yet: a newer decision may follow.
    decision_pending: bool = False
    #: The task parameters to run ``level`` with (the curriculum's ``params``); None when it gives none.
    params: dict[str, Any] | None = None
    #: When the assignment applies on the rig: ``now``, ``next_trial`` or ``next_session``.
    applies: str = "next_trial"

    @classmethod
    def from_json(cls, doc: dict[str, Any]) -> Assignment:
        return cls(**_take(cls, doc))


@dataclass(frozen=True)
class Decision:
    seq: int
    action: str
    level: int
    previous_level: int
    estimate: dict[str, Any]
    graduated: bool
    trial_count: int
    created_at: datetime | None = None
    reason: str | None = None
    difficulty: float | None = None
    increment: float | None = None
    #: A void recomputed it away (listed with ``superseded=True`` only): when, and the voided trial's id.
    superseded_at: datetime | None = None
    superseded_by: str | None = None
    recomputed_by: str | None = None

    @classmethod
    def from_json(cls, doc: dict[str, Any]) -> Decision:
        values = _take(cls, doc)
        values["created_at"] = _time(doc.get("created_at"))
        values["superseded_at"] = _time(doc.get("superseded_at"))
        return cls(**values)


@dataclass(frozen=True)
class TrialRecord:
    """A stored trial: what was sent, plus its place and verdict in the transcript."""

    seq: int
    trial_id: str
    level: int
    outcome: str
    verdict: str | None  # None while the trial awaits the teacher
    assigned_level: int | None
    received_at: datetime | None = None
    reason: str | None = None  # why it did not count (None: it counted, or awaits the teacher)
    started_at: datetime | None = None
    ended_at: datetime | None = None
    response_time_s: float | None = None
    rig_id: str | None = None
    params: dict[str, Any] | None = None
    difficulty: float | None = None
    session_id: str | None = None
    voided_at: datetime | None = None  # a void took it out of the count (verdict "voided")
    void_reason: str | None = None
    voided_by: str | None = None
    assignment_seq: int | None = None  # the assignment the client said it ran under (None: it did not say)
    assignment_local: bool = False  # that assignment was the client's own engine's

    @classmethod
    def from_json(cls, doc: dict[str, Any]) -> TrialRecord:
        values = _take(cls, doc)
        for name in ("received_at", "started_at", "ended_at", "voided_at"):
            values[name] = _time(doc.get(name))
        return cls(**values)


@dataclass(frozen=True)
class TrialVerdict:
    """What became of one posted trial: ``verdict`` counted, off_level, not_counted, duplicate (the id was
    stored already), or None while it awaits the teacher; ``reason`` says why it did not count."""

    trial_id: str
    seq: int | None
    verdict: str | None
    level: int | None = None
    assigned_level: int | None = None
    reason: str | None = None

    @classmethod
    def from_json(cls, doc: dict[str, Any]) -> TrialVerdict:
        return cls(**_take(cls, doc))


@dataclass(frozen=True)
class Student:
    student_id: str
    curriculum: dict[str, Any]
    teacher: dict[str, Any]
    estimator: dict[str, Any] | None
    decide_every: int
    seed: int
    metadata: dict[str, Any]
    config_sha256: str
    archived: bool
    trial_count: int
    version: int
    assignment: Assignment
    count_omission: bool = False
    count_abort: bool = False
    applies: str = "next_trial"
    created_at: datetime | None = None
    archived_at: datetime | None = None
    last_archived_at: datetime | None = None
    unarchived_at: datetime | None = None
    #: The cohort it belongs to (None: none), and the version of the cohort's prior it started from (None: the
    #: teacher's flat prior).
    cohort: str | None = None
    prior_version: int | None = None

    @classmethod
    def from_json(cls, doc: dict[str, Any]) -> Student:
        values = _take(cls, doc)
        values["assignment"] = Assignment.from_json(doc["assignment"])
        for name in ("created_at", "archived_at", "last_archived_at", "unarchived_at"):
            values[name] = _time(doc.get(name))
        return cls(**values)


@dataclass(frozen=True)
class TrialsPosted:
    accepted: int
    duplicates: int
    counted: int
    decisions: list[Decision]
    assignment: Assignment
    #: The server answered before the teacher had judged these trials (its wait budget ran out): ``counted``
    #: and ``decisions`` say nothing yet. The clients then wait for the assignment (``wait_pending_s``) and
    #: put it here, with the decisions made since in ``decisions``; still True if it did not come in time.
    decision_pending: bool = False
    #: Each trial's verdict, in the order sent (the clients fill in those of a pending decision once it came).
    trials: list[TrialVerdict] = field(default_factory=list)

    @classmethod
    def from_json(cls, doc: dict[str, Any]) -> TrialsPosted:
        return cls(accepted=doc["accepted"], duplicates=doc["duplicates"], counted=doc.get("counted", 0),
                   decisions=[Decision.from_json(d) for d in doc.get("decisions", [])],
                   assignment=Assignment.from_json(doc["assignment"]),
                   decision_pending=bool(doc.get("decision_pending", False)),
                   trials=[TrialVerdict.from_json(t) for t in doc.get("trials", [])])

    def not_counted(self) -> list[TrialVerdict]:
        """The trials recorded but not counted (off_level, not_counted), with their reasons."""
        return [t for t in self.trials if t.verdict in REFUSED_VERDICTS]


@dataclass(frozen=True)
class Voided:
    """A void: the trial, when, why and by whom; the decisions it superseded and those recomputed in their
    place; the assignment after it."""

    trial_id: str
    seq: int
    voided_at: datetime | None
    reason: str
    by: str | None
    superseded: list[Decision]
    decisions: list[Decision]
    assignment: Assignment

    @classmethod
    def from_json(cls, doc: dict[str, Any]) -> Voided:
        void = doc["void"]
        return cls(trial_id=void["trial_id"], seq=void["seq"], voided_at=_time(void.get("voided_at")),
                   reason=void["reason"], by=void.get("by"),
                   superseded=[Decision.from_json(d) for d in doc.get("superseded", [])],
                   decisions=[Decision.from_json(d) for d in doc.get("decisions", [])],
                   assignment=Assignment.from_json(doc["assignment"]))


@dataclass(frozen=True)
class Cohort:
    """A cohort: the config its students share, when its prior is refit, its students counted (``finished``:
    graduated or archived, what a fit reads) and its current prior's version (None: never fit)."""

    cohort_id: str
    curriculum: dict[str, Any]
    teacher: dict[str, Any]
    estimator: dict[str, Any] | None
    decide_every: int
    refit_every: int
    metadata: dict[str, Any]
    archived: bool
    students: int
    finished: int
    prior_version: int | None
    count_omission: bool = False
    count_abort: bool = False
    count_late: bool = False
    applies: str = "next_trial"
    created_at: datetime | None = None
    archived_at: datetime | None = None
    unarchived_at: datetime | None = None

    @classmethod
    def from_json(cls, doc: dict[str, Any]) -> Cohort:
        values = _take(cls, doc)
        for name in ("created_at", "archived_at", "unarchived_at"):
            values[name] = _time(doc.get(name))
        return cls(**values)


@dataclass(frozen=True)
class PriorVersion:
    """One version of a cohort's prior: when and what fit it (``trigger``: auto, api:<key id>, cli), on how many
    students, and per parameter (natural units) the population's mean, sd, q05 and q95."""

    version: int
    fitted_at: datetime | None
    trigger: str
    students: int
    broad: float
    summary: dict[str, dict[str, float]]

    @classmethod
    def from_json(cls, doc: dict[str, Any]) -> PriorVersion:
        values = _take(cls, doc)
        values["fitted_at"] = _time(doc.get("fitted_at"))
        return cls(**values)


@dataclass(frozen=True)
class FitOn:
    """A student a prior was fit on: its posterior mean and sd per parameter, read after ``trials`` trials of its
    transcript; ``finished``: the moment that was (``graduated``: its first graduation, ``archived``: its archive;
    None from a daemon that does not say), and ``decision_seq`` the decision in force then."""

    student_id: str
    mean: dict[str, float]
    sd: dict[str, float]
    trials: int | None = None
    finished: str | None = None
    decision_seq: int | None = None

    @classmethod
    def from_json(cls, doc: dict[str, Any]) -> FitOn:
        return cls(**_take(cls, doc))


@dataclass(frozen=True)
class CohortPrior:
    """A cohort's learned prior: the ``current`` version (None: never fit), the ``prior`` itself as a student's
    ``teacher.params.prior`` carries it, the students it was fit on, and every version (``history``)."""

    cohort_id: str
    current: PriorVersion | None
    prior: dict[str, Any] | None
    fit_on: list[FitOn]
    history: list[PriorVersion]

    @classmethod
    def from_json(cls, doc: dict[str, Any]) -> CohortPrior:
        current = doc.get("current")
        return cls(cohort_id=doc["cohort_id"], current=PriorVersion.from_json(current) if current else None,
                   prior=doc.get("prior"), fit_on=[FitOn.from_json(f) for f in doc.get("fit_on", [])],
                   history=[PriorVersion.from_json(v) for v in doc.get("history", [])])


@dataclass(frozen=True)
class Page(Generic[T]):
    """One page, oldest first. Pass ``next_after`` as ``after`` for the next one (None: the last page)."""

    items: list[T]
    count: int
    next_after: Any = None
