"""Robust POMCP: the thesis planner with a learner model that holds up on students unlike the thesis's.

POMCP (``pomcp``, thesis 3.4) plans for exactly one learner: expected SARSA
with a static learning rate inferred once, never lapsing, decided on after
blocks of three episodes. Real students lapse, learn at rates that drift, and
are decided on after blocks of any length. ``pomcp-robust`` is POMCP's
particle filter (``planning.belief_kernels``) over a wider model, planning by
default with a lookahead in place of POMCP's tree (``planning.pomcp_kernels``,
still there as ``planner="tree"``), each departure from the thesis named here
(``pomcp`` itself is unchanged, so the thesis figures are too):

* **Lapses in the model.** Each particle has a lapse rate ``lapse`` (prior
  ``U(lapse_prior)`` = U(0, 0.3)): an episode fails with that probability
  whatever the learner knows, and teaches nothing. The filter weighs a
  success by ``(1 - lapse) S`` and a failure by ``lapse + (1 - lapse)(1 - S)``
  and decides, for each failure, whether it was a lapse (no update) or a real
  halt; the search simulates lapses too. The goal (``log_threshold`` on level
  N) and graduation are judged on what the learner knows, never on the raw
  success rate, so a lapsing student graduates when it knows the task.
  Optionally (``lapse_zero``, default 0: off) the flat lapse prior puts that
  mass at no lapse at all (the lapse rate is never rejuvenated: each particle
  keeps its prior draw, resampled); it helped the thesis student under the
  tree planner and slowed the zoo's lapsing students (up to 40% more trials
  at 0.8). A cohort refuses it (``fit_refusal``): its fit divides each belief
  by the flat prior's density, which has no point mass.
* **Rejuvenation that keeps the spread (Liu & West 2001), of eps and of the
  learning rate.** POMCP adds N(0, 0.5) to every particle's eps at every
  decision and never touches the learning rate. The first inflates the
  belief's variance by 0.25 a block, so it can never narrow (an eps sd of
  about 1.2 after hundreds of blocks in the zoo, whatever the student); the
  second lets resampling collapse the rates onto a few particles' values, so
  a wrong rate is never corrected and a changing one never followed. Here
  each filter step first shrinks every particle toward the belief's mean,
  ``a x + (1 - a) mean`` with ``a = sqrt(1 - h^2)``, then jitters it by
  ``h sd`` (eps; the learning rate in log space, reflected into
  ``lr_prior``): the belief keeps its mean and variance and only its
  particles are renewed. ``h`` is ``shrink_h`` per ``episodes`` episodes
  (scaled by sqrt(block / episodes), so the belief moves as fast per trial
  whatever the block length), and the jitter is at least ``eps_jitter_floor``
  / ``lr_jitter`` so that a student that changes can still be followed. The
  search's root samples are jittered by the same ``h sd``.
* **Blocks as long as the real ones.** The search simulates blocks of the
  length the student's blocks actually have (an exponential average of the
  observed block lengths, rounded, 1 to 8 episodes), and discounts per
  episode: ``gamma`` per ``episodes`` (3) episodes, so a decision after every
  trial plans as far ahead, in trials, as one after every three.
* **Observation: the count of successes** in the block (``T + 1`` values, not
  the ``2^T`` transcripts), which merges search nodes the order of outcomes
  barely distinguishes and so spends the simulations on fewer, better
  estimated nodes.
* **A log-uniform prior on the learning rate**, ``lr_prior`` = (0.01, 1) in
  log lr (``lr_prior_scale="log"``), where the thesis draws lr ~ U(0, 1). A
  rate is a scale parameter: U(0, 1) puts nine tenths of the belief above
  0.1, so a slow learner (the thesis's own student has lr = 0.1; the zoo's
  rates run 0.02-0.5) is taken for a fast one for its first blocks, and the
  search moves it up too early and then waits for it. Half the log-uniform
  prior lies below 0.1.
* **A lookahead planner in place of the tree** (``planner="lookahead"``, the
  default; ``"tree"`` is POMCP's search with the two items after the next).
  Each root action is scored by the blocks the simulated student then needs to
  reach the goal when every later block follows the rollout policy (toward the
  first unmastered level), averaged over belief samples
  (``planning.lookahead_kernels``): one policy-improvement step over that rule
  (Bertsekas's rollout algorithm) instead of a tree. Each sample runs the three
  actions from the same particle and the same random stream (common random
  numbers), so the particle cancels out of the differences the decision rests
  on; the return is the blocks to the goal (capped at the horizon), what the
  benchmarks count, where the tree maximises the discounted reward. Up to ``lookahead_samples`` = 400 samples;
  after ``lookahead_min_samples`` = 100 and every ``check_every`` the
  lookahead stops once the best action leads each other by more than
  ``lookahead_z`` = 2 standard errors of their paired difference (a rule on
  the returns alone, so a replay stops where the decision did). The rollouts
  move a simulated student back only for a real loss (``lookahead_back`` =
  0.8: while every level below still succeeds with more than 0.8 it stays,
  where POMCP's rule goes back to the first level under 0.951): on the
  Figure 3.7 grid, 1.23x the oracle without it and 1.10x with it (at 400
  samples; "ninth session"). With the true
  student in place of the belief this planner trains the Figure 3.7 grid in
  1.05x the oracle's interactions (the oracle is POMCP's tree on the true
  state; the rollout rule alone, 1.06x); over the belief it trains the grid and
  the zoo in fewer trials than the tree at less CPU per decision
  (docs/benchmarks.md, "ninth session"). Weak: easy students at N = 10 (1.16x:
  the lapse prior reads their few failures as lapses of a learner that knows
  more; less lapse makes it go back after single failures, slower still).
* **The rollouts go back when the student fails at its own level**
  (``lookahead_stay_success`` = 0.7): the back step keeps a simulated student
  whose level below slips only while it succeeds with at least 0.7 at its own
  level; failing most episodes at the top erodes the level below (an
  extinction wave), and the oracle's tree alternates a block up and a block
  back. Zoo 0.817x / 0.828x Adaptive -> 0.814x / 0.810x; the grid, five seed
  sets pooled: 1.100x the oracle (benchmarks.md, "eleventh", "twelfth").
* **Returns decide only where enough of the belief reaches the goal**
  (``lookahead_min_reach`` = 0.2): when fewer than that share of the samples
  reach the goal within the horizon under any action, the decision is the
  rollout policy's vote over the samples (with its back step), as when every
  return is the same. A sample whose three rollouts all stop at the horizon
  adds nothing to the paired differences, so far from the goal (a hard
  student, a long curriculum) the few optimistic particles that do reach it
  chose for the whole belief and moved a failing student up. On 40 repeats
  of the Figure 3.7 cells at eps = -2 on seeds the grid does not use, N = 10
  trained in 200 blocks against 244 (the oracle: 202) and N = 5 in 70
  against 76 (the oracle: 68) (docs/benchmarks.md, "tenth session").
  The lookahead then stops as soon as the vote is settled
  (``lookahead_vote_stop``: fewer than that share reach the goal, and the
  leading vote leads the next, each by ``lookahead_z`` standard errors), so
  far from the goal it no longer runs 400 samples of rollouts to the horizon
  to count them (N = 10, eps = -2: p50 21-22 ms against 25-32, the same
  decisions on the grid; benchmarks.md, "twelfth session").
* **A bias per level** (``level_eps_sd`` = 0.5): each particle has an eps
  offset per level, ``N(0, level_eps_sd)`` for levels 2 and up (0 for level 1,
  so eps stays level 1's bias), rejuvenated like eps (Liu-West per level). One
  eps for every level averaged a hard step with the easy ones, so the belief
  thought the easy levels unmastered and sent a student with one hard step
  back to them for the whole run (a zoo ``hetero`` student capped at 1500
  trials, trained in 595 with the offsets).
* **Forgetting in the filter** (``forget_rate`` = 0.02 per block of
  ``episodes``): before each real block a particle forgets with that
  probability, every ``q`` scaled by one ``U(0, 1)`` factor. The model has no
  forgetting otherwise, so after a long break (the zoo's ``long-break``) every
  particle still knew the task and read the student's failures as lapses and a
  falling eps; the planner kept it on the last level for the rest of the run.
  The outcomes now keep the particles that forgot when the student has, and
  drop them when it has not (the Figure 3.7 grid trained in as many
  interactions with it as without).
* **Teaching again after graduation** (``relearn_below`` = 0.5): a graduated
  student is held on the final level (``teachers.base``) until the belief's
  success there falls below 0.5; then it is taught again. The zoo's
  ``long-break`` student that graduated, then forgot over the break, was held
  on level 5 for 1,400 trials.
* **A search that stops when its decision is settled** (``stop_early``; the
  tree's rule, and the lookahead's above).
  After ``min_simulations`` and every ``check_every`` simulations the search
  stops if no simulation has reached the reward yet (the decision is then the
  rollout policy's vote) or if the most visited root action leads every
  other by more than the simulations left, so that no other could overtake
  it. The rule reads the tree only, never the clock, so a decision stays a
  pure function of (config, seed, transcript), and a search stopped at ``k``
  simulations is exactly the search with ``simulations = k`` (the kernel,
  ``search_settled``, continues one random stream across the chunks). A
  config stored before these two existed is read back without them
  (``ADDED_LATER``: no early stop, a uniform rate prior), so its student
  decides as it did; one stored before the lookahead planner, the filter's
  forgetting, the per-level bias and the relearning plans with the tree, never
  forgets, has one eps and is held once graduated.
* **A budget of 1500 simulations** (``simulations``, the tree; POMCP's is 5000,
  thesis B.3), checked for a settled decision every 50 (``check_every``): with
  the count observation, as few interactions as 5000 at N = 3 and 5, and as
  2000 checked every 250 (the earlier defaults, which a stored config keeps)
  at 0.8 of the CPU (docs/benchmarks.md, "eighth session").
* **No move up for a student the belief says fails at its level**
  (``increment_min_success`` = 0.5, POMCP's departure: ``teachers.pomcp``),
  on either planner. The lookahead's returns are capped at the horizon, so the
  samples that never reach the goal score every action alike and the few that
  do decided for the whole belief: a student that failed every trial was moved
  up after its first block. The success read is what the learner knows, as
  for graduation (a lapse is no evidence against the level).
* **Graduation by the belief**: the final level is mastered when the belief's
  mean success probability there (what the learner knows) exceeds
  ``graduate_tau``, not by an EMA of outcomes.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import Field, model_validator

from .. import rng
from ..planning import lookahead_kernels
from ..planning import pomcp_kernels as kernels
from ..state import BatchState
from .pomcp import PomcpTeacher, PomcpTeacherConfig, Rejuvenated, _depth

_BLOCK_ALPHA = 0.3  # weight of the newest block length in its average
_MAX_BLOCK = 8


class RobustPomcpConfig(PomcpTeacherConfig):
    simulations: int = Field(1500, ge=1, le=1_000_000,
                             description="simulations per decision at most (the search may stop earlier: "
                             "stop_early); POMCP's 5000 buy no fewer trials with the count observation")
    shrink_h: float = Field(0.15, ge=0.0, le=0.9, description="Liu-West kernel width h per block of `episodes`: "
                            "particles shrink toward the mean by sqrt(1 - h^2) and are jittered by h sd")
    eps_jitter_floor: float = Field(0.05, ge=0.0, le=2.0,
                                    description="least sd of the eps jitter per block of `episodes`")
    lr_jitter: float = Field(0.05, ge=0.0, le=2.0,
                             description="least sd of the log learning rate's jitter per block of `episodes`")
    lr_prior: tuple[float, float] = Field((0.01, 1.0), description="prior on the learning rate (low, high), "
                                          "uniform in log lr (lr_prior_scale)")
    lr_prior_scale: Literal["uniform", "log"] = Field(
        "log", description="the learning rate's flat prior: uniform in lr (the thesis) or in log lr (default)")
    lapse_prior: tuple[float, float] = Field((0.0, 0.3), description="uniform prior on the lapse rate (low, high)")
    lapse_zero: float = Field(0.0, ge=0.0, lt=1.0, description="prior probability that the student never lapses "
                              "(lapse = 0); the rest of the flat lapse prior is U(lapse_prior)")
    forget_rate: float = Field(0.02, ge=0.0, le=0.5, description="probability per block of `episodes` that a "
                               "particle forgets (every q scaled by one U(0, 1) factor) before the block")
    level_eps_sd: float = Field(0.5, ge=0.0, le=3.0, description="prior sd of each level's eps offset from "
                                "level 1's (levels 2 and up, N(0, sd) each; 0: one eps for every level)")
    relearn_below: float | None = Field(0.5, gt=0.0, lt=1.0, description="a graduated student whose belief's "
                                        "success on the final level (what it knows) falls below this is taught "
                                        "again; null: held on the final level until an override")
    planner: Literal["lookahead", "tree"] = Field(
        "lookahead", description="lookahead: each root action scored by the rollout policy's blocks to the goal "
        "over lookahead_samples belief samples with common random numbers; tree: POMCP's search (simulations, "
        "stop_early)")
    lookahead_samples: int = Field(400, ge=1, le=300_000, description="belief samples per decision of the "
                                   "lookahead planner at most (three rollouts each, one per root action)")
    lookahead_min_samples: int = Field(100, ge=1, le=300_000, description="samples before the lookahead may stop: "
                                       "then every check_every, once the best action leads each other by more "
                                       "than lookahead_z standard errors of their paired difference")
    lookahead_back: float | None = Field(
        0.8, gt=0.0, lt=1.0, description="the lookahead's rollout rule moves a simulated student back only to a "
        "level whose success is below this (it stays while the levels below are short of mastered but above it); "
        "null: back to the first unmastered level, POMCP's rule")
    lookahead_stay_success: float = Field(
        0.7, ge=0.0, lt=1.0, description="with lookahead_back, the rollout rule keeps a simulated student whose level "
        "below slips where it is only while it succeeds with at least this at its own level; below it, the student "
        "goes back (its failures there would erode the levels below); 0: whatever its success")
    lookahead_vote_stop: bool = Field(
        True, description="with stop_early and lookahead_min_reach, the lookahead also stops once few enough of its "
        "samples reach the goal that the rollout policy's vote decides, and that vote is settled (lookahead_z)")
    lookahead_z: float = Field(2.0, gt=0.0, le=10.0, description="standard errors by which the lookahead's best "
                               "action must lead for the search to stop early")
    lookahead_min_reach: float = Field(
        0.2, ge=0.0, lt=1.0, description="least share of the lookahead's samples that must reach the goal within the "
        "horizon (under some action) for their returns to decide; below it the rollout policy's vote decides "
        "(0: only when every return is the same, by POMCP's rule)")
    observation: Literal["transcript", "binned", "count"] = Field(
        "count", description="observation model in the search tree: the count of successes in the block "
        "(default), the raw block transcript, or the binned logit")

    min_simulations: int = Field(500, ge=1, le=1_000_000,
                                 description="simulations before the search may stop early (`stop_confidence`)")
    stop_early: bool = Field(True, description="stop the search, after min_simulations and every check_every, "
                             "once no simulation has reached the reward or the most visited root action cannot be "
                             "overtaken in visits within the budget left; false: always run `simulations`")
    check_every: int = Field(50, ge=1, le=1_000_000, description="simulations between early-stop checks")

    prior_params: ClassVar[tuple[str, ...]] = ("eps", "lr", "lapse")
    # A pomcp-robust student stored before the early stop and the log-uniform rate prior ran every simulation
    # and drew its rates uniformly (its stored lr_prior is (0, 1)).
    # One stored before the lapse prior's mass at zero drew every lapse rate from U(lapse_prior).
    # One stored before the lookahead planner and the filter's forgetting planned with the tree, never forgetting.
    # One stored before lookahead_min_reach let the returns decide whenever they differed, ties by POMCP's rule;
    # one stored before lookahead_stay_success kept its rollouts' students in place whatever their success; one
    # stored before lookahead_vote_stop ran every sample when the vote decided; one stored before
    # increment_min_success (POMCP's) moved the student up whatever the belief's success at its level.
    ADDED_LATER: ClassVar[dict[str, Any]] = {"stop_early": False, "lr_prior_scale": "uniform", "lapse_zero": 0.0,
                                             "planner": "tree", "forget_rate": 0.0, "level_eps_sd": 0.0,
                                             "relearn_below": None, "lookahead_back": None,
                                             "lookahead_min_reach": 0.0, "lookahead_stay_success": 0.0,
                                             "lookahead_vote_stop": False, "increment_min_success": None}

    @model_validator(mode="after")
    def _check_lapse(self):
        lo, hi = self.lapse_prior
        if not 0.0 <= lo <= hi < 1.0:
            raise ValueError(f"lapse_prior: need 0 <= low <= high < 1, got ({lo}, {hi})")
        if self.time_budget_ms is not None and self.planner != "tree":
            raise ValueError("time_budget_ms bounds the tree's search only: the lookahead planner stops by "
                             "lookahead_samples and its settled rule; set planner='tree' to bound by time")
        if self.lr_prior_scale == "log" and self.lr_prior[0] <= 0.0:
            raise ValueError(f"lr_prior: a log-uniform prior needs a low above 0, got {self.lr_prior[0]}; "
                             "set a low such as 0.01 or lr_prior_scale='uniform'")
        return self

    def simulation_budget(self) -> tuple[str, int]:
        if self.planner == "lookahead":
            return "lookahead_samples", 3 * self.lookahead_samples
        return super().simulation_budget()

    def fit_refusal(self) -> str | None:
        if self.lapse_zero > 0.0:
            return ("teacher.params.lapse_zero: a flat prior with a mass at no lapse cannot be divided out of a "
                    "student's belief by a cohort's fit; leave it 0 in a cohort (the learned prior takes its place)")
        return None

    def prior_bounds(self) -> dict[str, tuple[float, float] | tuple[float, float, str]]:
        lr = (*self.lr_prior, "log") if self.lr_prior_scale == "log" else self.lr_prior
        return {**super().prior_bounds(), "lr": lr, "lapse": self.lapse_prior}


class RobustPomcpTeacher(PomcpTeacher):
    """POMCP over a learner that may lapse, whose rate is rejuvenated, with blocks as observed."""

    name = "pomcp-robust"
    Config = RobustPomcpConfig
    config: RobustPomcpConfig

    def _init(self, n_levels, seeds):
        state = super()._init(n_levels, seeds)  # eps, lr and lapse: prior_params
        state["block"] = np.full(len(n_levels), float(self.config.episodes))
        sd = self.config.level_eps_sd
        if sd > 0.0:  # levels 2 and up: N(0, sd) each, by a key of its own (the other draws are unchanged)
            off = sd * rng.normal(rng.key(seeds, rng.STREAM_PLANNER, -6), state["q"].shape[1:])
            off[..., 0] = 0.0
            state["off"] = off.astype(np.float32)
        return state

    def _initial_belief(self, seeds: np.ndarray) -> dict[str, np.ndarray]:
        """The flat lapse prior with mass ``lapse_zero`` at 0: that share of the particles (drawn by a key of
        its own, so the other draws are unchanged) never lapses. A learned prior that covers the lapse rate is
        left as it is."""
        belief = super()._initial_belief(seeds)
        cfg = self.config
        if cfg.lapse_zero > 0.0 and (cfg.prior is None or "lapse" not in cfg.prior.params):
            u = rng.uniform(rng.key(seeds, rng.STREAM_PLANNER, -5), (cfg.particles,))
            belief["lapse"] = np.where(u < cfg.lapse_zero, 0.0, belief["lapse"])
        return belief

    def _lapse(self, state: BatchState, i: int) -> np.ndarray:
        return state["lapse"][i]

    def _belief_fields(self) -> tuple[str, ...]:
        return ("q", "eps", "lr", "lapse", "off") if self.config.level_eps_sd > 0.0 else ("q", "eps", "lr", "lapse")

    def _eps_offset(self, state: BatchState, i: int) -> np.ndarray:
        return state["off"][i] if "off" in state else super()._eps_offset(state, i)

    def _rejuvenated(self, state: BatchState, i: int, row: np.ndarray) -> Rejuvenated:
        cfg = self.config
        scale = math.sqrt(len(row) / cfg.episodes)
        h = min(cfg.shrink_h * scale, 0.9)
        eps_s, eps_j = _shrunk(state["eps"][i].astype(np.float64), h, cfg.eps_jitter_floor * scale)
        log_lr = np.log(np.maximum(state["lr"][i].astype(np.float64), 1e-6))
        log_lr_s, lr_j = _shrunk(log_lr, h, cfg.lr_jitter * scale)
        off, off_j = self._eps_offset(state, i), 0.0
        if "off" in state:  # each level's offset shrunk toward its mean, jittered by h times their mean sd (own levels)
            off, off_j = _shrunk(off.astype(np.float64), h, cfg.eps_jitter_floor * scale, int(state["levels"][i]))
            off = off.astype(np.float32)
        return Rejuvenated(eps_s.astype(np.float32), np.exp(log_lr_s).astype(np.float32), off, eps_j, lr_j, off_j)

    def _forget(self, episodes: int) -> float:
        return 1.0 - (1.0 - self.config.forget_rate) ** (episodes / self.config.episodes)

    def _root_jitter(self, eps: np.ndarray) -> float:
        cfg = self.config
        return max(cfg.shrink_h * float(np.std(eps)), cfg.eps_jitter_floor)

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

    def _search(self, q, eps, lr, lapse, off, level, n_goal, key, t0, episodes):
        cfg = self.config
        if cfg.planner == "tree":
            return super()._search(q, eps, lr, lapse, off, level, n_goal, key, t0, episodes)
        least = min(cfg.lookahead_min_samples, cfg.lookahead_samples) if cfg.stop_early else cfg.lookahead_samples
        threshold = math.exp(cfg.log_threshold)
        back = threshold if cfg.lookahead_back is None else min(cfg.lookahead_back, threshold)
        min_reach = cfg.lookahead_min_reach
        # The vote takes the rollouts' back step since lookahead_min_reach (which made it decide more than ties); a
        # config stored before (min_reach 0) keeps POMCP's rule for its ties, so its decisions are unchanged.
        n, values, by_vote, action = lookahead_kernels.plan(
            cfg.lookahead_samples, least, cfg.check_every, cfg.lookahead_z, level, n_goal, q,
            eps, lr, lapse, off, self._root_jitter(eps), episodes, cfg.reward, threshold, back,
            back if min_reach > 0.0 else threshold, cfg.lookahead_stay_success, min_reach, cfg.lookahead_vote_stop,
            _depth(self._gamma(episodes), cfg.horizon_threshold), key)
        return values, 3 * n, by_vote, action

    def _simulate(self, args, counters, a_visits, a_value, t0):
        cfg = self.config
        if not cfg.stop_early or cfg.time_budget_ms is not None:
            super()._simulate(args, counters, a_visits, a_value, t0)
            return
        kernels.search_settled(cfg.simulations, cfg.min_simulations, cfg.check_every, *args)

    def _mastered(self, state: BatchState, estimate: dict[str, np.ndarray]) -> np.ndarray | None:
        return estimate["success"] > self.config.graduate_tau

    def _unlearned(self, state: BatchState, estimate: dict[str, np.ndarray]) -> np.ndarray | None:
        below = self.config.relearn_below
        return None if below is None else estimate["success"] < below


def _shrunk(x: np.ndarray, h: float, floor: float, levels: int | None = None) -> tuple[np.ndarray, float]:
    """Liu-West: ``x`` (particles first) shrunk toward its mean by ``sqrt(1 - h^2)``, and the jitter sd (``h sd``,
    at least ``floor``) that restores its variance; for a particle's vector (``(particles, levels)``) the mean is
    each column's and the sd their mean over the first ``levels`` columns."""
    if h <= 0.0:
        return x, floor
    a = math.sqrt(1.0 - h * h)
    mean, sd = x.mean(axis=0), float(np.atleast_1d(x.std(axis=0))[:levels].mean())
    return a * x + (1.0 - a) * mean, max(h * sd, floor)
