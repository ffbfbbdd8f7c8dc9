"""The teacher-student curriculum learning teachers of Matiisen et al. (2019) (thesis 3.6, B.5; reference 3.6).

All four treat levels as unordered tasks and favour the one whose score is
changing fastest (Boltzmann over ``beta * |Q|``, or Thompson-like sampling).

Departures from the reference, both deliberate:

1. *What they observe.* The reference feeds them the student's hidden, exact
   success probability on the chosen level. A service only has the transcript,
   so here the score of a block is its empirical success rate (successes / T).
2. *The previous-score bug.* The reference's Online and Sampling store the
   reward ``r = score - prev`` where the previous score belongs (``xs[i] = r``),
   so ``r`` is measured against the last reward. Here ``prev`` is the score.

Defaults are the tuned values of thesis B.5 (the reference's function defaults).
The reference's Figure 3.7 cells plot alpha=0.1, beta=1, k=5 instead; pass those
as params to reproduce that variant.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from .. import rng
from .base import Teacher, TeacherConfig


def _boltzmann(q_abs_beta: np.ndarray, n_levels: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Sample a level per row from softmax(logits) over 1..N (logits (B, L), masked beyond N)."""
    valid = np.arange(q_abs_beta.shape[1]) < n_levels[:, None]
    logits = np.where(valid, q_abs_beta, -np.inf)
    p = np.exp(logits - logits.max(axis=1, keepdims=True))
    cdf = np.cumsum(p, axis=1)
    chosen = (cdf < u[:, None] * cdf[:, -1:]).sum(axis=1)
    return np.minimum(chosen, n_levels - 1) + 1


def _slope(t: np.ndarray, s: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Least-squares slope of s on t per row over the valid entries; 0 where undefined."""
    n = valid.sum(axis=1)
    nn = np.maximum(n, 1)
    tm = np.where(valid, t, 0.0).sum(axis=1) / nn
    sm = np.where(valid, s, 0.0).sum(axis=1) / nn
    dt = np.where(valid, t - tm[:, None], 0.0)
    var = (dt**2).sum(axis=1)
    cov = (dt * np.where(valid, s - sm[:, None], 0.0)).sum(axis=1)
    return np.where((n >= 2) & (var > 0), cov / np.where(var > 0, var, 1.0), 0.0)


def _score(outcomes: np.ndarray) -> np.ndarray:
    return np.asarray(outcomes, dtype=np.float64).mean(axis=1)


class _BoltzmannTeacher(Teacher):
    config: OnlineConfig | NaiveConfig | WindowConfig

    def _u(self, seeds, step):
        return rng.uniform(rng.key(seeds, rng.STREAM_TEACHER, step))

    def _choose(self, q, state_or_seeds, n_levels, step):
        return _boltzmann(self.config.beta * np.abs(q), n_levels, self._u(state_or_seeds, step))

    def _init_common(self, n_levels, seeds):
        b, n_max = len(n_levels), int(np.max(n_levels))
        q = np.zeros((b, n_max))
        return q, self._choose(q, seeds, n_levels, -1)


class OnlineConfig(TeacherConfig):
    alpha: float = Field(0.05, ge=0.0, le=1.0, description="EMA rate of Q")
    beta: float = Field(0.34, ge=0.0, le=100.0, description="Boltzmann inverse temperature over |Q|")


class MatiisenOnlineTeacher(_BoltzmannTeacher):
    """Online: r = score - previous score of the task; Q <- alpha r + (1 - alpha) Q."""

    name = "matiisen-online"
    Config = OnlineConfig
    config: OnlineConfig

    def _init(self, n_levels, seeds):
        q, level = self._init_common(n_levels, seeds)
        return {"level": level, "q": q, "prev": np.zeros_like(q)}

    def _step(self, state, est, outcomes):
        i, rows, a = state["level"] - 1, np.arange(len(state["level"])), self.config.alpha
        score = _score(outcomes)
        q, prev = state["q"].copy(), state["prev"].copy()
        r = score - prev[rows, i]
        q[rows, i] = a * r + (1 - a) * q[rows, i]
        prev[rows, i] = score
        nxt = self._choose(q, state["seed"], state["levels"], state["step"])
        return nxt, {"score": score, "reward": r}, {"q": q, "prev": prev}


class NaiveConfig(TeacherConfig):
    alpha: float = Field(0.16, ge=0.0, le=1.0)
    beta: float = Field(3.8, ge=0.0, le=100.0)
    k: int = Field(3, ge=1, le=1000, description="consecutive blocks on a task before its slope is taken")


class MatiisenNaiveTeacher(_BoltzmannTeacher):
    """Naive: train a task k blocks running, r = slope of those k scores, then choose again."""

    name = "matiisen-naive"
    Config = NaiveConfig
    config: NaiveConfig

    def _init(self, n_levels, seeds):
        q, level = self._init_common(n_levels, seeds)
        b = len(n_levels)
        return {"level": level, "q": q, "count": np.zeros(b, dtype=np.int64), "scores": np.zeros((b, self.config.k))}

    def _step(self, state, est, outcomes):
        cfg, rows = self.config, np.arange(len(state["level"]))
        i = state["level"] - 1
        scores = state["scores"].copy()
        scores[rows, state["count"]] = _score(outcomes)
        count = state["count"] + 1
        full = count >= cfg.k
        t = np.broadcast_to(np.arange(cfg.k, dtype=np.float64), scores.shape)
        r = _slope(t, scores, np.ones_like(scores, dtype=bool))
        q = state["q"].copy()
        q[rows, i] = np.where(full, cfg.alpha * r + (1 - cfg.alpha) * q[rows, i], q[rows, i])
        chosen = self._choose(q, state["seed"], state["levels"], state["step"])
        nxt = np.where(full, chosen, state["level"])
        return nxt, {"score": _score(outcomes)}, {"q": q, "count": np.where(full, 0, count), "scores": scores}


class WindowConfig(TeacherConfig):
    alpha: float = Field(0.26, ge=0.0, le=1.0)
    beta: float = Field(4.83, ge=0.0, le=100.0)
    k: int = Field(10, ge=1, le=1000, description="scores kept per task for the regression")


class MatiisenWindowTeacher(_BoltzmannTeacher):
    """Window: per task the last k (time, score); r = their regression slope (0 below 2 points)."""

    name = "matiisen-window"
    Config = WindowConfig
    config: WindowConfig

    def _init(self, n_levels, seeds):
        q, level = self._init_common(n_levels, seeds)
        shape = (*q.shape, self.config.k)
        return {"level": level, "q": q, "times": np.zeros(shape), "scores": np.zeros(shape),
                "filled": np.zeros(q.shape, dtype=np.int64)}

    def _step(self, state, est, outcomes):
        cfg, rows = self.config, np.arange(len(state["level"]))
        i = state["level"] - 1
        times, scores, filled = state["times"].copy(), state["scores"].copy(), state["filled"].copy()
        # FIFO: shift the chosen task's window left by one and append at the end.
        times[rows, i] = np.concatenate([times[rows, i, 1:], state["step"][:, None].astype(np.float64)], axis=1)
        scores[rows, i] = np.concatenate([scores[rows, i, 1:], _score(outcomes)[:, None]], axis=1)
        filled[rows, i] = np.minimum(filled[rows, i] + 1, cfg.k)
        valid = np.arange(cfg.k) >= (cfg.k - filled[rows, i])[:, None]
        r = _slope(times[rows, i], scores[rows, i], valid)
        q = state["q"].copy()
        q[rows, i] = cfg.alpha * r + (1 - cfg.alpha) * q[rows, i]
        nxt = self._choose(q, state["seed"], state["levels"], state["step"])
        return nxt, {"score": _score(outcomes), "reward": r}, {"q": q, "times": times, "scores": scores,
                                                               "filled": filled}


class SamplingConfig(TeacherConfig):
    k: int = Field(3, ge=1, le=1000, description="rewards kept per task")


class MatiisenSamplingTeacher(Teacher):
    """Sampling: per task the last k rewards; draw one per task (1 if none) and take the largest |r|.

    Thesis B.5 lists alpha = 0.1 for Sampling too, but the algorithm keeps raw
    rewards and has no moving average for alpha to act on, so it is not a
    parameter here. Ties go to the lowest level, as numpy's argmax in the reference.
    """

    name = "matiisen-sampling"
    Config = SamplingConfig
    config: SamplingConfig

    def _init(self, n_levels, seeds):
        b, n_max = len(n_levels), int(np.max(n_levels))
        state = {"prev": np.zeros((b, n_max)), "rewards": np.zeros((b, n_max, self.config.k)),
                 "filled": np.zeros((b, n_max), dtype=np.int64)}
        state["level"] = self._choose(state, seeds, n_levels, -1)
        return state

    def _choose(self, state, seeds, n_levels, step):
        _, n_max, k = state["rewards"].shape
        u = rng.uniform(rng.key(seeds, rng.STREAM_TEACHER, step), (n_max,))
        filled = state["filled"]
        pick = np.minimum((u * np.maximum(filled, 1)).astype(np.int64), np.maximum(filled - 1, 0))
        # Rewards sit at the end of each window: index k - filled + pick.
        sample = np.take_along_axis(state["rewards"], (k - filled + pick)[..., None] % k, axis=2)[..., 0]
        sample = np.where(filled > 0, sample, 1.0)
        sample = np.where(np.arange(n_max) < n_levels[:, None], np.abs(sample), -np.inf)
        return np.argmax(sample, axis=1).astype(np.int64) + 1

    def _step(self, state, est, outcomes):
        rows, i = np.arange(len(state["level"])), state["level"] - 1
        score = _score(outcomes)
        prev, rewards, filled = state["prev"].copy(), state["rewards"].copy(), state["filled"].copy()
        r = score - prev[rows, i]
        prev[rows, i] = score
        rewards[rows, i] = np.concatenate([rewards[rows, i, 1:], r[:, None]], axis=1)
        filled[rows, i] = np.minimum(filled[rows, i] + 1, self.config.k)
        fields = {"prev": prev, "rewards": rewards, "filled": filled}
        nxt = self._choose(fields, state["seed"], state["levels"], state["step"])
        return nxt, {"score": score, "reward": r}, fields
