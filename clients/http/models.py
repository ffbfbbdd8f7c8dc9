"""What the client sends and gets back: typed, frozen, tolerant of fields a newer daemon adds."""

from __future__ import annotations

import dataclasses
import uuid
from dataclasses import dataclass, field
from datetime import datetime
from typing import Any, Generic, Literal, TypeVar

Outcome = Literal["success", "failure", "omission", "abort"]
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

    def to_json(self) -> dict[str, Any]:
        doc: dict[str, Any] = {"trial_id": self.trial_id, "outcome": self.outcome}
        if self.level is not None:
            doc["level"] = self.level
        for name in ("started_at", "ended_at"):
            value = getattr(self, name)
            if value is not None:
                doc[name] = value.isoformat() if isinstance(value, datetime) else value
        for name in ("response_time_s", "rig_id", "params", "difficulty", "session_id"):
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

    @classmethod
    def from_json(cls, doc: dict[str, Any]) -> Decision:
        values = _take(cls, doc)
        values["created_at"] = _time(doc.get("created_at"))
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
    started_at: datetime | None = None
    ended_at: datetime | None = None
    response_time_s: float | None = None
    rig_id: str | None = None
    params: dict[str, Any] | None = None
    difficulty: float | None = None
    session_id: str | None = None

    @classmethod
    def from_json(cls, doc: dict[str, Any]) -> TrialRecord:
        values = _take(cls, doc)
        for name in ("received_at", "started_at", "ended_at"):
            values[name] = _time(doc.get(name))
        return cls(**values)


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
    created_at: datetime | None = None
    archived_at: datetime | None = None

    @classmethod
    def from_json(cls, doc: dict[str, Any]) -> Student:
        values = _take(cls, doc)
        values["assignment"] = Assignment.from_json(doc["assignment"])
        values["created_at"] = _time(doc.get("created_at"))
        values["archived_at"] = _time(doc.get("archived_at"))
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

    @classmethod
    def from_json(cls, doc: dict[str, Any]) -> TrialsPosted:
        return cls(accepted=doc["accepted"], duplicates=doc["duplicates"], counted=doc.get("counted", 0),
                   decisions=[Decision.from_json(d) for d in doc.get("decisions", [])],
                   assignment=Assignment.from_json(doc["assignment"]),
                   decision_pending=bool(doc.get("decision_pending", False)))


@dataclass(frozen=True)
class Page(Generic[T]):
    """One page, oldest first. Pass ``next_after`` as ``after`` for the next one (None: the last page)."""

    items: list[T]
    count: int
    next_after: Any = None
