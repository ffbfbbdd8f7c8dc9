"""Success-rate estimators over a student's transcript (thesis appendix A; reference 3.1-3.4).

An estimator turns the outcomes a student produced on the level it was given
into an estimate of its success rate on that level and a verdict: is the level
mastered at threshold ``tau``? The contract, shared by every estimator:

* State is a ``BatchState`` (dict of arrays with a leading batch axis), created
  by ``init_batch`` and replaced, never mutated, by ``update_batch``.
* ``update_batch(state, level, outcomes, step)`` consumes one block of outcomes
  (shape ``(B, T)``, 1 = success) observed on ``level`` at decision number
  ``step``; its randomness, if any, is a pure function of (seed, step).
* Cost per update does not grow with the transcript: EMA and Beta are O(T),
  the particle filter O(M T N).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from typing import ClassVar

import numpy as np
from pydantic import BaseModel, ConfigDict, Field
from scipy.special import betainc

from . import learner_model as lm
from . import rng
from .state import BatchState


class EstimatorConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Estimator(ABC):
    """One short base: configure, init, update, read."""

    name: ClassVar[str]
    Config: ClassVar[type[EstimatorConfig]]
    #: An instance of ``Config``; each subclass narrows the type to its own config class.
    config: EstimatorConfig

    def __init__(self, config: EstimatorConfig | dict | None = None):
        self.config = config if isinstance(config, self.Config) else self.Config.model_validate(config or {})

    @abstractmethod
    def init_batch(self, n_levels: np.ndarray, seeds: np.ndarray) -> BatchState: ...

    @abstractmethod
    def update_batch(self, state: BatchState, level: np.ndarray, outcomes: np.ndarray, step: np.ndarray
                     ) -> BatchState: ...

    @abstractmethod
    def success(self, state: BatchState) -> np.ndarray:
        """Point estimate of the success rate on the level last observed, shape (B,)."""

    def mastered(self, state: BatchState, tau: float) -> np.ndarray:
        """Is the level last observed mastered at threshold ``tau``? Default: the estimate exceeds it."""
        return self.success(state) > tau

    def summary(self, state: BatchState) -> dict[str, np.ndarray]:
        """What a decision rested on, for the record (arrays of shape (B,))."""
        return {"success": self.success(state)}


class EMAConfig(EstimatorConfig):
    discount: float = Field(0.8, ge=0.0, lt=1.0, description="weight on the past estimate")


class EMAEstimator(Estimator):
    """Exponential moving average of outcomes (thesis A.2).

    ``s <- (1 - discount) * x + discount * s`` per outcome, starting from 0, never
    reset when the level changes. Departure from the thesis text: A.2 writes the
    weight ``gamma`` on the *new* outcome and recommends 0.7 or 0.3; the reference
    code, which made the figures, puts 0.8 on the *past* (B.1, "gamma = 0.8"). We
    follow the code.
    """

    name = "ema"
    Config = EMAConfig
    config: EMAConfig

    def init_batch(self, n_levels, seeds):
        return {"avg": np.zeros(len(n_levels))}

    def update_batch(self, state, level, outcomes, step):
        d = self.config.discount
        avg = state["avg"].copy()
        for x in np.asarray(outcomes, dtype=np.float64).T:
            avg = (1 - d) * x + d * avg
        return {"avg": avg}

    def success(self, state):
        return state["avg"]


class BetaWindowConfig(EstimatorConfig):
    tau: float = Field(0.95, gt=0.0, lt=1.0, description="threshold the window sizes are derived from")
    conf: float = Field(0.5, gt=0.0, lt=1.0, description="posterior probability of s > tau required")
    max_m_factor: int = Field(3, ge=1, le=20, description="k_high = max_m_factor * k_low")


class BetaWindowEstimator(Estimator):
    """Beta posterior over the last k outcomes on the current level (thesis A.3, reference 3.2).

    With a uniform prior, ``P(s > tau | last k) = 1 - I_tau(1 + n1, 1 + n0)``. The
    level is mastered when that reaches ``conf`` for any window ``k`` in
    ``[k_low, min(k_high, outcomes since the level changed)]``, with
    ``k_low = floor(log(1 - conf) / log(tau) - 1)`` (12 at the defaults) and
    ``k_high = max_m_factor * k_low`` (36). The buffer is cleared whenever the level
    changes (the reference clears it on increment, the only change its Incremental
    teacher makes). Only the last ``k_high`` outcomes are kept: O(1) memory.
    """

    name = "beta"
    Config = BetaWindowConfig
    config: BetaWindowConfig

    @property
    def k_low(self) -> int:
        return math.floor(math.log(1 - self.config.conf) / math.log(self.config.tau) - 1)

    @property
    def k_high(self) -> int:
        return self.config.max_m_factor * self.k_low

    def init_batch(self, n_levels, seeds):
        b = len(n_levels)
        return {"window": np.zeros((b, self.k_high), dtype=np.int8), "count": np.zeros(b, dtype=np.int64),
                "level": np.zeros(b, dtype=np.int64)}

    def update_batch(self, state, level, outcomes, step):
        outcomes = np.asarray(outcomes, dtype=np.int8)
        changed = state["level"] != level
        window = np.where(changed[:, None], 0, state["window"]).astype(np.int8)
        count = np.where(changed, 0, state["count"])
        t = outcomes.shape[1]
        window = np.concatenate([window, outcomes], axis=1)[:, -self.k_high:]
        return {"window": window, "count": np.minimum(count + t, self.k_high),
                "level": np.asarray(level, dtype=np.int64).copy()}

    def _posterior_above(self, state):
        """P(s > tau | last k outcomes) for k = 1..k_high, NaN where k exceeds the count."""
        recent_first = state["window"][:, ::-1].astype(np.float64)
        n1 = np.cumsum(recent_first, axis=1)
        k = np.arange(1, self.k_high + 1)
        p = 1.0 - betainc(1.0 + n1, 1.0 + (k - n1), self.config.tau)
        return np.where(k <= state["count"][:, None], p, np.nan)

    def mastered(self, state, tau=None):
        p = self._posterior_above(state)[:, self.k_low - 1:]
        return np.any(np.nan_to_num(p, nan=-1.0) >= self.config.conf, axis=1)

    def success(self, state):
        """Posterior mean on the k_low window (or on all outcomes while fewer)."""
        k = np.minimum(np.maximum(state["count"], 0), self.k_low)
        recent = state["window"][:, ::-1][:, : self.k_low].astype(np.float64)
        n1 = np.where(np.arange(self.k_low) < k[:, None], recent, 0.0).sum(axis=1)
        return (1.0 + n1) / (2.0 + k)

    def summary(self, state):
        p = self._posterior_above(state)[:, self.k_low - 1:]
        return {"success": self.success(state), "p_above_tau": np.nan_to_num(np.nanmax(
            np.where(np.isnan(p), -np.inf, p), axis=1), neginf=0.0), "window": state["count"].astype(np.float64)}


class ParticleFilterConfig(EstimatorConfig):
    n_particles: int = Field(1000, ge=10, le=100_000)
    eps_low: float = Field(-5.0, description="prior on eps: uniform on [eps_low, eps_high]")
    eps_high: float = Field(5.0)
    jitter_sd: float = Field(0.5, ge=0.0, le=5.0, description="eps += jitter_sd * N(0, 1) after resampling")
    conf: float = Field(0.5, gt=0.0, lt=1.0, description="fraction of particles above tau to call mastered")
    lr: float = Field(lm.LEARNING_RATE, gt=0.0, le=1.0, description="assumed learning rate of the student")
    reward: float = Field(lm.REWARD, gt=0.0)


class ParticleFilterEstimator(Estimator):
    """Particle filter over the learner's hidden (q_r, eps) (thesis A.4, reference 3.4).

    Prior ``q_r = 0``, ``eps ~ U(-5, 5)``; lr and R assumed known. Per block:
    simulate the block on every particle at the observed level, keep the
    particles whose simulated transcript equals the observed one exactly, resample
    ``M`` of them (systematic) with weights ``s^n1 (1 - s)^n0``, then jitter eps
    by N(0, 0.25). Mastered when more than ``conf`` of the particles have
    ``s_n > tau``.

    Departure from the reference: when no particle reproduces the observation the
    reference crashes (and its wrapper records "never trained"). Here the filter
    falls back to weighting all particles by the likelihood alone and counts the
    event in ``fallbacks``. Particles are stored as float32 after every update,
    so a stored state and a live one are the same numbers.
    """

    name = "particle"
    Config = ParticleFilterConfig
    config: ParticleFilterConfig

    def init_batch(self, n_levels, seeds):
        b, m, n_max = len(n_levels), self.config.n_particles, int(np.max(n_levels))
        u = rng.uniform(rng.key(seeds, rng.STREAM_ESTIMATOR, -1), (m,))
        eps = self.config.eps_low + (self.config.eps_high - self.config.eps_low) * u
        return {"q": np.zeros((b, m, n_max), dtype=np.float32), "eps": eps.astype(np.float32),
                "seed": np.asarray(seeds, dtype=np.int64).copy(), "level": np.ones(b, dtype=np.int64),
                "fallbacks": np.zeros(b, dtype=np.int64)}

    def update_batch(self, state, level, outcomes, step):
        cfg = self.config
        outcomes = np.asarray(outcomes, dtype=bool)
        b, m, n_max = state["q"].shape
        t = outcomes.shape[1]
        level = np.asarray(level, dtype=np.int64)
        k = rng.key(state["seed"], rng.STREAM_ESTIMATOR, step)
        q = state["q"].astype(np.float64)
        eps = state["eps"].astype(np.float64)[..., None]
        sim, q = lm.run_block(q, eps, level[:, None], rng.uniform(k, (m, t, n_max)), cfg.lr, cfg.reward)
        match = np.all(sim == outcomes[:, None, :], axis=-1)
        s = lm.success_prob(q, eps, level[:, None])
        n1 = outcomes.sum(axis=1, keepdims=True)
        lik = s**n1 * (1.0 - s) ** (t - n1)
        any_match = match.any(axis=1)
        w = np.where(any_match[:, None], lik * match, lik)
        # A likelihood can underflow to zero everywhere; then fall back to the matches (or all).
        dead = w.sum(axis=1) <= 0
        w = np.where(dead[:, None], np.where(any_match[:, None], match, True).astype(np.float64), w)
        idx = _systematic_resample(w, rng.uniform(rng.key(k, 1)))
        rows = np.arange(b)[:, None]
        q = q[rows, idx]
        eps = eps[rows, idx, 0] + cfg.jitter_sd * rng.normal(rng.key(k, 2), (m,))
        return {"q": q.astype(np.float32), "eps": eps.astype(np.float32), "seed": state["seed"],
                "level": level.copy(), "fallbacks": state["fallbacks"] + (~any_match)}

    def _particle_success(self, state):
        return lm.success_prob(state["q"].astype(np.float64), state["eps"].astype(np.float64)[..., None],
                               state["level"][:, None])

    def success(self, state):
        return self._particle_success(state).mean(axis=1)

    def mastered(self, state, tau):
        return (self._particle_success(state) > tau).mean(axis=1) > self.config.conf

    def summary(self, state):
        s = self._particle_success(state)
        e = state["eps"].astype(np.float64)
        return {"success": s.mean(axis=1), "success_p05": np.quantile(s, 0.05, axis=1),
                "success_p95": np.quantile(s, 0.95, axis=1), "eps_mean": e.mean(axis=1),
                "eps_sd": e.std(axis=1), "fallbacks": state["fallbacks"].astype(np.float64)}


def _systematic_resample(weights: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Row-wise systematic resampling: ``M`` indices per row from weights ``(B, M)``."""
    b, m = weights.shape
    cdf = np.cumsum(weights, axis=1)
    cdf /= cdf[:, -1:]
    positions = (u[:, None] + np.arange(m)) / m
    idx = np.empty((b, m), dtype=np.int64)
    for i in range(b):  # searchsorted has no batched form; B is small where M is large
        idx[i] = np.searchsorted(cdf[i], positions[i], side="right")
    return np.minimum(idx, m - 1)


ESTIMATORS: dict[str, type[Estimator]] = {
    cls.name: cls for cls in (EMAEstimator, BetaWindowEstimator, ParticleFilterEstimator)
}


def make_estimator(name: str, params: dict | None = None) -> Estimator:
    try:
        cls = ESTIMATORS[name]
    except KeyError:
        raise ValueError(f"unknown estimator {name!r}; known: {', '.join(sorted(ESTIMATORS))}") from None
    return cls(params)
