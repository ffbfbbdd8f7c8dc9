"""Incremental teacher (thesis 3.3, Algorithm 2; reference 3.1, 3.2, 3.4).

Start at level 1; after each block, advance one level when the estimator calls
the current level mastered at ``tau``; never go back. With the EMA estimator this
is the reference's ``TeacherExpIncremental`` (tau 0.95, discount 0.8), with the
Beta window ``TeacherBetaIncremental``, with the particle filter
``TeacherParticleIncremental``.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from ..estimators import Estimator
from .base import Teacher, TeacherConfig


class IncrementalConfig(TeacherConfig):
    tau: float = Field(0.95, gt=0.0, lt=1.0, description="success rate beyond which the student advances")


class IncrementalTeacher(Teacher):
    name = "incremental"
    Config = IncrementalConfig
    config: IncrementalConfig
    default_estimator = "ema"
    estimator: Estimator

    def _init(self, n_levels, seeds):
        return {"level": np.ones(len(n_levels), dtype=np.int64)}

    def _step(self, state, est, outcomes):
        advance = self.estimator.mastered(est, self.config.tau)
        estimate = dict(self.estimator.summary(est))
        estimate["mastered"] = advance.astype(np.float64)
        return state["level"] + advance, estimate, {}
