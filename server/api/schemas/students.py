"""Students: create-or-confirm body, public form, list."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field, model_validator
from pydantic_core import PydanticCustomError

from ...store import StudentRecord
from ...teaching.config import APPLIES_DESCRIPTION, COUNT_LATE, DEFAULT_APPLIES, Applies, Delivery
from ...teaching.curriculum import WHOLE, Curriculum
from ...teaching.engine import MAX_DECIDE_EVERY, EstimatorSpec, StudentConfig, TeacherSpec, default_seed
from .assignment import AssignmentPublic
from .common import JsonObject, Shown, check_json

#: The largest integer a JSON number carries exactly everywhere (a double's 53 bits).
MAX_SEED = 2**53 - 1


class StudentCreate(BaseModel):
    """PUT body. Repeating the same body is a no-op; another body for an existing id is 409. Strict types (the
    curriculum's too): a number is not taken from a string or a boolean."""

    model_config = ConfigDict(extra="forbid", strict=True, json_schema_extra={"examples": [
        {"curriculum": {"kind": "discrete", "levels": 5}, "teacher": {"name": "adaptive", "params": {}},
         "decide_every": 3, "count_omission": False, "seed": 7, "metadata": {"species": "mouse", "cohort": "c12"}},
        {"curriculum": {"kind": "continuous", "high": 10, "resolution": 0.01, "increment": 1},
         "teacher": {"name": "adaptive-cont", "params": {}}}]})

    curriculum: Curriculum
    teacher: TeacherSpec
    estimator: EstimatorSpec | None = Field(None, description="for teachers that take one; null: its default")
    decide_every: Annotated[int, Field(ge=1, le=MAX_DECIDE_EVERY), WHOLE] = Field(
        3, description="counted trials per decision")
    count_omission: bool = Field(False, description="count an omission as a failure (else record it only)")
    count_abort: bool = Field(False, description="count an abort as a failure (else record it only)")
    count_late: bool = Field(False, description=COUNT_LATE)
    seed: Annotated[int, Field(ge=0, le=MAX_SEED), WHOLE] | None = Field(
        None, description="all teacher randomness derives from it; default: derived from the student id. At most "
        "2^53 - 1: every JSON reader keeps it exact")
    applies: Applies = Field(DEFAULT_APPLIES, description=APPLIES_DESCRIPTION)
    metadata: JsonObject = Field(default_factory=dict, description="free JSON object, stored verbatim")

    @model_validator(mode="after")
    def _params_are_json(self):
        level_params = getattr(self.curriculum, "params", None)
        for name, params in (("teacher.params", self.teacher.params),
                             ("estimator.params", self.estimator.params if self.estimator else None),
                             ("curriculum.params", level_params)):
            if params is not None:
                try:
                    check_json(params)
                except PydanticCustomError as exc:
                    raise PydanticCustomError(exc.type, f"{name}: {exc.message()}") from None
                except ValueError as exc:
                    raise ValueError(f"{name}: {exc}") from None
        return self

    def config(self, student_id: str) -> StudentConfig:
        return StudentConfig(curriculum=self.curriculum, teacher=self.teacher, estimator=self.estimator,
                             decide_every=self.decide_every, count_omission=self.count_omission,
                             count_abort=self.count_abort, count_late=self.count_late, applies=self.applies,
                             seed=self.seed if self.seed is not None else default_seed(student_id))


class StudentPublic(BaseModel):
    student_id: str
    curriculum: Curriculum
    teacher: TeacherSpec = Field(..., description="with every parameter explicit")
    estimator: EstimatorSpec | None
    decide_every: int
    count_omission: bool
    count_abort: bool
    count_late: bool = Field(False, description="late outcomes kept as evidence about their level (verdict late)")
    seed: int
    applies: Applies = Field(..., description=APPLIES_DESCRIPTION)
    metadata: Shown
    config_sha256: str = Field(..., description="hash of the resolved config: check it on resume")
    created_at: datetime
    archived: bool
    archived_at: datetime | None
    last_archived_at: datetime | None = Field(None, description="when it was last archived (kept once "
                                              "unarchived)")
    unarchived_at: datetime | None = Field(None, description="when it was last unarchived")
    trial_count: int
    version: int = Field(..., description="grows by one with every change to the student")
    assignment: AssignmentPublic

    @classmethod
    def of(cls, r: StudentRecord) -> StudentPublic:
        c = r.config
        return cls(student_id=r.student_id, curriculum=c["curriculum"], teacher=c["teacher"],
                   estimator=c["estimator"], decide_every=c["decide_every"], count_omission=c["count_omission"],
                   count_abort=c["count_abort"], count_late=c.get("count_late", False), seed=c["seed"],
                   applies=c.get("applies", DEFAULT_APPLIES),
                   metadata=r.metadata,
                   config_sha256=r.config_sha256, created_at=r.created_at, archived=r.archived_at is not None,
                   archived_at=r.archived_at, last_archived_at=r.last_archived_at, unarchived_at=r.unarchived_at,
                   trial_count=r.trial_count, version=r.version,
                   assignment=AssignmentPublic.of(r.assignment, Delivery.of_config(c)))


class StudentList(BaseModel):
    items: list[StudentPublic]
    count: int = Field(..., description="students matching, in all")
    next_after: str | None = Field(None, description="pass as ?after= for the next page; null on the last page")
