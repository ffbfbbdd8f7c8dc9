"""Corrections: a void's body and answer."""

from __future__ import annotations

from datetime import datetime

from pydantic import BaseModel, ConfigDict, Field

from ...store import Voided
from ...teaching.config import Delivery
from ...teaching.engine import DecisionRecord
from .assignment import AssignmentPublic, DecisionPublic
from .common import Text


class VoidCreate(BaseModel):
    """Take a wrongly entered trial out of the count. It stays in the transcript, marked."""

    model_config = ConfigDict(extra="forbid", strict=True)

    reason: Text = Field(..., min_length=1, max_length=2000, description="why, for the record; a retry with the "
                         "same reason answers the same void")
    by: Text | None = Field(None, min_length=1, max_length=128, description="who voids it; default: the calling "
                            "key's id")


class VoidPublic(BaseModel):
    trial_id: str
    seq: int = Field(..., description="the trial's position in the transcript (it keeps it)")
    voided_at: datetime
    reason: str
    by: str | None


class VoidedPublic(BaseModel):
    """A void and what it did: the decisions after the trial, recomputed by replaying the corrected transcript."""

    void: VoidPublic
    superseded: list[DecisionPublic] = Field(..., description="the decisions it superseded (kept, marked)")
    decisions: list[DecisionPublic] = Field(..., description="the decisions the replay stored in their place")
    assignment: AssignmentPublic

    @classmethod
    def of(cls, v: Voided, assignment: DecisionRecord, pending: bool, delivery: Delivery) -> VoidedPublic:
        return cls(void=VoidPublic(trial_id=v.trial_id, seq=v.seq, voided_at=v.voided_at, reason=v.reason, by=v.by),
                   superseded=[DecisionPublic.of(d) for d in v.superseded],
                   decisions=[DecisionPublic.of(d) for d in v.decisions],
                   assignment=AssignmentPublic.of(assignment, delivery, pending))
