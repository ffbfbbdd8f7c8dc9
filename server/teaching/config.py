"""A student's config: what it is taught with, resolved once when the student is created.

* ``StudentConfig``: the curriculum, teacher, estimator, block size and counting
  rules, and the seed. Fixed when the student is created (``default_seed``
  derives a seed from the student's id for configs that give none).
* ``resolve_config`` makes every default explicit (teacher and estimator
  parameters in full), so a stored config never depends on this version's
  defaults. Resolving twice gives the same config.
* ``stored_config``: a stored student's config read back; a teacher parameter
  added since it was stored takes the value in effect before it existed
  (``TeacherConfig.ADDED_LATER``), so the student decides and replays as it did.
* ``build_teacher``: the teacher a config describes. Both refuse a config that
  cannot run with ``ConfigError``, whose message names the field and what to do.
* ``Delivery``: what a rig is told to run with each assignment: the level's task
  parameters (the curriculum's ``params``) and when a new assignment applies
  (``applies``, ``APPLIES``).

A setting left at its default that older configs lack (``applies``, the
curriculum's ``params``) is left out of the serialised config, so a config
written before it existed keeps its hash.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal, TypeVar

from pydantic import BaseModel, ConfigDict, Field, SerializationInfo, ValidationError, model_serializer

from .curriculum import Curriculum
from .estimators import ESTIMATORS
from .teachers import PRESETS, TEACHERS, Teacher, make_teacher

M = TypeVar("M", bound=BaseModel)

MAX_DECIDE_EVERY = 1000
COUNT_LATE = ("keep the outcome of a trial run at the level assigned one decision earlier (an RL env or a rig "
              "that had not yet switched) as evidence about that level, verdict late, instead of off_level: at "
              "most decide_every per decision, taken in at the teacher's next step. For vectorised RL and rigs "
              "that lag a trial behind; teachers with an estimator or a belief only (GET /v1/teachers: "
              "takes_late)")

#: When a new assignment applies on the rig (see ``StudentConfig.applies``).
Applies = Literal["now", "next_trial", "next_session"]
APPLIES: tuple[Applies, ...] = ("now", "next_trial", "next_session")
DEFAULT_APPLIES: Applies = "next_trial"
APPLIES_DESCRIPTION = (
    "when a new assignment applies on the rig: `next_trial` (default): from the next trial the rig starts; "
    "`now`: at once, the trial under way included (a rig that can change its task mid-trial); `next_session`: at "
    "the start of the next session, the rest of this one stays at the level it started with (its trials are "
    "recorded off-level and not counted)")


class ConfigError(ValueError):
    """A student config that cannot be run: the message names the field and what to do."""


class TeacherSpec(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str = Field(..., min_length=1, max_length=64,
                      description="teacher name as `teachd bench` uses it (see GET /v1/teachers)")
    params: dict[str, Any] = Field(default_factory=dict, description="teacher parameters; omitted ones take defaults")


class EstimatorSpec(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str = Field(..., min_length=1, max_length=64, description="estimator name (see GET /v1/teachers)")
    params: dict[str, Any] = Field(default_factory=dict, description="estimator parameters")


class StudentConfig(BaseModel):
    """What a student is taught with. Immutable once the student exists."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    curriculum: Curriculum
    teacher: TeacherSpec
    estimator: EstimatorSpec | None = Field(
        None, description="for teachers that take one; null: the teacher's default (or none)")
    decide_every: int = Field(3, ge=1, le=MAX_DECIDE_EVERY, description="counted trials per decision (a block)")
    count_omission: bool = Field(False, description="count an omission as a failure (else record it only)")
    count_abort: bool = Field(False, description="count an abort as a failure (else record it only)")
    count_late: bool = Field(False, description=COUNT_LATE)
    seed: int = Field(..., ge=0, le=2**62, description="the student's seed: all teacher randomness derives from it")
    applies: Applies = Field(DEFAULT_APPLIES, description=APPLIES_DESCRIPTION)

    @model_serializer(mode="wrap")
    def _without_defaults_added_later(self, handler: Any, info: SerializationInfo) -> dict[str, Any]:
        """Fields added after students were stored are written only when set, so a config that does not use
        them dumps (and hashes: the store keys engines and repeated PUTs by the sha256 of this dump) exactly as
        it did before they existed."""
        data = handler(self)
        if not self.count_late:
            data.pop("count_late", None)
        if self.applies == DEFAULT_APPLIES:
            data.pop("applies", None)
        return data


@dataclass(frozen=True)
class Delivery:
    """What a rig is told with each assignment: the level's task parameters and when the assignment applies."""

    params: list[dict[str, Any]] | None = None
    applies: Applies = DEFAULT_APPLIES

    @classmethod
    def of_config(cls, config: Mapping[str, Any]) -> Delivery:
        """From a serialised config (a stored student's; the settings it lacks take their defaults)."""
        return cls(params=config["curriculum"].get("params"), applies=config.get("applies", DEFAULT_APPLIES))

    def params_of(self, level: int) -> dict[str, Any] | None:
        """The task parameters of ``level`` (1-based), or None when the curriculum gives none."""
        return None if self.params is None else self.params[level - 1]


def default_seed(student_id: str) -> int:
    """A seed derived from a student's id, for configs that give none: stable across versions and hosts."""
    return int.from_bytes(hashlib.sha256(student_id.encode()).digest()[:4], "big")


def build_teacher(config: StudentConfig) -> Teacher:
    """The teacher a config describes; ConfigError names a bad name or parameter and where it is."""
    spec, est = config.teacher, config.estimator
    preset = PRESETS.get(spec.name, {})
    cls = TEACHERS.get(preset.get("teacher", spec.name))
    if cls is None:
        known = ", ".join(sorted([*TEACHERS, *PRESETS]))
        raise ConfigError(f"teacher.name: unknown teacher {spec.name!r}; known: {known}")
    if getattr(cls, "simulation_only", False):
        raise ConfigError(f"teacher.name: {spec.name!r} needs the simulated student's hidden state; it runs in "
                          "simulations only, not for a real student")
    if getattr(cls, "curriculum_kind", "discrete") != config.curriculum.kind:
        raise ConfigError(f"teacher.name: teacher {spec.name!r} works on {cls.curriculum_kind} curricula, "
                          f"not {config.curriculum.kind}")
    try:
        params = _strict(cls.Config, {**preset.get("params", {}), **spec.params})
    except ValidationError as exc:
        raise ConfigError(f"teacher.params: {_short(exc)} (see GET /v1/teachers for {spec.name!r})") from None
    est_name = est.name if est else preset.get("estimator")
    if cls.default_estimator is None and est_name is not None:
        raise ConfigError(f"estimator: teacher {spec.name!r} takes no estimator; send null")
    est_name = est_name or cls.default_estimator
    if est_name is not None:
        if est_name not in ESTIMATORS:
            raise ConfigError(f"estimator.name: unknown estimator {est_name!r}; known: {', '.join(sorted(ESTIMATORS))}")
        try:
            _strict(ESTIMATORS[est_name].Config, est.params if est else {})
        except ValidationError as exc:
            raise ConfigError(f"estimator.params: {_short(exc)} (see GET /v1/teachers for {est_name!r})") from None
    try:
        teacher = make_teacher(spec.name, params.model_dump(), est_name, est.params if est else None)
    except (ValidationError, ValueError) as exc:  # a constraint across parameters
        raise ConfigError(f"teacher: {exc}") from None
    try:
        teacher.check(config.curriculum, config.decide_every)
    except ValueError as exc:  # a constraint between the teacher's parameters and the curriculum or block size
        raise ConfigError(f"teacher.params.{exc}") from None
    if config.count_late and not teacher.takes_late():
        raise ConfigError(f"count_late: teacher {spec.name!r} keeps no estimate or belief per level to take a "
                          "late outcome into; send count_late false (or choose a teacher whose GET /v1/teachers "
                          "entry says takes_late)")
    return teacher


def stored_config(doc: Mapping[str, Any]) -> StudentConfig:
    """A stored student's config (its resolved JSON) as the model that decided for it: a teacher parameter added
    since it was stored takes the value in effect before it existed (``TeacherConfig.ADDED_LATER``), never
    today's default, so the student keeps deciding, and replays, as it did. A new config is resolved with
    today's defaults instead (``resolve_config``)."""
    teacher = doc.get("teacher")
    if isinstance(teacher, Mapping):
        name = teacher.get("name")
        cls = TEACHERS.get(PRESETS.get(name, {}).get("teacher", name)) if isinstance(name, str) else None
        legacy = cls.Config.ADDED_LATER if cls is not None else {}
        if legacy:
            doc = {**doc, "teacher": {**teacher, "params": {**legacy, **(teacher.get("params") or {})}}}
    return StudentConfig.model_validate(doc)


def _strict(config: type[M], params: dict[str, Any]) -> M:
    """Parameters validated as the JSON they came as, strictly: a number is never taken from a string or a
    boolean (``"simulations": "1000"`` is refused, as on the wire), an array is a tuple, and a number with no
    fraction is an integer (``1000.0``, as JSON Schema has it; a float parameter takes it all the same)."""
    return config.model_validate_json(json.dumps(_whole_numbers(params)), strict=True)


def _whole_numbers(value: Any) -> Any:
    if isinstance(value, float) and value.is_integer():
        return int(value)
    if isinstance(value, dict):
        return {k: _whole_numbers(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_whole_numbers(v) for v in value]
    return value


def _short(exc: ValidationError) -> str:
    parts = []
    for err in exc.errors():
        loc = ".".join(str(x) for x in err.get("loc", ())) or "(root)"
        parts.append(f"{loc}: {err.get('msg')}")
    return "; ".join(parts)


def resolve_config(config: StudentConfig) -> StudentConfig:
    """The same config with every default made explicit; ConfigError when it cannot run.

    Resolving twice gives the same config, so a client that repeats its request
    body is recognised however much of it it left to defaults.
    """
    teacher = build_teacher(config)
    estimator = None
    if teacher.estimator is not None:
        estimator = EstimatorSpec(name=teacher.estimator.name,
                                  params=teacher.estimator.config.model_dump(mode="json"))
    return config.model_copy(update={
        "teacher": TeacherSpec(name=config.teacher.name, params=teacher.config.model_dump(mode="json")),
        "estimator": estimator,
    })


__all__ = [
    "APPLIES",
    "APPLIES_DESCRIPTION",
    "COUNT_LATE",
    "DEFAULT_APPLIES",
    "MAX_DECIDE_EVERY",
    "Applies",
    "ConfigError",
    "Delivery",
    "EstimatorSpec",
    "StudentConfig",
    "TeacherSpec",
    "build_teacher",
    "default_seed",
    "resolve_config",
    "stored_config",
]
