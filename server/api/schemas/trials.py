"""Trial records: a posted batch, the answer to it, the stored form."""

from __future__ import annotations

import re
from dataclasses import fields
from datetime import datetime
from typing import Annotated, Any, Literal

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, WithJsonSchema, model_validator
from pydantic_core import PydanticCustomError, to_json
from typing_extensions import TypedDict

from ...service import TrialsPosted
from ...store import NewTrial, TrialRecord
from ...teaching.config import Delivery
from ...teaching.curriculum import WHOLE
from ...teaching.records import OUTCOME_ALIASES, OUTCOMES, VERDICTS, accepted_outcomes, outcome_word, verdict_reason
from .assignment import AssignmentPublic, DecisionPublic
from .common import LEVEL_OR_DIFFICULTY, MAX_GRID_LEVEL, ClientId, JsonObject, Shown, Text, UtcDatetime

MAX_BATCH = 1000
Outcome = Literal[OUTCOMES]  # type: ignore[valid-type]
Verdict = Literal[VERDICTS]  # type: ignore[valid-type]
#: A verdict in the answer to a post: the engine's, or "duplicate" (the trial id was stored already).
PostedVerdict = Literal[(*VERDICTS, "duplicate")]  # type: ignore[valid-type]


def _outcome(value: Any) -> str:
    word = outcome_word(value)
    if word is None:
        shown = repr(value) if len(repr(value)) <= 40 else repr(value)[:37] + "..."
        raise PydanticCustomError("outcome", "{value} is not an outcome; use {accepted}",
                                  {"value": shown, "accepted": accepted_outcomes()})
    return word


def _word_pattern(word: str) -> str:
    """``word`` as ``outcome_word`` reads it, in JSON Schema: any case, separators alike."""
    return "".join("[ _-]+" if c == "_" else f"[{c}{c.upper()}]" if c.isalpha() else re.escape(c) for c in word)


#: What ``_outcome`` takes, in JSON Schema (schemathesis checks the server takes exactly this).
OUTCOME_SCHEMA: dict[str, Any] = {
    "anyOf": [{"type": "string", "pattern": "^(?:" + "|".join(_word_pattern(w) for w in OUTCOME_ALIASES) + ")$"},
              {"type": "boolean"}, {"enum": [0, 1]}],
    "description": f"stored as one of {', '.join(OUTCOMES)}. Accepted: {accepted_outcomes()}. The student's "
                   "config says whether omission and abort count as failures"}
OutcomeIn = Annotated[Outcome, BeforeValidator(_outcome), WithJsonSchema(OUTCOME_SCHEMA)]


class LocalDecision(BaseModel):
    """A decision the client's own engine made (``teachd rig --local-engine``)."""

    model_config = ConfigDict(extra="forbid", strict=True)

    seq: Annotated[int, Field(ge=1, le=2**31 - 1), WHOLE]
    level: Annotated[int, Field(ge=1, le=MAX_GRID_LEVEL), WHOLE]


class TrialCreate(BaseModel):
    """One trial as the rig ran it. Put any other field the rig records under ``params``.

    Strict types: a number is not taken from a string or a boolean, nor a time from a number (ISO 8601 text)."""

    model_config = ConfigDict(extra="forbid", strict=True, json_schema_extra=LEVEL_OR_DIFFICULTY)

    trial_id: ClientId = Field(..., description="the client's id: a repeat is acknowledged, never applied twice")
    session_id: Text | None = Field(None, min_length=1, max_length=128, description="the session (a lab's run "
                                    "of trials, an RL rollout) the trial belongs to: exports and "
                                    "GET .../sessions group by it")
    level: Annotated[int, Field(ge=1, le=MAX_GRID_LEVEL), WHOLE] | None = Field(
        None, description="the level actually delivered (continuous "
                              "curricula: the grid index); give level, difficulty or both")
    difficulty: float | None = Field(
        None, allow_inf_nan=False, description="continuous curricula: the difficulty actually delivered; it counts "
        "at the nearest grid level round((difficulty - low) / resolution), which must lie within the curriculum's "
        "(low, high]; with level, both must name the same grid level. Discrete curricula: send level instead")
    outcome: OutcomeIn
    started_at: UtcDatetime | None = Field(None, description="ISO 8601 with a zone (2026-12-16T14:03:12Z, "
                                           "...+01:00); a time without one is refused")
    ended_at: UtcDatetime | None = Field(None, description="as started_at; not before it")
    response_time_s: float | None = Field(None, ge=0.0, le=1e7, allow_inf_nan=False)
    rig_id: Text | None = Field(None, min_length=1, max_length=128)
    params: JsonObject | None = Field(None, description="free JSON object (stimulus, reward, ...), stored verbatim")
    assignment_seq: Annotated[int, Field(ge=0, le=2**31 - 1), WHOLE] | None = Field(
        None, description="the seq of the assignment the trial ran under (every answer that "
        "carries an assignment has it): the trial is judged against that assignment, not the one in force when it "
        "arrives, and a trial run under an earlier one is evidence about the level it ran at (verdict late). "
        "Omitted: judged against the assignment in force on arrival. Not part of the trial's identity: a repeat of "
        "the trial_id with another assignment_seq is a duplicate, and the stored one stands")

    assignment_local: bool = Field(False, description="assignment_seq names a decision the client's own engine "
                                   "made (a rig that kept teaching while the daemon was unreachable): where the "
                                   "daemon's decision of that seq names another level, the trial is evidence "
                                   "about the level it ran at (late), never off_level")
    local_decision: LocalDecision | None = Field(None, description="the client's own engine decided after this "
                                                 "trial: the daemon's decision here, when it is the same, is "
                                                 "recorded as made at the rig (reason \"decided at the rig\")")

    @model_validator(mode="after")
    def _level_or_difficulty(self) -> TrialCreate:
        if self.level is None and self.difficulty is None:
            raise ValueError("give level or difficulty: the level (discrete curricula) or the difficulty "
                             "(continuous ones) the trial ran at")
        if self.started_at is not None and self.ended_at is not None and self.ended_at < self.started_at:
            raise PydanticCustomError("ended_before_started", "ended_at {ended} is before started_at {started}: "
                                      "send the trial's start, then its end",
                                      {"ended": self.ended_at.isoformat(), "started": self.started_at.isoformat()})
        return self

    def record(self) -> NewTrial:
        values = self.__dict__  # the same fields (asserted below)
        if self.local_decision is not None:
            values = {**values, "local_decision": (self.local_decision.seq, self.local_decision.level)}
        return NewTrial.of_fields(values)


assert TrialCreate.model_fields.keys() == {f.name for f in fields(NewTrial)}, "TrialCreate.record copies each field"


_EXAMPLE_TRIAL: dict[str, Any] = {
    "trial_id": "2026-01-05:0", "session_id": "2026-01-05", "level": 1, "outcome": "success",
    "started_at": "2026-01-05T09:00:00Z", "ended_at": "2026-01-05T09:00:02.5Z", "response_time_s": 0.41,
    "rig_id": "rig-3", "params": {"stimulus": {"contrast": 0.25}}}


class TrialBatch(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, json_schema_extra={"examples": [
        {"trials": [_EXAMPLE_TRIAL, {**_EXAMPLE_TRIAL, "trial_id": "2026-01-05:1", "outcome": "failure",
                                     "started_at": "2026-01-05T09:00:04Z", "ended_at": "2026-01-05T09:00:06Z"}],
         "block_end": False}]})

    trials: list[TrialCreate] = Field(..., min_length=1, max_length=MAX_BATCH,
                                      description=f"applied in order; 1 to {MAX_BATCH}")
    block_end: bool = Field(False, description="these trials end a block (an RL rollout, a session): after them "
                            "the teacher decides at once on the counted outcomes pending, even fewer than "
                            "decide_every (none: no decision). The decision's reason is \"block end\". A batch of "
                            "repeats only decides nothing")


# A TypedDict, not a model: the answer to every post carries one per trial, and a nested model cost ~10 us more
# per post to build and serialise (a dict: ~1 us; measured in-process).
class TrialAnswer(TypedDict):
    """What became of one trial of the batch, in the batch's order."""

    trial_id: str
    seq: Annotated[int | None, Field(description="its position in the transcript (null for a duplicate)")]
    verdict: Annotated[PostedVerdict | None, Field(description="counted; off_level (run at a level other than its "
                       "assignment: recorded, not counted); not_counted (an omission or abort the config does not "
                       "count); late (run under an earlier assignment, by its assignment_seq or count_late: kept as "
                       "evidence about the level it ran at); duplicate (the id was stored already: acknowledged, "
                       "not applied); null while the trial awaits the teacher (decision_pending)")]
    level: Annotated[int, Field(description="the grid level it ran at")]
    assigned_level: Annotated[int | None, Field(description="the assignment it met (null: a duplicate, or "
                                                "pending)")]
    reason: Annotated[str | None, Field(description="why it did not count, in words (null when it counted)")]


class TrialsPostedPublic(BaseModel):
    accepted: int = Field(..., description="trials new to the transcript")
    duplicates: int = Field(..., description="trials whose id was already stored (acknowledged, not applied)")
    counted: int = Field(..., description="accepted trials that counted toward a block")
    decisions: list[DecisionPublic] = Field(..., description="decisions these trials led to, in order")
    trials: list[TrialAnswer] = Field(..., description="each trial's verdict, in the batch's order")
    assignment: AssignmentPublic
    decision_pending: bool = Field(False, description="the trials are stored, but the teacher had not judged them "
                                   "within the server's wait budget: counted, decisions and the trials' verdicts "
                                   "say nothing yet and assignment is the one that stood; GET .../assignment?wait=S "
                                   "picks up the new one")


def posted_json(r: TrialsPosted, delivery: Delivery) -> bytes:
    """The answer to a trial post, ``TrialsPostedPublic``'s JSON, byte for byte, at a third of its cost: its
    fields as plain dicts in the models' order (``DecisionPublic.fields``, ``AssignmentPublic.fields``),
    serialised by pydantic's own encoder in one call (no models to construct: three per post cost more than the
    serialisation). ``tests/api/test_posted_json.py`` checks it against the model."""
    return to_json({
        "accepted": r.accepted, "duplicates": r.duplicates, "counted": r.counted,
        "decisions": [DecisionPublic.fields(d) for d in r.decisions],
        "trials": [{"trial_id": t.trial_id, "seq": t.seq, "verdict": t.verdict, "level": t.level,
                    "assigned_level": t.assigned_level,
                    "reason": verdict_reason(t.verdict, t.level, t.assigned_level, t.outcome)} for t in r.trials],
        "assignment": AssignmentPublic.fields(r.assignment, delivery, r.decision_pending),
        "decision_pending": r.decision_pending,
    })


#: The answer's fields as ``posted_json`` and the ``fields`` it calls write them, in order (checked against the
#: models at import: a field added to a model and not there fails loudly, not silently).
_POSTED_FIELDS = ("accepted", "duplicates", "counted", "decisions", "trials", "assignment", "decision_pending")
_DECISION_FIELDS = ("seq", "action", "level", "previous_level", "estimate", "graduated", "trial_count", "reason",
                    "difficulty", "increment", "created_at", "superseded_at", "superseded_by", "recomputed_by")
_ASSIGNMENT_FIELDS = ("level", "decision", "previous_level", "estimate", "seq", "graduated", "trial_count",
                      "reason", "difficulty", "increment", "decision_pending", "params", "applies")
assert tuple(TrialsPostedPublic.model_fields) == _POSTED_FIELDS
assert tuple(DecisionPublic.model_fields) == _DECISION_FIELDS
assert tuple(AssignmentPublic.model_fields) == _ASSIGNMENT_FIELDS
assert tuple(TrialAnswer.__annotations__) == ("trial_id", "seq", "verdict", "level", "assigned_level", "reason")


class TrialPublic(BaseModel):
    seq: int = Field(..., description="position in the transcript, from 1")
    trial_id: str
    session_id: str | None = Field(None, description="the session the client said the trial belongs to")
    level: int = Field(..., description="the grid level the trial ran at (from difficulty when only that was sent)")
    difficulty: float | None = Field(None, description="continuous curricula: the difficulty as reported")
    outcome: Outcome
    verdict: Verdict | None = Field(..., description="counted; off_level (run at a level other than its "
                                    "assignment); not_counted (an omission or abort the config does not count); "
                                    "late (run under an earlier assignment, by its assignment_seq or count_late: "
                                    "kept as evidence about the level it ran at); voided (a correction took it out "
                                    "of the count); null while the trial awaits the teacher")
    assigned_level: int | None = Field(..., description="the assignment's level the trial was judged against: "
                                       "the one in force when it was applied, or, for a trial that gave its "
                                       "assignment_seq, that assignment's (null while it awaits the teacher)")
    reason: str | None = Field(None, description="why it did not count, in words (null when it counted)")
    started_at: datetime | None
    ended_at: datetime | None
    response_time_s: float | None
    rig_id: str | None
    params: Shown | None
    received_at: datetime
    voided_at: datetime | None = Field(None, description="when it was voided (POST .../trials/{trial_id}/void); "
                                       "null: it stands")
    void_reason: str | None = None
    voided_by: str | None = None
    assignment_seq: int | None = Field(None, description="the seq of the assignment the client said it ran the "
                                       "trial under (null: it did not say)")
    assignment_local: bool = Field(False, description="that assignment was decided by the client's own engine")

    @classmethod
    def of(cls, t: TrialRecord) -> TrialPublic:
        return cls(seq=t.seq, trial_id=t.trial_id, session_id=t.session_id, level=t.level, difficulty=t.difficulty,
                   outcome=t.outcome, verdict=t.verdict, assigned_level=t.assigned_level,
                   reason=verdict_reason(t.verdict, t.level, t.assigned_level, t.outcome),
                   started_at=t.started_at, ended_at=t.ended_at,
                   response_time_s=t.response_time_s, rig_id=t.rig_id, params=t.params, received_at=t.received_at,
                   voided_at=t.voided_at, void_reason=t.void_reason, voided_by=t.voided_by,
                   assignment_seq=t.assignment_seq, assignment_local=t.assignment_local)


class TrialList(BaseModel):
    items: list[TrialPublic]
    count: int = Field(..., description="trials the student has in all")
    next_after: int | None = Field(None, description="pass as ?after= for the next page; null on the last page")
