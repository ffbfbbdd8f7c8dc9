"""What the store takes and returns: plain frozen dataclasses, never live ORM rows.

A record returned by the store never changes afterwards (it is a copy), so
callers may cache or share it across threads.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from datetime import datetime
from functools import cached_property
from typing import Any, Generic, TypeVar

from ..teaching.engine import DecisionRecord
from ..teaching.records import TrialObservation, local_decision

T = TypeVar("T")


def canonical_json(value: Any) -> str:
    """One text per JSON value (sorted keys, no spaces): for hashes and exact comparisons."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"), ensure_ascii=False, allow_nan=False)


def dump_state(state: dict[str, Any]) -> str:
    """An engine state as stored: JSON text, byte for byte what replay compares."""
    return _DUMP_STATE(state)


#: ``json.dumps(state, separators=(",", ":"))`` without building an encoder per call.
_DUMP_STATE = json.JSONEncoder(separators=(",", ":")).encode


def sha256_of(value: Any) -> str:
    return hashlib.sha256(canonical_json(value).encode()).hexdigest()


#: A key's scopes, each allowing what the ones before it allow: ``read`` sees, ``write`` also posts trials and
#: overrides, ``admin`` also archives (and is what every key made before scopes existed has).
SCOPES = ("read", "write", "admin")


@dataclass(frozen=True)
class Principal:
    """Who a request acts for: a tenant, through one key (None in --dev mode), with the key's scope."""

    tenant_id: int
    tenant: str
    key_id: str | None = None
    scope: str = "admin"

    def allows(self, needed: str) -> bool:
        return SCOPES.index(self.scope) >= SCOPES.index(needed)


@dataclass(frozen=True)
class KeyInfo:
    key_id: str
    tenant: str
    label: str | None
    created_at: datetime
    revoked_at: datetime | None
    scope: str = "admin"


@dataclass(frozen=True)
class CreatedKey:
    key: str  # shown once, never stored
    info: KeyInfo


@dataclass(frozen=True)
class NewTrial:
    """A trial as a client reports it. ``outcome`` is one of ``engine.OUTCOMES``.

    ``level`` and/or ``difficulty`` (continuous curricula: the difficulty
    delivered): the store resolves them to the grid level (``Engine.trial_level``).
    """

    trial_id: str
    level: int | None
    outcome: str
    started_at: datetime | None = None
    ended_at: datetime | None = None
    response_time_s: float | None = None
    rig_id: str | None = None
    params: dict[str, Any] | None = None
    difficulty: float | None = None
    session_id: str | None = None
    #: The seq of the assignment the trial ran under (the engine's rule 7); None: judged against the one in force.
    assignment_seq: int | None = None
    #: The assignment was the client's own engine's; and the decision (seq, level) that engine made after this
    #: trial (``judging``).
    assignment_local: bool = False
    local_decision: tuple[int, int] | None = None

    @classmethod
    def of_fields(cls, values: dict[str, Any]) -> NewTrial:
        """A trial of ``values``, one per field by name, taken as they are (the API's validated model): without
        ``__init__``, whose ``object.__setattr__`` per field of a frozen dataclass cost more than validating the
        trial did (a post makes one per trial)."""
        trial = object.__new__(cls)
        trial.__dict__.update(values)
        return trial

    def body_sha256(self) -> str:
        """Hash of everything the client sent: the same id with another body is a conflict.

        It is ``sha256_of`` the body ``{"trial_id", "level", "outcome", "started_at", "ended_at" (ISO 8601),
        "response_time_s", "rig_id", "params"}``, plus ``difficulty`` and ``session_id`` only when given (so a
        body without them hashes as it always has). ``assignment_seq`` (and the local engine's fields) are not in
        it: they say how to judge the trial, not which trial it is, and a client that resends a trial later may
        fill them in anew (the stored ones stand). The canonical text is written here field by field, in sorted
        key order, instead of by ``canonical_json`` on that dict: every trial of a post is hashed, and
        ``json.dumps`` with its options cost twice the rest of the hash (``tests/store/test_contract.py`` checks
        the two texts agree).
        """
        head = "{" if self.difficulty is None else '{"difficulty":' + _canonical(self.difficulty) + ","
        tail = "" if self.session_id is None else ',"session_id":' + _canonical(self.session_id)
        text = (f'{head}"ended_at":{_canonical(_iso(self.ended_at))},"level":{_canonical(self.level)},'
                f'"outcome":{_canonical(self.outcome)},"params":{_canonical(self.params)},'
                f'"response_time_s":{_canonical(self.response_time_s)},"rig_id":{_canonical(self.rig_id)}{tail},'
                f'"started_at":{_canonical(_iso(self.started_at))},"trial_id":{_canonical(self.trial_id)}}}')
        return hashlib.sha256(text.encode()).hexdigest()


_STRING = json.encoder.encode_basestring  # how canonical_json writes a string (ensure_ascii=False)


def _canonical(value: Any) -> str:
    """``canonical_json(value)``, written directly for the scalars a trial's fields hold."""
    kind = type(value)
    if kind is str:
        return _STRING(value)
    if value is None:
        return "null"
    if kind is int:
        return int.__repr__(value)
    if kind is float and math.isfinite(value):
        return float.__repr__(value)
    return canonical_json(value)


def _iso(value: datetime | None) -> str | None:
    return None if value is None else value.isoformat()


@dataclass(frozen=True)
class StudentRecord:
    student_id: str
    config: dict[str, Any]  # the resolved StudentConfig, JSON form
    config_sha256: str
    metadata: dict[str, Any]
    created_at: datetime
    archived_at: datetime | None
    last_archived_at: datetime | None
    unarchived_at: datetime | None
    trial_count: int  # trials in the transcript (some may await the teacher: ``judged`` fewer)
    judged: int
    version: int
    assignment: DecisionRecord  # the decision in force
    cohort_id: str | None = None  # the cohort it belongs to
    prior_version: int | None = None  # the version of the cohort's prior its config carries (None: flat)


@dataclass(frozen=True)
class CohortRecord:
    """A cohort: the config part its students share (resolved), its refit rule, and where its prior stands."""

    cohort_id: str
    config: dict[str, Any]
    refit_every: int  # refit after every this many newly finished students (0: only when asked)
    metadata: dict[str, Any]
    created_at: datetime
    archived_at: datetime | None
    unarchived_at: datetime | None
    students: int  # in the cohort, archived ones included
    finished: int  # of them graduated or archived: what a fit takes
    prior_version: int | None  # the current prior's version (None: never fit)


@dataclass(frozen=True)
class PriorRecord:
    """One version of a cohort's prior: the prior (``teaching.priors.Prior`` as JSON) and what it was fit on."""

    version: int
    prior: dict[str, Any]
    #: per student: {"student_id", "trials", "finished", "decision_seq", "mean": {param: x}, "sd": {param: x}}
    fit_on: list[dict[str, Any]]
    fitted_at: datetime
    trigger: str


@dataclass(frozen=True)
class FinishedStudent:
    """A cohort's student that finished (graduated, or archived: stopped by its trainer): what a fit reads."""

    student_id: str
    config: dict[str, Any]
    #: An engine state as stored whose ``teacher`` part is its belief at its finish; "" when not known yet (replay
    #: the transcript's first ``trials`` to it).
    state: str
    trials: int = 0  # where the finish is: the trials of its transcript the belief is after
    pk: int = 0
    config_sha256: str = ""
    how: str = "graduated"  # its first graduation; "archived": stopped by its trainer before any graduation
    decision_seq: int | None = None  # the decision in force at the finish (the graduation itself); None: not known
    finished_at: datetime | None = None  # the finish's time: the graduate decision's, or the archive's


@dataclass(frozen=True)
class Head:
    """A student's write head, read without a lock: the snapshot a decision is computed from.

    ``state`` is the engine state after the first ``judged`` trials; the
    transcript holds ``appended`` (the rest await the teacher). ``known``: the
    ids of the batch being posted that are already stored, with their bodies'
    hashes.
    """

    pk: int
    config_sha256: str
    archived: bool
    version: int
    state: str
    judged: int
    appended: int
    known: dict[str, str] = field(default_factory=dict)

    @property
    def settled(self) -> bool:
        """No trial awaits the teacher."""
        return self.judged == self.appended


@dataclass(frozen=True)
class PendingTrial:
    """A stored trial awaiting the teacher: what the engine needs of it."""

    seq: int
    level: int
    outcome: str
    block_end: bool
    assignment_seq: int | None
    assignment_local: bool
    local_decision_seq: int | None
    local_decision_level: int | None

    def observation(self) -> TrialObservation:
        return TrialObservation(self.level, self.outcome, block_end=self.block_end,
                                assignment_seq=self.assignment_seq, assignment_local=self.assignment_local,
                                local_decision=local_decision(self.local_decision_seq, self.local_decision_level))


@dataclass(frozen=True)
class Appended:
    """Trials made durable (``append``): their positions ``first_seq``.., and the batch's repeats."""

    first_seq: int
    count: int
    duplicates: int
    head: Head  # as it was under the lock, before these trials


@dataclass(frozen=True)
class Step:
    """What the teacher's work over trials stores: a verdict per trial judged (in order, from ``judged + 1``),
    the decisions made, and the new engine state (whose ``trial_count`` is the new ``judged``)."""

    verdicts: list[tuple[str, int]]  # (verdict, assigned level)
    decisions: list[DecisionRecord]
    state: dict[str, Any]
    #: The seq of the stored decision these trials reopened (the engine's rule 7): superseded as the new version
    #: of it is stored. None: none.
    reopened: int | None = None

    @cached_property
    def state_text(self) -> str:
        """The state as stored (``dump_state``), made once however many use it."""
        return dump_state(self.state)


@dataclass(frozen=True)
class TrialRecord:
    seq: int
    trial_id: str
    session_id: str | None
    level: int
    difficulty: float | None  # as reported (continuous curricula); level is its grid index
    outcome: str
    verdict: str | None  # None: awaiting the teacher
    assigned_level: int | None
    started_at: datetime | None
    ended_at: datetime | None
    response_time_s: float | None
    rig_id: str | None
    params: dict[str, Any] | None
    received_at: datetime
    #: A correction took it out of the count (its verdict is then ``voided``).
    voided_at: datetime | None = None
    void_reason: str | None = None
    voided_by: str | None = None
    #: The seq of the assignment the client ran it under (None: it did not say), and whether that assignment was
    #: the client's own engine's.
    assignment_seq: int | None = None
    assignment_local: bool = False


@dataclass(frozen=True)
class Voided:
    """A void: the trial it took out of the count, and what it did to the decisions (``Store.void_tx``)."""

    trial_id: str
    seq: int
    voided_at: datetime
    reason: str
    by: str | None
    superseded: list[DecisionRecord]  # the decisions it recomputed away, as stored (marked superseded)
    decisions: list[DecisionRecord]  # the decisions the replay of the corrected transcript stored in their place


@dataclass(frozen=True)
class ExportedTrial:
    """A trial as the exports write it: a ``TrialRecord`` with whose it is and its place in its session."""

    cursor: int  # the trial's row id, increasing across the tenant: GET /v1/trials?since=<cursor> goes on after it
    student_id: str
    seq: int  # its position in the student's transcript, from 1
    trial_id: str
    session_id: str | None
    trial_index: int  # its position among the student's trials of the same session, from 1 (no session: one group)
    level: int
    difficulty: float | None
    outcome: str
    verdict: str | None
    assigned_level: int | None
    started_at: datetime | None
    ended_at: datetime | None
    response_time_s: float | None
    rig_id: str | None
    params: dict[str, Any] | None
    received_at: datetime
    #: Set when a correction took it out of the count (``TrialRecord``'s void columns).
    voided_at: datetime | None = None
    void_reason: str | None = None
    voided_by: str | None = None
    assignment_seq: int | None = None  # the seq of the assignment the client ran it under (None: not said)
    assignment_local: bool = False  # that assignment was the client's own engine's


@dataclass(frozen=True)
class SessionSummary:
    """One session of a student's: what its trials were and what the teacher did after them."""

    session_id: str | None  # None: the trials sent without a session
    trials: int
    successes: int
    failures: int
    omissions: int
    aborts: int
    level_min: int
    level_max: int
    decisions: int  # the teacher's decisions after one of its trials (not the first assignment, not overrides)
    overrides: int
    first_seq: int
    last_seq: int
    first_trial_at: datetime  # the earliest start (received, where a trial has none)
    last_trial_at: datetime  # the latest end (start, then received, where a trial has none)
    counted: int = 0  # trials the teacher counted (verdict ``counted``)
    success_rate: float | None = None  # successes among the counted trials (None: none counted)
    off_level: int = 0  # trials run at another level than assigned (verdict ``off_level``): recorded, not counted
    decrements: int = 0  # of ``decisions``, those that lowered the level
    rigs: list[str] = field(default_factory=list)  # the rigs its trials ran on, by name


@dataclass(frozen=True)
class Page(Generic[T]):
    """Items oldest first; ``next_after`` is the cursor of the next page (None on the last)."""

    items: list[T]
    count: int
    next_after: Any = None


@dataclass(frozen=True)
class ReplayReport:
    student_id: str
    tenant: str
    trials: int
    decisions: int
    mismatches: list[str] = field(default_factory=list)
    rebuilt: bool = False

    @property
    def ok(self) -> bool:
        return not self.mismatches
