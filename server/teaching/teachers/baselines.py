"""Baselines (reference 3.7): a uniformly random level every block, and no curriculum at all."""

from __future__ import annotations

import numpy as np

from .. import rng
from .base import Teacher


class RandomTeacher(Teacher):
    """A level drawn uniformly from 1..N before every block."""

    name = "random"

    def _draw(self, seeds, n_levels, step):
        u = rng.uniform(rng.key(seeds, rng.STREAM_TEACHER, step))
        return np.minimum((u * n_levels).astype(np.int64) + 1, n_levels)

    def _init(self, n_levels, seeds):
        return {"level": self._draw(seeds, n_levels, -1)}

    def _step(self, state, est, outcomes):
        return self._draw(state["seed"], state["levels"], state["step"]), {}, {}


class FinalTeacher(Teacher):
    """Always the final level: training without a curriculum."""

    name = "final"

    def _init(self, n_levels, seeds):
        return {"level": np.asarray(n_levels, dtype=np.int64).copy()}

    def _step(self, state, est, outcomes):
        return state["levels"], {}, {}
