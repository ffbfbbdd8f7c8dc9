"""The assignment (the decision in force), decisions, and overrides."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from ...teaching.config import APPLIES_DESCRIPTION, Applies, Delivery
from ...teaching.curriculum import WHOLE
from ...teaching.engine import DECISION_ACTIONS, DecisionRecord
from .common import LEVEL_OR_DIFFICULTY, MAX_GRID_LEVEL, ClientId, Text

Action = Literal[DECISION_ACTIONS]  # type: ignore[valid-type]


class AssignmentPublic(BaseModel):
    """What the student should be given next, and why."""

    level: int = Field(..., description="the level to run next (1-based)")
    decision: Action = Field(..., description="how the level was reached: init (the first assignment), increment, "
                             "stay, decrement, graduate, or override (a trainer's)")
    previous_level: int
    estimate: dict[str, Any] = Field(..., description="what the decision rested on: the success-rate estimate, "
                                     "the tree branch, the belief summary (teacher-specific)")
    seq: int = Field(..., description="decision number: 0 is the first assignment, +1 per decision")
    graduated: bool = Field(..., description="the teacher judged the final level mastered (stays true)")
    trial_count: int = Field(..., description="trials in the transcript when the decision was made")
    reason: str | None = Field(None, description="an override's reason")
    difficulty: float | None = Field(None, description="continuous curricula: the difficulty of level")
    increment: float | None = Field(None, description="continuous curricula: the current increment")
    decision_pending: bool = Field(False, description="trials are stored that the teacher has not judged yet: "
                                   "a newer decision may follow (GET .../assignment?wait=S waits for it)")
    params: dict[str, Any] | None = Field(None, description="the task parameters to run level with, from the "
                                          "curriculum's params (the student's config); null when it gives none")
    applies: Applies = Field(..., description=APPLIES_DESCRIPTION + " (the student's config)")

    @staticmethod
    def fields(d: DecisionRecord, delivery: Delivery, pending: bool = False) -> dict[str, Any]:
        """Its fields from the engine's own record, in the model's order (``of`` builds the model of them; the
        trial post's ``posted_json`` serialises them as they are)."""
        return {"level": d.level, "decision": d.action, "previous_level": d.previous_level, "estimate": d.estimate,
                "seq": d.seq, "graduated": d.graduated, "trial_count": d.trial_count, "reason": d.reason,
                "difficulty": d.difficulty, "increment": d.increment, "decision_pending": pending,
                "params": delivery.params_of(d.level), "applies": delivery.applies}

    @classmethod
    def of(cls, d: DecisionRecord, delivery: Delivery, pending: bool = False) -> AssignmentPublic:
        # Built from the engine's own record: nothing to validate (model_construct), only to serialise.
        return cls.model_construct(**cls.fields(d, delivery, pending))


class DecisionPublic(BaseModel):
    seq: int
    action: Action
    level: int
    previous_level: int
    estimate: dict[str, Any]
    graduated: bool
    trial_count: int = Field(..., description="trials in the transcript when the decision was made")
    reason: str | None = None
    difficulty: float | None = None
    increment: float | None = None
    created_at: datetime
    superseded_at: datetime | None = Field(None, description="a void recomputed it away, or trials run under "
                                           "the assignment before it reopened it before any trial ran under it "
                                           "(its new version has the same seq); listed only with "
                                           "?superseded=true; null: the decision stands")
    superseded_by: str | None = Field(None, description="the trial_id of the voided trial whose correction "
                                      "superseded it (null for a reopened decision)")
    recomputed_by: str | None = Field(None, description="the trial_id of the voided trial whose correction made "
                                      "it (null: made as the trials came)")

    @staticmethod
    def fields(d: DecisionRecord) -> dict[str, Any]:
        """Its fields from the stored record, in the model's order (as ``AssignmentPublic.fields``)."""
        assert d.created_at is not None, "a decision served is a stored one"
        return {"seq": d.seq, "action": d.action, "level": d.level, "previous_level": d.previous_level,
                "estimate": d.estimate, "graduated": d.graduated, "trial_count": d.trial_count, "reason": d.reason,
                "difficulty": d.difficulty, "increment": d.increment, "created_at": d.created_at,
                "superseded_at": d.superseded_at, "superseded_by": d.superseded_by, "recomputed_by": d.recomputed_by}

    @classmethod
    def of(cls, d: DecisionRecord) -> DecisionPublic:
        return cls.model_construct(**cls.fields(d))


class DecisionList(BaseModel):
    items: list[DecisionPublic]
    count: int = Field(..., description="decisions the student has in all")
    next_after: int | None = Field(None, description="pass as ?after= for the next page; null on the last page")


class OverrideCreate(BaseModel):
    """A trainer sets the level (or, on a continuous curriculum, the difficulty). Recorded as a decision; the
    teacher continues from it."""

    model_config = ConfigDict(extra="forbid", strict=True, json_schema_extra={**LEVEL_OR_DIFFICULTY, "examples": [
        {"level": 2, "reason": "back one stage: a side bias since Monday", "override_id": "ov-2026-01-05-1"}]})

    level: Annotated[int, Field(ge=1, le=MAX_GRID_LEVEL), WHOLE] | None = Field(
        None, description="the level to set (within the curriculum; on "
                              "a continuous one, the grid index)")
    difficulty: float | None = Field(
        None, allow_inf_nan=False, description="continuous curricula: the difficulty to set, taken at the nearest "
        "grid level round((difficulty - low) / resolution) within (low, high]; with level, both must name the same "
        "grid level. Give level, difficulty or both")
    reason: Text = Field(..., min_length=1, max_length=2000, description="why, for the record")
    override_id: ClientId | None = Field(None, description="the client's id of this override: a retry with the "
                                         "same id is applied once")

    @model_validator(mode="after")
    def _level_or_difficulty(self) -> OverrideCreate:
        if self.level is None and self.difficulty is None:
            raise ValueError("give level or difficulty: the level to set (discrete curricula) or the difficulty "
                             "(continuous ones)")
        return self


class BlockEndCreate(BaseModel):
    """A client marks the end of a block (an RL rollout, a session): the teacher decides now."""

    model_config = ConfigDict(extra="forbid", strict=True)

    block_end_id: ClientId | None = Field(None, description="the client's id of this mark: a retry with the same "
                                          "id is applied once (ids are shared with overrides')")
