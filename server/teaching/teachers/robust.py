"""Robust POMCP: the thesis planner with a learner model that holds up on students unlike the thesis's.

POMCP (``pomcp``, thesis 3.4) plans for exactly one learner: expected SARSA
with a static learning rate inferred once, never lapsing, decided on after
blocks of three episodes. Real students lapse, learn at rates that drift, and
are decided on after blocks of any length. ``pomcp-robust`` is the same
search and particle filter (``planning.pomcp_kernels``) over a wider model,
each departure from the thesis named here (``pomcp`` itself is unchanged, so
the thesis figures are too):

* **Lapses in the model.** Each particle has a lapse rate ``lapse`` (prior
  ``U(lapse_prior)`` = U(0, 0.3)): an episode fails with that probability
  whatever the learner knows, and teaches nothing. The filter weighs a
  success by ``(1 - lapse) S`` and a failure by ``lapse + (1 - lapse)(1 - S)``
  and decides, for each failure, whether it was a lapse (no update) or a real
  halt; the search simulates lapses too. The goal (``log_threshold`` on level
  N) and graduation are judged on what the learner knows, never on the raw
  success rate, so a lapsing student graduates when it knows the task.
* **A learning rate that is rejuvenated.** POMCP jitters eps in every filter
  step but never the learning rate, so once resampling has collapsed the
  particles onto a few rates it can neither correct a wrong one nor follow
  one that changes. Here every filter step also multiplies each particle's
  rate by ``exp(N(0, lr_jitter))`` (reflected into ``lr_prior``).
* **Blocks as long as the real ones.** The search simulates blocks of the
  length the student's blocks actually have (an exponential average of the
  observed block lengths, rounded, 1 to 8 episodes), and discounts per
  episode: ``gamma`` per ``episodes`` (3) episodes, so a decision after every
  trial plans as far ahead, in trials, as one after every three.
* **Observation: the count of successes** in the block (``T + 1`` values, not
  the ``2^T`` transcripts), which merges search nodes the order of outcomes
  barely distinguishes and so spends the simulations on fewer, better
  estimated nodes.
* **Graduation by the belief**: the final level is mastered when the belief's
  mean success probability there (what the learner knows) exceeds
  ``graduate_tau``, not by an EMA of outcomes.
"""

from __future__ import annotations

from typing import ClassVar, Literal

import numpy as np
from pydantic import Field, model_validator

from .. import rng
from ..state import BatchState
from .pomcp import PomcpConfig, PomcpTeacher

_BLOCK_ALPHA = 0.3  # weight of the newest block length in its average
_MAX_BLOCK = 8


class RobustPomcpConfig(PomcpConfig):
    lr_jitter: float = Field(0.1, ge=0.0, le=2.0,
                             description="sd of the log learning rate's jitter in each belief update")
    lapse_prior: tuple[float, float] = Field((0.0, 0.3), description="uniform prior on the lapse rate (low, high)")
    observation: Literal["transcript", "binned", "count"] = Field(
        "count", description="observation model in the search tree: the count of successes in the block "
        "(default), the raw block transcript, or the binned logit")

    @model_validator(mode="after")
    def _check_lapse(self):
        lo, hi = self.lapse_prior
        if not 0.0 <= lo <= hi < 1.0:
            raise ValueError(f"lapse_prior: need 0 <= low <= high < 1, got ({lo}, {hi})")
        return self


class RobustPomcpTeacher(PomcpTeacher):
    """POMCP over a learner that may lapse, whose rate is rejuvenated, with blocks as observed."""

    name = "pomcp-robust"
    Config = RobustPomcpConfig
    config: RobustPomcpConfig
    belief_fields: ClassVar[tuple[str, ...]] = ("q", "eps", "lr", "lapse")

    def _init(self, n_levels, seeds):
        state = super()._init(n_levels, seeds)
        b, m = len(n_levels), self.config.particles
        lo, hi = self.config.lapse_prior
        lapse = lo + (hi - lo) * rng.uniform(rng.key(seeds, rng.STREAM_PLANNER, -3), (m,))
        state["lapse"] = lapse.astype(np.float32).reshape(b, m)
        state["block"] = np.full(b, float(self.config.episodes))
        return state

    def _lapse(self, state: BatchState, i: int) -> np.ndarray:
        return state["lapse"][i]

    def _lr_jitter(self) -> float:
        return self.config.lr_jitter

    def _block_average(self, state: BatchState, outcomes: np.ndarray) -> np.ndarray:
        return (1 - _BLOCK_ALPHA) * state["block"] + _BLOCK_ALPHA * outcomes.shape[1]

    def _episodes(self, state: BatchState, i: int, outcomes: np.ndarray) -> int:
        return int(min(max(round(float(self._block_average(state, outcomes)[i])), 1), _MAX_BLOCK))

    def _gamma(self, episodes: int) -> float:
        return self.config.gamma ** (episodes / self.config.episodes)

    def _step(self, state, est, outcomes):
        next_level, estimate, fields = super()._step(state, est, outcomes)
        fields["block"] = self._block_average(state, np.asarray(outcomes))
        lapse = fields["lapse"].astype(np.float64)
        estimate["lapse_mean"] = lapse.mean(axis=1)
        return next_level, estimate, fields

    def _mastered(self, state: BatchState, estimate: dict[str, np.ndarray]) -> np.ndarray | None:
        return estimate["success"] > self.config.graduate_tau
