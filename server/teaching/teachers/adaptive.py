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
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from .base import DECREMENT, INCREMENT, STAY, Teacher, TeacherConfig

Leaf = Literal["decrement", "stay", "increment"]
_CODES = {"decrement": DECREMENT, "stay": STAY, "increment": INCREMENT}


class AdaptiveConfig(TeacherConfig):
    splits: tuple[float, float] = Field((0.8, 0.0), description="thresholds on s and on ds")
    leaves: tuple[Leaf, Leaf, Leaf, Leaf] = Field(
        ("decrement", "stay", "decrement", "increment"),
        description="actions for (s<=a, ds<=b), (s<=a, ds>b), (s>a, ds<=b), (s>a, ds>b)")


class AdaptiveTeacher(Teacher):
    name = "adaptive"
    Config = AdaptiveConfig
    default_estimator = "ema"

    def _init(self, n_levels, seeds):
        b = len(n_levels)
        return {"level": np.ones(b, dtype=np.int64), "last_s": np.zeros(b)}

    def _step(self, state, est, outcomes):
        s = self.estimator.success(est)
        ds = s - state["last_s"]
        split_s, split_ds = self.config.splits
        leaf = 2 * (s > split_s) + (ds > split_ds)
        codes = np.array([_CODES[a] for a in self.config.leaves], dtype=np.int64)
        move = codes[leaf] - 1
        estimate = {"success": s, "delta": ds, "leaf": leaf.astype(np.float64)}
        return state["level"] + move, estimate, {"last_s": s.astype(np.float64)}

    def describe(self, estimate):
        a, b = self.config.splits
        leaf = int(estimate.pop("leaf"))
        estimate["branch"] = f"s {'>' if leaf >= 2 else '<='} {a:g}, ds {'>' if leaf % 2 else '<='} {b:g}"
        return estimate
