"""Curricula: what a teacher chooses among.

* ``DiscreteCurriculum``: levels ``1..levels`` (thesis chapter 3: task length n).
* ``ContinuousCurriculum``: a difficulty in ``(low, high]`` on a grid of
  ``resolution`` (thesis chapter 5: Delta x = 0.01), with a start and an initial
  increment. Teachers work on the grid index ``level`` in ``1..steps``; the
  difficulty is ``low + level * resolution`` (``difficulty_of``).

Both are grids of levels ``1..size`` (``levels``, or ``steps``).
``grid_level(level, difficulty, purpose)`` maps what a trial or an override
gives (a level, a difficulty, or both) to a grid level, or refuses it with a
``ValueError`` that names the field and, by ``purpose``, what to send instead.
A difficulty maps to the nearest grid index ``round((difficulty - low) /
resolution)``, which must lie in ``1..steps`` (the difficulty within half a grid
step of ``(low, high]``; NaN and infinities lie outside); a level and a
difficulty given together must name the same index. A discrete curriculum takes
levels only.

A discrete curriculum may carry, per level, the task parameters a rig runs at it
(``params``: one JSON object per level, level 1 first), so a rig needs no table
of its own; absent, the curriculum serialises as it did before there were any
(a config's hash is unchanged).
"""

from __future__ import annotations

import math
import numbers
from enum import Enum
from typing import Annotated, Any, Literal, Union

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, model_validator

MAX_LEVELS = 1000
MAX_STEPS = 100_000


class Purpose(Enum):
    """What a level or difficulty is given for; a refusal says what to send instead."""

    SET = "set"  # an override: the level or difficulty to set
    REPORT = "report"  # a trial: the level or difficulty it ran at

    @property
    def in_range(self) -> str:
        """What to send instead of a difficulty outside the range."""
        if self is Purpose.SET:
            return "set a difficulty within it"
        return "report the difficulty the rig delivered"


def _whole(value: Any) -> Any:
    if type(value) is int:  # nearly always: at once (the ABC check below costs a microsecond, per trial posted)
        return value
    if isinstance(value, float) and value.is_integer():
        return int(value)
    if isinstance(value, numbers.Integral) and not isinstance(value, (int, bool)):  # numpy's, from Python callers
        return int(value)
    return value


#: Makes an ``int`` field take an integer as JSON Schema has it: a number with no fraction, ``2.0`` as well as
#: ``2`` (JSON has one number type); in a strict model still never a string or a boolean. It goes after the
#: field's constraints, ``Annotated[int, Field(ge=1), WHOLE]``: before them, pydantic's JSON Schema loses them.
WHOLE = BeforeValidator(_whole)


def _kind_required(schema: dict[str, Any]) -> None:
    """In JSON Schema, ``kind`` is required: the union picks its member by it, so a body must name it (the default
    is for Python callers, who name the class instead)."""
    schema["properties"]["kind"].pop("default", None)
    schema["required"] = ["kind", *(name for name in schema.get("required", []) if name != "kind")]


class _Grid(BaseModel):
    """What both kinds share: levels ``1..size`` and the mapping of a level and/or difficulty onto them.

    Strict: a number is never taken from a string or a boolean (an int is a float, as JSON has one number type).
    """

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, json_schema_extra=_kind_required)

    @property
    def size(self) -> int:
        """Number of grid levels: assignments are ``1..size``."""
        raise NotImplementedError

    def grid_level(self, level: int | None, difficulty: float | None, purpose: Purpose = Purpose.SET) -> int:
        """The grid level that ``level``, ``difficulty`` or both name; ``ValueError`` names the field."""
        if difficulty is None:
            if level is None:
                raise ValueError(f"give level or difficulty (the level or the difficulty to {purpose.value})")
            if not 1 <= level <= self.size:
                raise ValueError(f"level: {level} is outside this student's levels 1..{self.size}")
            return level
        grid = self._grid_of(difficulty, purpose)
        if level is not None and level != grid:
            raise ValueError(f"level {level} and difficulty {difficulty:g} (grid level {grid}) disagree: "
                             "send the difficulty alone, or a level and difficulty of the same grid point")
        return grid

    def _grid_of(self, difficulty: float, purpose: Purpose) -> int:
        raise NotImplementedError


class DiscreteCurriculum(_Grid):
    kind: Literal["discrete"] = "discrete"
    levels: Annotated[int, Field(ge=1, le=MAX_LEVELS), WHOLE] = Field(
        ..., description="number of levels; level N is the target task")
    params: list[dict[str, Any]] | None = Field(
        None, exclude_if=lambda v: v is None, max_length=MAX_LEVELS,
        description="the task parameters a rig runs at each level (one JSON object per level, level 1 first: "
        "`[{\"contrast\": 1.0}, {\"contrast\": 0.5}, ...]`), returned with the assignment as `params`; bounded "
        "as one free-JSON field")

    @model_validator(mode="after")
    def _one_per_level(self):
        if self.params is not None and len(self.params) != self.levels:
            raise ValueError(f"params: {len(self.params)} objects for {self.levels} levels; give one JSON object "
                             "per level, level 1 first")
        return self

    @property
    def size(self) -> int:
        return self.levels

    def _grid_of(self, difficulty: float, purpose: Purpose) -> int:
        raise ValueError(f"difficulty: this student's curriculum is discrete: {purpose.value} level "
                         f"(1..{self.size}), not difficulty")


class ContinuousCurriculum(_Grid):
    kind: Literal["continuous"] = "continuous"
    low: float = Field(0.0, description="difficulty below the first grid point")
    high: float = Field(..., description="target difficulty (the final task)")
    resolution: float = Field(0.01, gt=0.0, description="grid spacing of the difficulty (thesis Delta x)")
    start: float | None = Field(None, description="first difficulty; default low + increment")
    increment: float = Field(1.0, gt=0.0, description="initial increment of the difficulty")

    @model_validator(mode="after")
    def _check(self):
        if self.high <= self.low:
            raise ValueError("high must exceed low")
        if not math.isfinite((self.high - self.low) / self.resolution) or not 1 <= self.steps <= MAX_STEPS:
            raise ValueError(f"(high - low) / resolution must be between 1 and {MAX_STEPS} grid steps")
        start = self.start if self.start is not None else self.low + self.increment
        if not self.low < start <= self.high:
            raise ValueError("start must lie in (low, high]")
        return self

    @property
    def steps(self) -> int:
        return round((self.high - self.low) / self.resolution)

    @property
    def size(self) -> int:
        return self.steps

    def to_steps(self, difficulty: float) -> float:
        return (difficulty - self.low) / self.resolution

    def difficulty_of(self, level: int) -> float:
        """The difficulty of grid level ``level``: ``low + level * resolution``."""
        return self.low + level * self.resolution

    def _grid_of(self, difficulty: float, purpose: Purpose) -> int:
        steps = self.to_steps(difficulty) if math.isfinite(difficulty) else math.nan
        grid = round(steps) if math.isfinite(steps) else 0  # a huge difficulty: outside, not OverflowError
        if not 1 <= grid <= self.steps:
            raise ValueError(f"difficulty: {difficulty:g} is outside this student's range ({self.low:g}, "
                             f"{self.high:g}] (grid step {self.resolution:g}): {purpose.in_range}")
        return grid

    @property
    def start_steps(self) -> float:
        return self.to_steps(self.start if self.start is not None else self.low + self.increment)

    @property
    def increment_steps(self) -> float:
        return self.increment / self.resolution


Curriculum = Annotated[Union[DiscreteCurriculum, ContinuousCurriculum], Field(discriminator="kind")]  # noqa: UP007
