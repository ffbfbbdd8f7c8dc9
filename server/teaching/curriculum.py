"""Curricula: what a teacher chooses among.

``DiscreteCurriculum``: levels ``1..levels`` (thesis chapter 3: task length n).
The continuous kind (thesis chapter 5) joins this union later.
"""

from __future__ import annotations

from typing import Annotated, Literal, Union

from pydantic import BaseModel, ConfigDict, Field

MAX_LEVELS = 1000


class DiscreteCurriculum(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    kind: Literal["discrete"] = "discrete"
    levels: int = Field(..., ge=1, le=MAX_LEVELS, description="number of levels; level N is the target task")


Curriculum = Annotated[Union[DiscreteCurriculum], Field(discriminator="kind")]
