"""Curricula: what a teacher chooses among.

* ``DiscreteCurriculum``: levels ``1..levels`` (thesis chapter 3: task length n).
* ``ContinuousCurriculum``: a difficulty in ``(low, high]`` on a grid of
  ``resolution`` (thesis chapter 5: Delta x = 0.01), with a start and an initial
  increment. Teachers work on the grid index ``level`` in ``1..steps``; the
  difficulty is ``low + level * resolution``.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, model_validator

MAX_LEVELS = 1000
MAX_STEPS = 100_000


class DiscreteCurriculum(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    kind: Literal["discrete"] = "discrete"
    levels: int = Field(..., ge=1, le=MAX_LEVELS, description="number of levels; level N is the target task")


class ContinuousCurriculum(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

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

    def to_steps(self, difficulty: float) -> float:
        return (difficulty - self.low) / self.resolution

    @property
    def start_steps(self) -> float:
        return self.to_steps(self.start if self.start is not None else self.low + self.increment)

    @property
    def increment_steps(self) -> float:
        return self.increment / self.resolution


Curriculum = Annotated[Union[DiscreteCurriculum, ContinuousCurriculum], Field(discriminator="kind")]  # noqa: UP007
