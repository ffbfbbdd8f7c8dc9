"""The catalogue of teachers and estimators."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, Field


class EstimatorInfo(BaseModel):
    name: str
    description: str
    params_schema: dict[str, Any] = Field(..., description="JSON Schema of the parameters")
    defaults: dict[str, Any]


class TeacherInfo(BaseModel):
    name: str
    kind: Literal["teacher", "preset"] = Field(..., description="preset: a teacher with a fixed estimator or params")
    curriculum: str = Field(..., description="the curriculum kind it works on")
    description: str
    estimator: str | None = Field(..., description="the estimator used when none is given; null: takes none")
    params_schema: dict[str, Any] = Field(..., description="JSON Schema of the parameters")
    defaults: dict[str, Any]
    use_when: str | None = Field(None, description="when to choose this teacher, from the measured numbers")
    takes_late: bool = Field(..., description="a student may set count_late with this teacher: it keeps an "
                             "estimate or a belief that an outcome at the previous level can go into")


class Catalogue(BaseModel):
    teachers: list[TeacherInfo]
    estimators: list[EstimatorInfo]
    recommended: dict[str, str] = Field(..., description="per curriculum kind (discrete, continuous), the teacher "
                                        "to start with: the one that trained the measured students in the fewest "
                                        "trials; see each teacher's use_when for the trade-offs (compute per "
                                        "decision)")
