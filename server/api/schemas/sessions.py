"""A student's sessions, summarised (``GET /v1/students/{id}/sessions``)."""

from __future__ import annotations

from datetime import datetime

from pydantic import BaseModel, Field

from ...store import SessionSummary


class SessionPublic(BaseModel):
    session_id: str | None = Field(..., description="the trials' session_id; null: the trials sent without one")
    trials: int
    successes: int
    failures: int
    omissions: int
    aborts: int
    level_min: int = Field(..., description="the lowest level a trial of the session ran at")
    level_max: int
    decisions: int = Field(..., description="the teacher's decisions made after one of the session's trials (not "
                           "the first assignment, not overrides)")
    overrides: int = Field(..., description="a trainer's overrides made after one of the session's trials")
    first_seq: int = Field(..., description="transcript position of the session's first trial")
    last_seq: int
    first_trial_at: datetime = Field(..., description="the earliest started_at (received_at where a trial has "
                                     "none)")
    last_trial_at: datetime = Field(..., description="the latest ended_at (started_at, then received_at, where "
                                    "a trial has none)")
    counted: int = Field(..., description="trials the teacher counted (verdict `counted`)")
    success_rate: float | None = Field(..., description="successes among the counted trials; null: none counted")
    off_level: int = Field(..., description="trials run at another level than assigned (verdict `off_level`): "
                           "recorded, not counted")
    decrements: int = Field(..., description="of `decisions`, those that lowered the level")
    rigs: list[str] = Field(..., description="the rigs its trials ran on (`rig_id`), by name")

    @classmethod
    def of(cls, s: SessionSummary) -> SessionPublic:
        return cls(**vars(s))


class SessionList(BaseModel):
    items: list[SessionPublic] = Field(..., description="one per session, in the order the sessions began")
    count: int
