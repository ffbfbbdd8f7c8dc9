"""Teachers of continuous curricula (thesis chapter 5, 5.2, B.4; reference 3.3).

They move a real-valued position ``x`` on the curriculum's grid (in grid steps,
``1 <= x <= steps``) by an increment ``inc`` (in grid steps) that the Adaptive
teacher grows and shrinks; the assigned ``level`` is ``round(x)`` and the
difficulty ``low + level * resolution``. The benchmark (Figure 5.3) uses
``resolution = 0.01``, an effective length ``N`` (``100 N`` steps), and a start
and initial increment of one effective unit (100 steps), as the reference.

Departure from the reference, in the Adaptive tree (``adaptive-cont``, both
specifications): **a saturated estimate is not worsening**
(``saturated_above`` = 0.95). The reference's tree tests ``ds > 0`` strictly,
so ``ds == 0`` reads as worsening. After a long enough run of successes the
EMA stops rising (at discount 0.8 it is pinned at 1 - 2e-16 in floating point
after about 165 outcomes), so ``ds`` is exactly 0, and a student who never
fails took the (s > 0.7, ds <= 0) leaf: decrement, every block, down to the
bottom of the range. On a range of 100 grid steps (``high`` 1, ``resolution``
0.01, ``increment`` 0.01), 400 successes in blocks of 3 ended at difficulty
0.01: the first decrement came at the 55th block (165 successes), from 0.80.
Here, on the s > 0.7 side, an estimate above ``saturated_above`` that did not
fall (``ds >= 0``) takes the (s > 0.7, ds > 0) leaf instead. An estimate that
cannot rise further cannot show improvement, and a level the estimate calls
mastered (above 0.95, the default mastery and graduation threshold) is not too
hard, which is what the tree's decrement answers (thesis 3.5: "if the student
is ever worsening (Δs < 0), the current task must be too difficult"; B.4 puts
the continuous tree's decrement on Δs < 0 too). The thesis leaves ``ds == 0``
unassigned; above 0.95 an EMA meets it only when saturated (a steady pattern
of outcomes with a failure in it settles below 0.95 at blocks of up to 8),
which the reference's figures never reach (``teachd bench continuous`` gives
the same numbers with and without the rule). A config stored before the
parameter existed reads it back null, the reference's rule (``ADDED_LATER``),
so its students decide and replay as they did.
"""

from __future__ import annotations

from typing import Any, ClassVar, Literal, cast

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from ..curriculum import ContinuousCurriculum
from ..estimators import Estimator
from .adaptive import MOVES, describe_branch, saturated_above_field, tree_leaf
from .adaptive import Leaf as Move
from .base import Teacher, TeacherConfig
from .incremental import IncrementalConfig

StepChange = Literal["keep", "shrink", "grow"]
#: The leaf code recorded when a saturated estimate took the (s > a, ds > b) leaf (``saturated_above``).
SATURATED = -2


class ContinuousTeacher(Teacher):
    curriculum_kind = "continuous"

    def init_batch(self, n_levels, seeds, start=None, increment=None):
        state = super().init_batch(n_levels, seeds)
        n = state["levels"].astype(np.float64)
        inc = np.broadcast_to(np.asarray(increment if increment is not None else 1.0, dtype=np.float64), n.shape)
        x = np.asarray(start, dtype=np.float64) if start is not None else inc.copy()
        x = np.clip(np.broadcast_to(x, n.shape), 1.0, n)
        state.update({"x": x.copy(), "inc": inc.copy(), "level": self._level(x, state["levels"])})
        return state

    def _init(self, n_levels, seeds):
        return {"level": np.ones(len(n_levels), dtype=np.int64)}

    def _init_one(self, curriculum, seed):
        if not isinstance(curriculum, ContinuousCurriculum):
            raise TypeError(f"teacher {self.name!r} has no initial state for a {curriculum.kind} curriculum")
        state = self.init_batch(np.array([curriculum.steps]), np.array([seed]),
                                start=np.array([curriculum.start_steps]),
                                increment=np.array([curriculum.increment_steps]))
        state["low"] = np.array([curriculum.low])
        state["resolution"] = np.array([curriculum.resolution])
        return state

    @staticmethod
    def _level(x, n_levels):
        return np.clip(np.rint(x).astype(np.int64), 1, n_levels)

    def override_batch(self, state, level):
        new_state = super().override_batch(state, level)
        new_state["x"] = new_state["level"].astype(np.float64)
        return new_state


class IncrementalContinuousTeacher(ContinuousTeacher):
    """Incremental on a continuous curriculum (thesis 5.2): advance by the fixed increment when mastered."""

    name = "incremental-cont"
    Config = IncrementalConfig
    config: IncrementalConfig
    default_estimator = "ema"
    estimator: Estimator

    def _step(self, state, est, outcomes):
        advance = self.estimator.mastered(est, self.config.tau)
        x = np.minimum(state["x"] + advance * state["inc"], state["levels"])
        estimate = dict(self.estimator.summary(est))
        estimate["mastered"] = advance.astype(np.float64)
        return self._level(x, state["levels"]), estimate, {"x": x}


class Leaf(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    move: Move
    step: StepChange = "keep"


#: The reference code's tree (``run_adp_cont``): it made the thesis figures.
REFERENCE_TREE: dict[str, Any] = {
    "splits": (0.7, 0.0), "shrink_factor": 0.65, "grow_factor": 1.5,
    "leaves": ({"move": "decrement", "step": "shrink"}, {"move": "stay", "step": "grow"},
               {"move": "decrement", "step": "keep"}, {"move": "increment", "step": "keep"})}
#: Thesis B.4 as written: shrink to 60% on (s > 0.7, ds < 0), grow by 50% on (s > 0.7, ds > 0).
THESIS_TREE: dict[str, Any] = {
    "splits": (0.7, 0.0), "shrink_factor": 0.6, "grow_factor": 1.5,
    "leaves": ({"move": "decrement", "step": "keep"}, {"move": "stay", "step": "keep"},
               {"move": "decrement", "step": "shrink"}, {"move": "increment", "step": "grow"})}


class AdaptiveContinuousConfig(TeacherConfig):
    splits: tuple[float, float] = Field(REFERENCE_TREE["splits"], description="thresholds on s and on ds")
    leaves: tuple[Leaf, Leaf, Leaf, Leaf] = Field(
        cast("tuple[Leaf, Leaf, Leaf, Leaf]", tuple(Leaf(**leaf) for leaf in REFERENCE_TREE["leaves"])),
        description="move and increment change for (s<=a, ds<=b), (s<=a, ds>b), (s>a, ds<=b), (s>a, ds>b)")
    shrink_factor: float = Field(REFERENCE_TREE["shrink_factor"], gt=0.0, lt=1.0)
    grow_factor: float = Field(REFERENCE_TREE["grow_factor"], gt=1.0, le=100.0)
    saturated_above: float | None = saturated_above_field("the range")

    #: A config stored before ``saturated_above`` took the reference's rule: ds == 0 is worsening.
    ADDED_LATER: ClassVar[dict[str, Any]] = {"saturated_above": None}


class AdaptiveContinuousTeacher(ContinuousTeacher):
    """Adaptive on a continuous curriculum: nine actions, a move times a change of increment (thesis 5.2.1).

    Same features and leaf index as the discrete tree (``adaptive``). A leaf
    first changes the increment (keep, ``x shrink_factor``, ``x grow_factor``)
    and then moves by the new increment, as the reference does ("shrink, then
    decrement by the new step").

    Two specifications exist. The default is the reference code's tree, which
    produced the figures: split 0.7; (s <= 0.7, ds <= 0) shrinks x 0.65 and
    decrements; (s <= 0.7, ds > 0) grows x 1.5 and stays; (s > 0.7, ds <= 0)
    decrements; (s > 0.7, ds > 0) increments. Thesis B.4 instead puts the
    shrink (to 60%) on (s > 0.7, ds < 0) and the grow (by 50%) on (s > 0.7,
    ds > 0); it is the preset ``adaptive-cont-thesis`` (``THESIS_TREE``).

    Either way a saturated estimate (above ``saturated_above``, not falling)
    takes the (s > 0.7, ds > 0) leaf, not the decrement (the module docstring's
    departure); its decision's branch says so.
    """

    name = "adaptive-cont"
    Config = AdaptiveContinuousConfig
    config: AdaptiveContinuousConfig
    default_estimator = "ema"
    estimator: Estimator

    def _init(self, n_levels, seeds):
        b = len(n_levels)
        return {"level": np.ones(b, dtype=np.int64), "last_s": np.zeros(b)}

    def _step(self, state, est, outcomes):
        cfg = self.config
        s = self.estimator.success(est)
        ds, leaf = tree_leaf(s, state["last_s"], cfg.splits)
        saturated = np.zeros(leaf.shape, dtype=bool)
        if cfg.saturated_above is not None:  # the departure: a saturated, steady estimate is not worsening
            saturated = (leaf == 2) & (s > cfg.saturated_above) & (ds >= 0.0)
            leaf = np.where(saturated, 3, leaf)
        moves = np.array([MOVES[lf.move] for lf in cfg.leaves], dtype=np.float64)
        factors = np.array([{"keep": 1.0, "shrink": cfg.shrink_factor, "grow": cfg.grow_factor}[lf.step]
                            for lf in cfg.leaves])
        n = state["levels"].astype(np.float64)
        inc = np.minimum(state["inc"] * factors[leaf], n)
        x = np.clip(state["x"] + moves[leaf] * inc, 1.0, n)
        estimate = {"success": s, "delta": ds, "leaf": np.where(saturated, SATURATED, leaf).astype(np.float64)}
        return self._level(x, state["levels"]), estimate, {"x": x, "inc": inc, "last_s": s.astype(np.float64)}

    def describe(self, estimate):
        if int(estimate["leaf"]) == SATURATED:
            estimate.pop("leaf")
            estimate["branch"] = (f"s > {self.config.splits[0]:g}, s > {self.config.saturated_above:g} and "
                                  "ds >= 0: saturated, read as ds > 0")
            return estimate
        return describe_branch(estimate, self.config.splits)
