"""/v1/teachers: every teacher and estimator with its parameter schema and defaults."""

from __future__ import annotations

import inspect
from functools import lru_cache

from fastapi import APIRouter

from ...teaching.estimators import ESTIMATORS
from ...teaching.teachers import PRESETS, RECOMMENDED, TEACHERS, USE_WHEN
from ..deps import CallerDep
from ..schemas.teachers import Catalogue, EstimatorInfo, TeacherInfo

router = APIRouter(prefix="/v1/teachers", tags=["teachers"])


@router.get("", operation_id="list_teachers", response_model=Catalogue)
async def list_teachers(caller: CallerDep) -> Catalogue:
    """Names to use in a student's `teacher` and `estimator`, with their parameters; `recommended` names the
    teacher to start with per curriculum kind (docs/teachers.md)."""
    return catalogue()


@lru_cache(maxsize=1)
def catalogue() -> Catalogue:
    teachers = []
    for name, cls in sorted(TEACHERS.items()):
        teachers.append(TeacherInfo(name=name, kind="teacher", curriculum=getattr(cls, "curriculum_kind", "discrete"),
                                    description=_summary(cls), estimator=cls.default_estimator,
                                    params_schema=cls.Config.model_json_schema(),
                                    defaults=cls.Config().model_dump(mode="json"), use_when=USE_WHEN.get(name),
                                    takes_late=cls.takes_late()))
    for name, preset in sorted(PRESETS.items()):
        base = TEACHERS.get(preset["teacher"])
        if base is None:
            continue
        cls = base
        est = preset.get("estimator", cls.default_estimator)
        extra = ", ".join(f"{k}" for k in preset.get("params", {}))
        teachers.append(TeacherInfo(
            name=name, kind="preset", curriculum=getattr(cls, "curriculum_kind", "discrete"),
            description=f"{preset['teacher']}" + (f" with the {est} estimator" if est else "")
            + (f" and preset {extra}" if extra else ""), estimator=est,
            params_schema=cls.Config.model_json_schema(), takes_late=cls.takes_late(),
            defaults=cls.Config.model_validate(preset.get("params", {})).model_dump(mode="json")))
    estimators = [EstimatorInfo(name=name, description=_summary(cls), params_schema=cls.Config.model_json_schema(),
                                defaults=cls.Config().model_dump(mode="json"))
                  for name, cls in sorted(ESTIMATORS.items())]
    return Catalogue(teachers=teachers, estimators=estimators, recommended=RECOMMENDED)


def _summary(cls) -> str:
    doc = inspect.getdoc(cls) or ""
    if not doc or doc == inspect.getdoc(cls.__mro__[1]):
        doc = (inspect.getmodule(cls).__doc__ or "").strip()
    return doc.split("\n\n")[0].replace("\n", " ")
