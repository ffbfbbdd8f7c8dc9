"""Cohorts: create-or-confirm body, public form, list; the cohort's prior with its history."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from ...service.cohorts import PriorVersion
from ...store import CohortRecord
from ...teaching.config import APPLIES_DESCRIPTION, Applies
from ...teaching.curriculum import WHOLE, Curriculum
from ...teaching.engine import EstimatorSpec, StudentConfig, TeacherSpec
from .common import JsonObject, Shown
from .students import TaughtWith, taught_with

DEFAULT_REFIT_EVERY = 5


class CohortCreate(TaughtWith):
    """PUT body: what the cohort's students share, and when its prior is refit. Repeating the same body is a no-op;
    another body for an existing id is 409."""

    model_config = ConfigDict(extra="forbid", strict=True, json_schema_extra={"examples": [
        {"curriculum": {"kind": "discrete", "levels": 5}, "teacher": {"name": "pomcp", "params": {}},
         "decide_every": 3, "refit_every": 5, "metadata": {"species": "mouse", "line": "c12"}}]})

    curriculum: Curriculum
    teacher: TeacherSpec = Field(..., description="its students' teacher; a learned prior needs one with a belief "
                                 "(pomcp, pomcp-robust); leave `params.prior` out: the cohort learns it")
    refit_every: Annotated[int, Field(ge=0, le=100_000), WHOLE] = Field(
        DEFAULT_REFIT_EVERY, description="refit the prior after every this many newly finished students "
        "(graduated, or archived); 0: only when asked (POST .../prior/fit)")
    metadata: JsonObject = Field(default_factory=dict, description="free JSON object, stored verbatim")

    def shared(self) -> StudentConfig:
        """The shared config as a student's (its seed is no part of it)."""
        return self.with_seed(0)


class CohortPublic(BaseModel):
    cohort_id: str
    curriculum: Curriculum
    teacher: TeacherSpec = Field(..., description="with every parameter explicit")
    estimator: EstimatorSpec | None
    decide_every: int
    count_omission: bool
    count_abort: bool
    count_late: bool = False
    applies: Applies = Field(..., description=APPLIES_DESCRIPTION)
    refit_every: int
    metadata: Shown
    created_at: datetime
    archived: bool
    archived_at: datetime | None
    unarchived_at: datetime | None
    students: int = Field(..., description="its students, archived ones included")
    finished: int = Field(..., description="of them, those graduated or archived: what a fit takes")
    prior_version: int | None = Field(..., description="the current prior's version; null: never fit (new "
                                      "students start from the teacher's flat prior)")

    @classmethod
    def of(cls, r: CohortRecord) -> CohortPublic:
        return cls(cohort_id=r.cohort_id, **taught_with(r.config), refit_every=r.refit_every, metadata=r.metadata,
                   created_at=r.created_at,
                   archived=r.archived_at is not None, archived_at=r.archived_at, unarchived_at=r.unarchived_at,
                   students=r.students, finished=r.finished, prior_version=r.prior_version)


class CohortList(BaseModel):
    items: list[CohortPublic]
    count: int = Field(..., description="cohorts matching, in all")
    next_after: str | None = Field(None, description="pass as ?after= for the next page; null on the last page")


class ParameterSummary(BaseModel):
    """A parameter of the student model in natural units (eps as is; lr and lapse as rates)."""

    mean: float
    sd: float
    q05: float = Field(..., description="5 % quantile")
    q95: float = Field(..., description="95 % quantile")


class FitOnPublic(BaseModel):
    student_id: str
    trials: int | None = Field(None, description="the trials of its transcript the fit read its belief after: "
                               "those up to its finish (`finished`), whatever it was taught since")
    finished: Literal["graduated", "archived"] | None = Field(
        None, description="the moment its belief was read at: `graduated`, its first graduation (the decision "
        "`decision_seq`); `archived`, its archive by the trainer (it never graduated before). Null: a version fit "
        "before teachd recorded it, which read the belief as it stood when the fit ran")
    decision_seq: int | None = Field(None, description="the decision in force at that moment (its graduation)")
    mean: dict[str, float] = Field(..., description="its posterior mean per parameter, natural units")
    sd: dict[str, float] = Field(..., description="its posterior sd per parameter")


class PriorVersionPublic(BaseModel):
    version: int
    fitted_at: datetime
    trigger: str = Field(..., description="`auto` (after `refit_every` finished students), `api:<key id>`, `cli`")
    students: int = Field(..., description="the finished students it was fit on")
    broad: float = Field(..., description="share of a new student's belief drawn from the teacher's flat prior "
                         "instead (robustness to a student unlike the cohort)")
    summary: dict[str, ParameterSummary] = Field(..., description="per parameter: the population the prior "
                                                 "describes (its mixture, without the broad share)")

    @classmethod
    def of(cls, v: PriorVersion) -> PriorVersionPublic:
        r = v.record
        return cls(version=r.version, fitted_at=r.fitted_at, trigger=r.trigger, students=len(r.fit_on),
                   broad=v.broad, summary={k: ParameterSummary(**s) for k, s in v.summary.items()})


class PriorPublic(BaseModel):
    cohort_id: str
    current: PriorVersionPublic | None = Field(..., description="the version new students start from; null: "
                                               "never fit")
    prior: dict[str, Any] | None = Field(..., description="the current prior as its students' "
                                         "`teacher.params.prior` carries it (mixture in unconstrained coordinates)")
    fit_on: list[FitOnPublic] = Field(..., description="the students the current version was fit on")
    history: list[PriorVersionPublic] = Field(..., description="every version, oldest first")

    @classmethod
    def of(cls, cohort_id: str, versions: list[PriorVersion]) -> PriorPublic:
        last = versions[-1] if versions else None
        return cls(cohort_id=cohort_id, current=PriorVersionPublic.of(last) if last else None,
                   prior=last.record.prior if last else None,
                   fit_on=[FitOnPublic(**f) for f in last.record.fit_on] if last else [],
                   history=[PriorVersionPublic.of(v) for v in versions])
