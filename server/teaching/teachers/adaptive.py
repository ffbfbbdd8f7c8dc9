"""Adaptive teacher, discrete (thesis 3.5 and Figure 3.5; reference 3.3).

A first-order decision tree on the success estimate ``s`` and its change since
the last decision ``ds = s - s_prev`` (``s_prev`` starts at 0). Leaf index
``2 * [s > split_s] + [ds > split_ds]`` (strict ``>``: ``ds == 0`` counts as
worsening, as in the reference) selects an action from ``leaves``. The default
tree is the reference's ``splits=[0.8, 0]``, ``dec_to_idx=[0, 1, 0, 2]``:

=========  =========  ==========
s          ds         action
=========  =========  ==========
<= 0.8     <= 0       decrement
<= 0.8     > 0        stay
> 0.8      <= 0       decrement
> 0.8      > 0        increment
=========  =========  ==========

The estimate comes from any estimator (EMA with discount 0.8 by default). The
reference's first call returns level 1 before any trial; here that is ``init``.

``band`` (off by default) adds a dead zone on ``s``: for ``low <= s <= high``
the teacher stays, whatever ``ds``. It ports the reference's deep-RL tree
(spec 5.3: increment when ``s > 0.70`` and not falling, stay when ``s > 0.70``
and falling, decrement when ``s < 0.65`` and falling, stay otherwise) as
``splits=[0.675, 0]``, ``leaves=[decrement, stay, stay, increment]``,
``band=[0.65, 0.70]``; exactly, except that the reference counts ``ds == 0``
as not falling where this tree counts it as falling (strict ``>``, above).

Departure from the reference: **a saturated estimate is not worsening**
(``saturated_above`` = 0.95), as in ``adaptive-cont`` (``continuous``). The
reference's strict ``ds > 0`` reads ``ds == 0`` as worsening, and an EMA
stops moving once a run of successes saturates it (at discount 0.8 it is
pinned at 1 - 2e-16 after about 165 outcomes): from then on a student who
never fails took the (s > 0.8, ds <= 0) leaf, decrement, every block. A
curriculum long enough for the student to get there before the final level
(more than about 22 levels in blocks of 8, 55 in blocks of 3, 160 in blocks
of 1) walked a perfect student back to level 1; the graduation hold
(``teachers.base``) protects only a student already graduated. Here, on the
s > 0.8 side, an estimate above ``saturated_above`` that did not fall
(``ds >= 0``) takes the (s > 0.8, ds > 0) leaf. An estimate that cannot rise
cannot show improvement, and a level the estimate calls mastered (above 0.95,
the default mastery and graduation threshold) is not too hard, which is what
the decrement answers (thesis 3.5: "if the student is ever worsening
(Δs < 0), the current task must be too difficult"); the thesis leaves
``ds == 0`` unassigned. Above 0.95 an EMA meets ``ds == 0`` only when
saturated, which the Figure 3.7 grid never reaches (its table is the same
with and without the rule). The decision's branch names the rule. A config
stored before the parameter reads it back null, the reference's rule
(``ADDED_LATER``), so its students decide and replay as they did.
"""

from __future__ import annotations

from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import Field, model_validator

from ..estimators import Estimator
from .base import DECREMENT, INCREMENT, STAY, Teacher, TeacherConfig

Leaf = Literal["decrement", "stay", "increment"]
#: A leaf's move, in levels (discrete) or increments (continuous).
MOVES = {"decrement": DECREMENT - 1, "stay": STAY - 1, "increment": INCREMENT - 1}


def tree_leaf(s: np.ndarray, last_s: np.ndarray, splits) -> tuple[np.ndarray, np.ndarray]:
    """The first-order tree's features and leaf: ``ds = s - last_s``, leaf ``2 [s > a] + [ds > b]``.

    Strict ``>``: ``ds == 0`` counts as worsening, as in the reference. Shared by
    the discrete and the continuous Adaptive teachers.
    """
    ds = s - last_s
    return ds, 2 * (s > splits[0]) + (ds > splits[1])


#: The leaf index of the dead band (``AdaptiveConfig.band``).
IN_BAND = -1
#: The leaf code recorded when a saturated estimate took the (s > a, ds > b) leaf (``saturated_above``).
SATURATED = -2


def saturated(leaf: np.ndarray, s: np.ndarray, ds: np.ndarray, above: float | None) -> np.ndarray:
    """Where the (s > a, ds <= b) leaf holds an estimate above ``above`` that did not fall (``ds >= 0``): a
    saturated estimate, which cannot rise and so cannot show improvement (``saturated_above``); none if null."""
    if above is None:
        return np.zeros(leaf.shape, dtype=bool)
    return (leaf == 2) & (s > above) & (ds >= 0.0)


def describe_branch(estimate: dict, splits, band=None, saturated_above: float | None = None) -> dict:
    """Replace the numeric ``leaf`` of an estimate by the branch it names."""
    a, b = splits
    leaf = int(estimate.pop("leaf"))
    if leaf == IN_BAND:
        estimate["branch"] = f"{band[0]:g} <= s <= {band[1]:g}: dead band"
    elif leaf == SATURATED:
        estimate["branch"] = f"s > {a:g}, s > {saturated_above:g} and ds >= 0: saturated, read as ds > 0"
    else:
        estimate["branch"] = f"s {'>' if leaf >= 2 else '<='} {a:g}, ds {'>' if leaf % 2 else '<='} {b:g}"
    return estimate


def saturated_above_field(walked: str) -> Any:
    """The ``saturated_above`` parameter of both Adaptive trees (discrete and continuous): one rule, one text."""
    return Field(0.95, gt=0.0, lt=1.0, description="on the s > splits[0] side, an estimate above this that did not "
                 "fall (ds >= 0) reads as improving, the (s > a, ds > b) leaf: a saturated estimate (an EMA pinned "
                 "at 1 after a run of successes) cannot rise, and the reference's strict ds > 0 read its ds == 0 as "
                 f"worsening and walked a student who never failed down {walked}; null: the reference's rule")


class AdaptiveConfig(TeacherConfig):
    splits: tuple[float, float] = Field((0.8, 0.0), description="thresholds on s and on ds")
    leaves: tuple[Leaf, Leaf, Leaf, Leaf] = Field(
        ("decrement", "stay", "decrement", "increment"),
        description="actions for (s<=a, ds<=b), (s<=a, ds>b), (s>a, ds<=b), (s>a, ds>b)")
    band: tuple[float, float] | None = Field(
        None, description="[low, high] around the split on s where the teacher stays, whatever ds (a dead band; "
        "low <= splits[0] <= high); null: none")
    saturated_above: float | None = saturated_above_field("the levels")

    #: A config stored before ``saturated_above`` took the reference's rule: ds == 0 is worsening.
    ADDED_LATER: ClassVar[dict[str, Any]] = {"saturated_above": None}

    @model_validator(mode="after")
    def _band_holds_the_split(self) -> AdaptiveConfig:
        if self.band is not None and not self.band[0] <= self.splits[0] <= self.band[1]:
            raise ValueError(f"band: [{self.band[0]:g}, {self.band[1]:g}] must hold the split on s "
                             f"(splits[0] = {self.splits[0]:g}), low <= split <= high")
        return self


class AdaptiveTeacher(Teacher):
    name = "adaptive"
    Config = AdaptiveConfig
    config: AdaptiveConfig
    default_estimator = "ema"
    estimator: Estimator

    def _init(self, n_levels, seeds):
        b = len(n_levels)
        return {"level": np.ones(b, dtype=np.int64), "last_s": np.zeros(b)}

    def _step(self, state, est, outcomes):
        s = self.estimator.success(est)
        ds, leaf = tree_leaf(s, state["last_s"], self.config.splits)
        steady = saturated(leaf, s, ds, self.config.saturated_above)  # the departure: not worsening
        leaf = np.where(steady, 3, leaf)
        move = np.array([MOVES[a] for a in self.config.leaves], dtype=np.int64)[leaf]
        leaf = np.where(steady, SATURATED, leaf)
        if self.config.band is not None:
            low, high = self.config.band
            in_band = (s >= low) & (s <= high)
            move = np.where(in_band, MOVES["stay"], move)
            leaf = np.where(in_band, IN_BAND, leaf)
        estimate = {"success": s, "delta": ds, "leaf": leaf.astype(np.float64)}
        return state["level"] + move, estimate, {"last_s": s.astype(np.float64)}

    def describe(self, estimate):
        return describe_branch(estimate, self.config.splits, self.config.band, self.config.saturated_above)
