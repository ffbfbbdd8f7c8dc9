"""The fixed teacher: a stated schedule of levels, the same for every subject (control animals).

``schedule`` is a list of steps ``[level, trials]``: run ``level`` for ``trials``
counted trials, then the next step; the last step's ``trials`` is ``null``
(that level until the end). ``[[1, 200], [2, 300], [3, null]]``: level 1 for
200 counted trials, level 2 for the next 300, then level 3.

Counted trials are the engine's: trials at the assigned level whose outcome
counts (rule 1 and 2 of ``engine``). The level changes only at a decision, so
every step's ``trials`` must be a whole number of blocks (``decide_every``);
the schedule is then followed to the trial. A block end (rule 5) cuts a short
block: the step then ends at the first decision at or past its count, and the
trials past it count toward the next step, so the later steps still end where
the schedule puts them (with ``decide_every`` 1 a block end changes nothing).

It never adapts and never graduates (``graduated`` stays false: the schedule
says when training ends). Every decision's estimate says where in the schedule
the student is (``step``, ``trials_in_step``, ``step_trials``) and why the
level is what it is (``rule``). An override moves the schedule to the first
step at the overridden level, counted from zero (a level the schedule lacks: to
the first step at a higher level, else the last, which takes over at the next
decision).
"""

from __future__ import annotations

from typing import Annotated, Any

import numpy as np
from pydantic import Field

from ..curriculum import WHOLE, DiscreteCurriculum
from .base import Teacher, TeacherConfig

MAX_STEPS = 1000
OPEN = -1  # the last step's trials: until the end

Step = tuple[Annotated[int, Field(ge=1), WHOLE], Annotated[int, Field(ge=1), WHOLE] | None]


class FixedConfig(TeacherConfig):
    schedule: tuple[Step, ...] = Field(
        (), max_length=MAX_STEPS,
        description="steps [level, trials]: run level for that many counted trials, then the next step; the "
                    "last step's trials is null (that level until the end). E.g. [[1, 200], [2, 300], [3, null]]. "
                    "Each count a multiple of decide_every")


class FixedTeacher(Teacher):
    name = "fixed"
    Config = FixedConfig
    config: FixedConfig

    def __init__(self, *args: Any, **kwargs: Any):
        super().__init__(*args, **kwargs)
        steps = self.config.schedule or ((1, None),)
        self._levels = np.array([level for level, _ in steps], dtype=np.int64)
        self._counts = np.array([OPEN if n is None else n for _, n in steps], dtype=np.int64)

    def check(self, curriculum, decide_every: int) -> None:
        schedule = self.config.schedule
        if not schedule:
            raise ValueError("schedule: give the schedule, e.g. [[1, 200], [2, 300], [3, null]]: level 1 for 200 "
                             "counted trials, then level 2 for 300, then level 3 until the end")
        if not isinstance(curriculum, DiscreteCurriculum):
            raise ValueError("schedule: the fixed teacher runs discrete curricula")
        for i, (level, trials) in enumerate(schedule):
            where = f"schedule[{i}]"
            if level > curriculum.levels:
                raise ValueError(f"{where}: level {level} is outside the curriculum's levels 1..{curriculum.levels}")
            last = i == len(schedule) - 1
            if trials is None and not last:
                raise ValueError(f"{where}: only the last step runs until the end (trials null); give this step "
                                 "its number of trials")
            if trials is not None and last:
                raise ValueError(f"{where}: the last step runs until the end: write [{level}, null]")
            if trials is not None and trials % decide_every:
                raise ValueError(f"{where}: {trials} trials is not a whole number of blocks of decide_every "
                                 f"{decide_every} (the level changes only at a decision): make it a multiple of "
                                 f"{decide_every}, or set decide_every to 1")

    def _init(self, n_levels, seeds):
        b = len(n_levels)
        return {"level": np.full(b, self._levels[0], dtype=np.int64), "step_index": np.zeros(b, dtype=np.int64),
                "in_step": np.zeros(b, dtype=np.int64)}

    def _step(self, state, est, outcomes):
        index, done = state["step_index"], state["in_step"] + outcomes.shape[1]
        for _ in range(len(self._counts)):  # past every step the block completes (each at most once)
            count = self._counts[index]
            over = (count != OPEN) & (done >= count)
            if not over.any():
                break
            done, index = np.where(over, done - count, done), np.where(over, index + 1, index)
        estimate = {"step": (index + 1).astype(np.float64), "trials_in_step": done.astype(np.float64),
                    "step_trials": self._counts[index].astype(np.float64)}
        return self._levels[index], estimate, {"step_index": index, "in_step": done}

    def _mastered(self, state, estimate):
        return np.zeros(len(state["level"]), dtype=bool)  # the schedule, not the student, ends training

    def override_batch(self, state, level):
        new_state = super().override_batch(state, level)
        index = np.array([self._step_of(int(lv)) for lv in new_state["level"]], dtype=np.int64)
        new_state.update({"step_index": index, "in_step": np.zeros_like(index)})
        return new_state

    def _step_of(self, level: int) -> int:
        """The schedule step an override to ``level`` continues from (see the module docstring)."""
        for want in (self._levels == level, self._levels > level):
            hits = np.flatnonzero(want)
            if hits.size:
                return int(hits[0])
        return len(self._levels) - 1

    def describe(self, estimate: dict[str, Any]) -> dict[str, Any]:
        step, done, count = int(estimate["step"]), int(estimate["trials_in_step"]), int(estimate["step_trials"])
        level = int(self._levels[step - 1])
        span = "until the end" if count == OPEN else f"for {count} counted trials ({done} done)"
        return {"step": step, "trials_in_step": done, "step_trials": None if count == OPEN else count,
                "rule": f"schedule step {step} of {len(self._levels)}: level {level} {span}"}
