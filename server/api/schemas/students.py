"""Students: create-or-confirm body, public form, list."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, model_validator
from pydantic_core import PydanticCustomError

from ...store import StudentRecord
from ...teaching.config import APPLIES_DESCRIPTION, COUNT_LATE, DEFAULT_APPLIES, Applies, Delivery
from ...teaching.curriculum import WHOLE, Curriculum
from ...teaching.engine import MAX_DECIDE_EVERY, EstimatorSpec, StudentConfig, TeacherSpec, default_seed
from .assignment import AssignmentPublic
from .common import ID_PATTERN, JsonObject, Shown, check_json

#: The largest integer a JSON number carries exactly everywhere (a double's 53 bits).
MAX_SEED = 2**53 - 1


class TaughtWith(BaseModel):
    """What a student is taught with, as a body gives it: a student's (``StudentCreate``) or a cohort's, which its
    students share (``schemas.cohorts.CohortCreate``). Strict types (the curriculum's too): a number is not taken
    from a string or a boolean."""

    model_config = ConfigDict(extra="forbid", strict=True)

    curriculum: Curriculum | None = None
    teacher: TeacherSpec | None = None
    estimator: EstimatorSpec | None = Field(None, description="for teachers that take one; null: its default")
    decide_every: Annotated[int, Field(ge=1, le=MAX_DECIDE_EVERY), WHOLE] = Field(
        3, description="counted trials per decision")
    count_omission: bool = Field(False, description="count an omission as a failure (else record it only)")
    count_abort: bool = Field(False, description="count an abort as a failure (else record it only)")
    count_late: bool = Field(False, description=COUNT_LATE)
    applies: Applies = Field(DEFAULT_APPLIES, description=APPLIES_DESCRIPTION)

    @model_validator(mode="after")
    def _params_are_json(self):
        level_params = getattr(self.curriculum, "params", None)
        for name, params in (("teacher.params", self.teacher.params if self.teacher else None),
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

    def with_seed(self, seed: int) -> StudentConfig:
        assert self.curriculum is not None and self.teacher is not None, "checked by the body's validator"
        return StudentConfig(curriculum=self.curriculum, teacher=self.teacher, estimator=self.estimator,
                             decide_every=self.decide_every, count_omission=self.count_omission,
                             count_abort=self.count_abort, count_late=self.count_late, applies=self.applies,
                             seed=seed)


#: The fields of a student's body that are its config (the rest: metadata, cohort).
CONFIG_FIELDS = frozenset({*TaughtWith.model_fields, "seed"})


class StudentCreate(TaughtWith):
    """PUT body. Repeating the same body is a no-op; another body for an existing id is 409. In a `cohort`, the
    cohort's curriculum, teacher, estimator, block size and counting rules apply: leave them out (or send the
    same); the seed and metadata are the student's own."""

    model_config = ConfigDict(extra="forbid", strict=True, json_schema_extra={"examples": [
        {"curriculum": {"kind": "discrete", "levels": 5}, "teacher": {"name": "adaptive", "params": {}},
         "decide_every": 3, "count_omission": False, "seed": 7, "metadata": {"species": "mouse", "line": "c12"}},
        {"curriculum": {"kind": "continuous", "high": 10, "resolution": 0.01, "increment": 1},
         "teacher": {"name": "adaptive-cont", "params": {}}}]})

    curriculum: Curriculum | None = Field(None, description="required unless the student is in a `cohort`")
    teacher: TeacherSpec | None = Field(None, description="required unless the student is in a `cohort`")
    seed: Annotated[int, Field(ge=0, le=MAX_SEED), WHOLE] | None = Field(
        None, description="all teacher randomness derives from it; default: derived from the student id. At most "
        "2^53 - 1: every JSON reader keeps it exact")
    metadata: JsonObject = Field(default_factory=dict, description="free JSON object, stored verbatim")
    cohort: Annotated[str, Field(pattern=ID_PATTERN)] | None = Field(
        None, description="the cohort it belongs to (PUT /v1/cohorts/{id} first): it takes the cohort's shared "
        "config and starts from the cohort's current learned prior (`prior_version`)")

    @model_validator(mode="after")
    def _taught_with_something(self):
        if self.cohort is None:
            missing = [name for name in ("curriculum", "teacher") if getattr(self, name) is None]
            if missing:
                raise ValueError(f"{' and '.join(missing)}: required (or name a `cohort` whose students share "
                                 "them)")
        return self

    def config(self, student_id: str) -> StudentConfig:
        """The config of a student in no cohort (its seed derived from its id when the body gives none)."""
        return self.with_seed(self.seed if self.seed is not None else default_seed(student_id))

    def given(self, student_id: str) -> dict[str, Any]:
        """The config fields this body sent, as JSON, with the seed (derived from the id when not sent): what a
        student in a cohort adds to (and must agree with) the cohort's shared config."""
        given = self.model_dump(mode="json", include=set(self.model_fields_set & CONFIG_FIELDS))
        return {**given, "seed": self.seed if self.seed is not None else default_seed(student_id)}


def taught_with(config: dict[str, Any]) -> dict[str, Any]:
    """The fields of a stored config (a student's or a cohort's resolved JSON) that its public record shows;
    a setting the config predates at its default."""
    c = config
    return {"curriculum": c["curriculum"], "teacher": c["teacher"], "estimator": c["estimator"],
            "decide_every": c["decide_every"], "count_omission": c["count_omission"], "count_abort": c["count_abort"],
            "count_late": c.get("count_late", False), "applies": c.get("applies", DEFAULT_APPLIES)}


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
    cohort: str | None = Field(None, description="the cohort it belongs to")
    prior_version: int | None = Field(None, description="the version of its cohort's prior it started from (its "
                                      "`teacher.params.prior`); null: the teacher's flat prior")

    @classmethod
    def of(cls, r: StudentRecord) -> StudentPublic:
        c = r.config
        return cls(student_id=r.student_id, **taught_with(c), seed=c["seed"], metadata=r.metadata,
                   config_sha256=r.config_sha256, created_at=r.created_at, archived=r.archived_at is not None,
                   archived_at=r.archived_at, last_archived_at=r.last_archived_at, unarchived_at=r.unarchived_at,
                   trial_count=r.trial_count, version=r.version,
                   assignment=AssignmentPublic.of(r.assignment, Delivery.of_config(c), r.judged < r.trial_count),
                   cohort=r.cohort_id,
                   prior_version=r.prior_version)


class StudentList(BaseModel):
    items: list[StudentPublic]
    count: int = Field(..., description="students matching, in all")
    next_after: str | None = Field(None, description="pass as ?after= for the next page; null on the last page")


class EngineSnapshot(BaseModel):
    """What a client needs to run the student's engine itself (``teachd rig --local-engine``, through an
    outage): the stored config, the engine state after the judged trials, and how many those are."""

    config: dict[str, Any] = Field(..., description="the student's resolved config, as stored (every parameter "
                                   "explicit): the engine the daemon runs for it")
    state: dict[str, Any] = Field(..., description="the engine state after the first trial_count trials (JSON, "
                                  "format-versioned; a planner's belief is tens of kB)")
    trial_count: int = Field(..., description="trials the state has judged")
    appended: int = Field(..., description="trials stored; more than trial_count while a decision is pending")
    version: int = Field(..., description="the snapshot's version: it moves with every write")
