"""Simulated sequence-learning students (thesis 3.1, 5.1), many at once.

``SequenceStudents`` holds B thesis learners, each with its own bias (one eps,
or one per step, possibly drawn from N(mu, sigma) per step) and its own seed. A
student's randomness depends only on its seed and how many blocks it has
trained, so a student behaves the same alone or inside any batch, in-process
or driven through the daemon.
"""

from __future__ import annotations

import numpy as np

from server.teaching import learner_model as lm
from server.teaching import rng


class SequenceStudents:
    def __init__(self, eps, n_max: int, seeds, lr: float = lm.LEARNING_RATE, reward: float = lm.REWARD,
                 episodes: int = lm.EPISODES_PER_INTERACTION, k_step: int = 1):
        seeds = np.asarray(seeds, dtype=np.int64)
        eps = np.asarray(eps, dtype=np.float64)
        if eps.ndim == 1:
            eps = np.repeat(eps[:, None], n_max, axis=1)
        if eps.shape != (len(seeds), n_max):
            raise ValueError(f"eps must have shape ({len(seeds)},) or ({len(seeds)}, {n_max}), "
                             f"not {eps.shape}")
        self.eps, self.seeds = eps, seeds
        self.q = np.zeros_like(eps)
        self.blocks = np.zeros(len(seeds), dtype=np.int64)
        self.lr, self.reward, self.episodes, self.k_step = lr, reward, episodes, k_step

    @classmethod
    def continuous(cls, eps, effective_length: int, seeds, resolution: float = 0.01,
                   **kw) -> SequenceStudents:
        """The K-step student of thesis 5.1: ``length / dx`` steps of bias ``eps_dx``, ``K = 1 / dx``."""
        steps = round(effective_length / resolution)
        return cls(lm.continuous_eps(eps, resolution), steps, seeds, k_step=round(1 / resolution), **kw)

    @classmethod
    def heterogeneous(cls, mu, sigma, n_max: int, seeds, **kw) -> SequenceStudents:
        """One eps per step drawn iid from N(mu, sigma) (reference: ``NormalDist(loc, scale)``)."""
        seeds = np.asarray(seeds, dtype=np.int64)
        z = rng.normal(rng.key(seeds, rng.STREAM_STUDENT, -1), (n_max,))
        eps = np.asarray(mu, dtype=np.float64)[..., None] + np.asarray(sigma)[..., None] * z
        return cls(eps, n_max, seeds, **kw)

    def __len__(self) -> int:
        return len(self.seeds)

    def train(self, levels) -> np.ndarray:
        """One block of ``episodes`` episodes per student at ``levels``; returns outcomes (B, T) as int8."""
        levels = np.asarray(levels, dtype=np.int64)
        key = rng.key(self.seeds, rng.STREAM_STUDENT, self.blocks)
        u = rng.uniform(key, (self.episodes, self.q.shape[1]))
        outcomes, self.q = lm.run_block(self.q, self.eps, levels, u, self.lr, self.reward, self.k_step)
        self.blocks += 1
        return outcomes.astype(np.int8)

    def log_success(self, levels) -> np.ndarray:
        return lm.log_success(self.q, self.eps, levels)

    def trained(self, goal) -> np.ndarray:
        """The benchmark criterion: on the final level, true log s_N > -0.05 (reference 2.3)."""
        return self.log_success(goal) > lm.TRAINED_LOG_SUCCESS

    def keep(self, mask) -> None:
        """Drop the students where ``mask`` is False."""
        for name in ("eps", "seeds", "q", "blocks"):
            setattr(self, name, getattr(self, name)[mask])
