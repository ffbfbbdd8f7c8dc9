"""POMCP teacher: the thesis's approximately optimal teacher (thesis 3.4, appendix B.3; reference 3.5).

The teacher treats curriculum choice as a POMDP over the learner's hidden
state ``(q_r per level, eps, lr)`` (thesis 3.4) and plans with POMCP (Silver &
Veness 2010): from a particle belief it runs ``simulations`` Monte-Carlo
simulations of the thesis learner through a search tree, then moves by the
action with the highest mean discounted return.

Model (as the reference's ``TeacherPomcpAgentClean`` at HEAD unless listed
under departures):

* Belief: ``particles`` particles ``(q_r, eps, lr)``; prior ``q_r = 0``,
  ``eps ~ U(eps_prior)`` = U(-5, 5), ``lr ~ U(lr_prior)`` = U(0, 1); the
  learning rate is inferred, the student reward R = 10 is assumed.
* Actions: decrement, stay, increment (clipped to ``1..N``). A step simulates
  ``episodes`` = 3 episodes of the learner at the new level. (A real block may
  have any length: the belief update uses the block as observed; the search
  assumes future blocks of ``episodes``.)
* Reward R = 10, terminal, on reaching level N with log success probability
  above ``log_threshold`` = -0.05. Discount ``gamma`` = 0.95 (B.3: 0.9-0.95);
  simulations go as deep as ``gamma^depth > horizon_threshold`` (0.01: 90 steps
  at 0.95, 44 at 0.9).
* UCB1 with exploration constant ``explore`` = 1 over raw returns; unvisited
  actions first. Rollout policy: move toward the first level the simulated
  student has not mastered.
* Root particles get eps jitter N(0, ``eps_jitter``) = N(0, 0.5) (B.3:
  reinvigoration probability 1, scale 0.5).
* Observation in the tree: the raw block transcript (reference HEAD, 2^T
  values) or, with ``observation="binned"``, the thesis's eq. 3.6 observation:
  the success logit on the current level binned on [-2, 2] into ``bins`` + 1
  values (the thesis-era code's ``clip(round((logit + 2) / 4 * 10), 0, 10)``).

Departures from the thesis and the reference:

* **Belief update.** The reference takes the new belief from the particles
  that reached the real (action, observation) node of the last search and
  raises when there are none; its runner then records the run as never
  trained. Here the belief is a fixed number of particles kept in the state,
  and each real block updates it by one particle-filter step on the
  transcript likelihood: jitter eps (the same N(0, 0.5) as the root jitter),
  propagate each particle through the block conditioned on the observed
  outcomes, weight by the transcript's probability, resample. That is the
  distribution the reference's node particles sample (root particles,
  jittered, propagated, kept when the observation matches) without the
  rejection, so a decision never fails whatever was observed, including
  blocks of any length and observations the search never simulated.
* **No tree between decisions.** Every decision searches afresh from the
  stored belief. The state is the belief alone (float32 arrays plus a format
  version), so a decision is a pure function of (config, seed, transcript).
  The reference re-roots and reuses its tree; that only reuses statistics.
* **Binned observation** is used inside the search only; the real belief
  update always uses the transcript, because a teacher that sees transcripts
  has no true success logit to bin (the thesis-era code read the true one
  from the environment).
* **No reward found.** When no simulation reached a reward (all root values
  0, the reference's "no values converged" exception) the teacher takes the
  rollout policy's action by majority over the root samples.
* **No move up for a student the belief says fails at its level**
  (``increment_min_success`` = 0.5): below that mean success at the current
  level the teacher stays, or goes back where that is valued higher, whatever
  the search's values. Those come from the simulations that reach the goal,
  the belief's optimistic particles (a belief still wide after a few
  failures, or kept wide by the eps jitter); the others add about the same to
  every action. So they could favour moving up a student that had failed every
  trial, and the thesis's rule took it up and back again and again. In the
  learner (eq. 3.5) a harder level succeeds at most as often as this one and
  its new step is reached only in the episodes that complete this one, so a
  move up pays for a student that completes its level; the same search over
  the true state (the benchmarks' oracle, which keeps the thesis's rule) all
  but never moves up one that fails its level more often than not. The
  estimate's ``increment_held`` says when the rule acted. A config stored
  before the parameter reads it back null (``ADDED_LATER``): the thesis's rule.
* **Budget.** ``time_budget_ms`` optionally stops the search early
  (whichever of it and ``simulations`` ends first). A decision stopped by
  the clock is not reproducible; with the simulation count binding it is.
* Graduation, as for every teacher without an estimator, is the base class's
  EMA of outcomes on the final level.
"""

from __future__ import annotations

import logging
import math
import time
from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import Field, SerializationInfo, model_serializer, model_validator

from .. import learner_model as lm
from .. import priors, rng
from ..planning import belief_kernels
from ..planning import pomcp_kernels as kernels
from ..planning.belief_kernels import Rejuvenated
from ..state import BatchState, StateFormatError
from .base import DECREMENT, INCREMENT, STAY, Teacher, TeacherConfig

log = logging.getLogger(__name__)

BELIEF_FORMAT = 1
_OBS_MODES = {"transcript": kernels.OBS_TRANSCRIPT, "binned": kernels.OBS_BINNED, "count": kernels.OBS_COUNT}
_CHUNK = 64  # simulations between clock checks when a time budget is set
_MAX_NODES = 1 << 20  # beyond this a search keeps simulating but stops growing its tree


class PomcpConfig(TeacherConfig):
    simulations: int = Field(5000, ge=1, le=1_000_000,
                             description="simulations per decision (thesis B.3 'particles M' = 5000)")
    time_budget_ms: float | None = Field(None, gt=0.0,
                                         description="optional wall-clock budget per decision; whichever of it "
                                                     "and simulations ends first")
    gamma: float = Field(0.95, ge=0.5, le=0.99, description="planning discount (thesis B.3: 0.9-0.95)")
    explore: float = Field(1.0, ge=0.0, le=100.0, description="UCB1 exploration constant")
    horizon_threshold: float = Field(0.01, gt=0.0, lt=1.0,
                                     description="simulate while gamma**depth exceeds this (MCTS stop threshold)")
    particles: int = Field(1000, ge=1, le=100_000, description="particles in the belief kept between decisions")
    eps_jitter: float = Field(0.5, ge=0.0, le=5.0,
                              description="sd of the N(0, sd) eps jitter of root samples and belief updates")
    observation: Literal["transcript", "binned", "count"] = Field(
        "transcript", description="observation model in the search tree: raw block transcript, binned logit, or "
        "the count of successes in the block")
    bins: int = Field(10, ge=1, le=1000, description="bins of the success logit when observation='binned'")
    eps_prior: tuple[float, float] = Field((-5.0, 5.0), description="uniform prior on eps (low, high)")
    lr_prior: tuple[float, float] = Field((0.0, 1.0), description="uniform prior on the learning rate (low, high)")
    episodes: int = Field(lm.EPISODES_PER_INTERACTION, ge=1, le=8,
                          description="episodes per simulated block (T); the transcript observation has 2**T values")
    reward: float = Field(lm.REWARD, gt=0.0, description="student reward R assumed by the model (also the "
                                                         "teacher's reward)")
    log_threshold: float = Field(lm.TRAINED_LOG_SUCCESS, lt=0.0,
                                 description="goal: log success probability on level N above this")
    prior: priors.Prior | None = Field(None, description="a learned prior the belief is drawn from (a cohort's; "
                                       "server.teaching.priors); null: the flat eps_prior and lr_prior")

    #: The parameters of this teacher's belief a ``prior`` may cover.
    prior_params: ClassVar[tuple[str, ...]] = ("eps", "lr")

    @model_serializer(mode="wrap")
    def _without_unset_prior(self, handler: Any, info: SerializationInfo) -> dict[str, Any]:
        """``prior`` is written only when set, so a config without one dumps (and hashes) as before it existed."""
        data = handler(self)
        if self.prior is None:
            data.pop("prior", None)
        return data

    @model_validator(mode="after")
    def _check_priors(self):
        for name in ("eps_prior", "lr_prior"):
            lo, hi = getattr(self, name)
            if not lo < hi:
                raise ValueError(f"{name}: low {lo} must be below high {hi}")
        lo, hi = self.lr_prior
        if lo < 0.0 or hi > 1.0:
            raise ValueError(f"lr_prior: learning rates must lie in [0, 1], got ({lo}, {hi})")
        if self.prior is not None and not set(self.prior.params) <= set(self.prior_params):
            raise ValueError(f"prior.params: this teacher's belief covers {list(self.prior_params)}, "
                             f"not {list(self.prior.params)}")
        return self

    def prior_bounds(self) -> dict[str, tuple[float, float] | tuple[float, float, str]]:
        """The flat prior's range of each parameter a ``prior`` may cover."""
        return {"eps": self.eps_prior, "lr": self.lr_prior}

    def simulation_budget(self) -> tuple[str, int]:
        """(the parameter that sets them, the simulations one decision runs at most): what a server's compute
        budget per decision (``max_simulations``) is checked against."""
        return "simulations", self.simulations

    def fit_refusal(self) -> str | None:
        """Why no prior can be fit on students taught with this config (a cohort's), or None: the fit divides
        each student's belief by the flat prior of ``prior_bounds``, so a flat prior that is not that refuses."""
        return None

    @property
    def max_depth(self) -> int:
        return _depth(self.gamma, self.horizon_threshold)


class PomcpTeacherConfig(PomcpConfig):
    """The teacher's config: the model and search above (which the benchmarks' oracle plans with too, the thesis's
    search exactly) and the rules a teacher of real students adds to them."""

    increment_min_success: float | None = Field(
        0.5, gt=0.0, lt=1.0, description="least mean success the belief gives the student at its current level for "
        "the teacher to move it up; below it the teacher stays or goes back, whatever the search's values (a "
        "harder level succeeds less often still); null: whatever the success (the thesis's rule)")

    #: A config stored before ``increment_min_success`` took the search's action whatever the success.
    ADDED_LATER: ClassVar[dict[str, Any]] = {"increment_min_success": None}


def _depth(gamma: float, threshold: float) -> int:
    """Blocks a simulation goes: while ``gamma**depth`` exceeds ``threshold``."""
    d = 0
    while gamma**d > threshold:
        d += 1
    return d


class PomcpTeacher(Teacher):
    """POMCP over a particle belief; see the module docstring for the model and the departures."""

    name = "pomcp"
    Config = PomcpTeacherConfig
    config: PomcpConfig
    default_estimator = None
    needs_student_state: ClassVar[bool] = False

    # -- state -----------------------------------------------------------------
    def _init(self, n_levels, seeds):
        cfg = self.config
        b, m, n_max = len(n_levels), cfg.particles, int(np.max(n_levels))
        belief = {k: v.astype(np.float32) for k, v in self._initial_belief(seeds).items()}
        return {"level": np.ones(b, dtype=np.int64), "belief_format": np.full(b, BELIEF_FORMAT, dtype=np.int64),
                "q": np.zeros((b, m, n_max), dtype=np.float32), **belief, "degenerate": np.zeros(b, dtype=np.int64)}

    def _initial_belief(self, seeds: np.ndarray) -> dict[str, np.ndarray]:
        """The first particles of each static parameter of the belief (``prior_params``): from the config's
        learned ``prior`` where it covers the parameter, else from the teacher's flat prior (``prior_bounds``)."""
        cfg = self.config
        bounds, m = cfg.prior_bounds(), cfg.particles
        drawn = {} if cfg.prior is None else priors.draw(cfg.prior, bounds, rng.key(seeds, rng.STREAM_PLANNER, -4), m)
        return {name: drawn[name] if name in drawn else
                priors.flat_draw(bounds, name, rng.uniform(rng.key(seeds, rng.STREAM_PLANNER, -1 - j), (m,)))
                for j, name in enumerate(cfg.prior_params)}

    def _eps_offset(self, state: BatchState, i: int) -> np.ndarray:
        """Per-particle, per-level eps offsets ``(particles, levels)`` added to each particle's eps; zeros for
        POMCP (the oracle sets its one particle's)."""
        return np.zeros(state["q"].shape[1:])

    def _belief_fields(self) -> tuple[str, ...]:
        """The per-particle arrays of the belief, as state fields."""
        return ("q", "eps", "lr")

    def _lapse(self, state: BatchState, i: int) -> np.ndarray:
        """Per-particle lapse rates; zero for POMCP (its learner never lapses)."""
        return np.zeros(state["eps"].shape[1], dtype=np.float32)

    def _root_jitter(self, eps: np.ndarray) -> float:
        """sd of the eps jitter of the search's root samples (thesis B.3: ``eps_jitter``)."""
        return self.config.eps_jitter

    def _rejuvenated(self, state: BatchState, i: int, row: np.ndarray) -> Rejuvenated:
        """The particles the filter step starts from, and the sd of each one's jitter: for POMCP the particles
        as they are, eps jittered by ``eps_jitter``, the rate and the offsets never (the thesis's filter)."""
        return Rejuvenated(state["eps"][i], state["lr"][i], self._eps_offset(state, i), self.config.eps_jitter)

    def _forget(self, episodes: int) -> float:
        """Probability that a particle forgets before a block of ``episodes`` (``belief_update``); 0 for POMCP."""
        return 0.0

    def _update_belief(self, state: BatchState, i: int, level: int, row: np.ndarray, key: int
                       ) -> tuple[dict[str, np.ndarray], float, int]:
        """Belief after the block ``row`` at ``level``: ({field: particles}, ess, degenerate)."""
        q, lapse = state["q"][i], self._lapse(state, i)
        r = self._rejuvenated(state, i, row)
        out = {"q": np.empty_like(q), "eps": np.empty_like(state["eps"][i]), "lr": np.empty_like(state["lr"][i]),
               "lapse": np.empty_like(lapse), "off": np.empty(r.off.shape, dtype=np.float32)}
        lo, hi = self.config.lr_prior
        ess, degenerate = belief_kernels.belief_update(
            q, r.eps, r.lr, lapse, r.off, int(state["levels"][i]), level, row, r.eps_jitter, r.lr_jitter,
            r.off_jitter, lo, hi, self._forget(len(row)), self.config.reward, np.array([key], dtype=np.uint64),
            out["q"], out["eps"], out["lr"], out["lapse"], out["off"])
        return {k: out[k] for k in self._belief_fields()}, ess, degenerate

    def _take_late(self, state: BatchState, level: int, outcomes: np.ndarray, run: tuple[int, int] = (0, 0)
                   ) -> BatchState:
        """Late outcomes (the engine's rules 5 and 7): the belief updated as for a block run at ``level``, the
        level they ran at, with a key of its own (the block's filter step uses 0, the search 1, the first late
        run 2; any other run 2 and its (key, index))."""
        counters = (2,) if run == (0, 0) else (2, *run)
        key = int(rng.key(state["seed"][0], rng.STREAM_PLANNER, state["step"][0], *counters))
        belief, _, degenerate = self._update_belief(state, 0, level, np.ascontiguousarray(outcomes, dtype=np.int8),
                                                    key)
        new = dict(state)
        for k in self._belief_fields():
            new[k] = state[k].copy()
            new[k][0] = belief[k]
        new["degenerate"] = state["degenerate"] + degenerate
        return new

    # -- decision --------------------------------------------------------------
    def _step(self, state, est, outcomes):
        fmt = state.get("belief_format")
        if fmt is None or np.any(fmt != BELIEF_FORMAT):
            raise StateFormatError(f"{self.name} belief format {fmt!r} is not {BELIEF_FORMAT}")
        b = len(state["level"])
        outcomes = np.ascontiguousarray(outcomes, dtype=np.int8)
        new = {k: np.empty_like(state[k]) for k in self._belief_fields()}
        degenerate = state["degenerate"].copy()
        next_level = np.empty(b, dtype=np.int64)
        names: tuple[str, ...] = ("success", "eps_mean", "eps_sd", "lr_mean", "ess", "value_decrement", "value_stay",
                                  "value_increment", "simulations", "no_reward_found")
        floor = self._increment_floor()
        if floor is not None:  # only where the rule is on, so a stored student's estimates are as they were
            names = (*names, "increment_held")
        estimate = {k: np.zeros(b) for k in names}
        for i in range(b):
            t0 = time.perf_counter()
            level, n_goal = int(state["level"][i]), int(state["levels"][i])
            seed, step = state["seed"][i], state["step"][i]
            pf_key = int(rng.key(seed, rng.STREAM_PLANNER, step, 0))
            belief, ess, degen = self._update_belief(state, i, level, outcomes[i], pf_key)
            if degen:
                log.warning("%s: every particle gave the observed block probability 0; kept them unweighted",
                            self.name)
            degenerate[i] += degen
            for k in self._belief_fields():
                new[k][i] = belief[k]
            q, eps, lr = belief["q"], belief["eps"], belief["lr"]
            off = belief["off"] if "off" in belief else self._eps_offset(state, i)
            values, sims, fallback, action = self._search(
                q, eps, lr, belief["lapse"] if "lapse" in belief else self._lapse(state, i), off, level,
                n_goal, int(rng.key(seed, rng.STREAM_PLANNER, step, 1)), t0, self._episodes(state, i, outcomes))
            s = lm.success_prob(q.astype(np.float64), eps.astype(np.float64)[:, None] + off, level)
            if floor is not None and action == INCREMENT and s.mean() < floor:  # the belief: it fails its level
                action = STAY if values[STAY] >= values[DECREMENT] else DECREMENT
                estimate["increment_held"][i] = 1.0
            next_level[i] = min(max(level + action - 1, 1), n_goal)
            e64 = eps.astype(np.float64)
            estimate["success"][i] = s.mean()
            estimate["eps_mean"][i], estimate["eps_sd"][i] = e64.mean(), e64.std()
            estimate["lr_mean"][i] = lr.astype(np.float64).mean()
            estimate["ess"][i] = ess
            for a, k in enumerate(("value_decrement", "value_stay", "value_increment")):
                estimate[k][i] = values[a]
            estimate["simulations"][i] = sims
            estimate["no_reward_found"][i] = float(fallback)
        fields = {**new, "degenerate": degenerate}
        return next_level, estimate, fields

    def _increment_floor(self) -> float | None:
        """``increment_min_success``, or None where the config has no such rule (the oracle's: the thesis's
        search, exactly)."""
        cfg = self.config
        return cfg.increment_min_success if isinstance(cfg, PomcpTeacherConfig) else None

    def _episodes(self, state: BatchState, i: int, outcomes: np.ndarray) -> int:
        """Episodes per simulated block: POMCP assumes ``episodes`` whatever the real blocks are."""
        return self.config.episodes

    def _gamma(self, episodes: int) -> float:
        """Discount per simulated block."""
        return self.config.gamma

    def _search(self, q, eps, lr, lapse, off, level, n_goal, key, t0, episodes):
        """Search from the belief; returns (root action values, simulations run, no reward found, action)."""
        cfg = self.config
        gamma = self._gamma(episodes)
        max_depth = _depth(gamma, cfg.horizon_threshold)
        cap = min(cfg.simulations, _MAX_NODES) + 1  # one node per simulation at most
        n_obs = {"transcript": 2**episodes, "count": episodes + 1, "binned": cfg.bins + 1}[cfg.observation]
        obs_mode = _OBS_MODES[cfg.observation]
        # Uninitialised: the kernel clears each node as it creates it, so only the pages used are touched.
        a_visits = np.empty(3 * cap, dtype=np.int32)
        a_value = np.empty(3 * cap)
        h_visits = np.empty(cap, dtype=np.int32)
        child = np.empty((3 * cap, n_obs), dtype=np.int32)
        counters = np.zeros(2, dtype=np.int64)
        votes = np.zeros(3, dtype=np.int64)
        n_max = q.shape[1]
        scratch = (np.empty(n_max), np.empty(n_max), np.empty(max_depth, dtype=np.int64), np.empty(max_depth))
        st = np.array([key], dtype=np.uint64)
        args = (level, n_goal, q, eps, lr, lapse, off, self._root_jitter(eps), episodes, cfg.reward,
                math.exp(cfg.log_threshold), gamma, max_depth, cfg.explore, obs_mode, cfg.bins,
                a_visits, a_value, h_visits, child, counters, votes, *scratch, st)
        self._simulate(args, counters, a_visits, a_value, t0)
        values = a_value[:3].copy()
        if values.max() > 0.0:
            return values, int(counters[1]), False, int(np.argmax(values))
        return values, int(counters[1]), True, int(np.argmax(votes))

    def _simulate(self, args: tuple, counters: np.ndarray, a_visits: np.ndarray, a_value: np.ndarray,
                  t0: float) -> None:
        """Run the search's simulations into the tree: ``simulations``, or fewer if ``time_budget_ms`` runs out.

        The kernel continues one random stream across calls, so simulations run in chunks give the same tree
        as one call with their total."""
        cfg = self.config
        if cfg.time_budget_ms is None:
            kernels.search(cfg.simulations, *args)
            return
        deadline = t0 + cfg.time_budget_ms / 1000.0
        while counters[1] < cfg.simulations:
            kernels.search(min(_CHUNK, cfg.simulations - int(counters[1])), *args)
            if time.perf_counter() >= deadline:
                break

    def describe(self, estimate):
        out = {k: v for k, v in estimate.items() if not k.startswith("value_")}
        out["values"] = {a: estimate[f"value_{a}"] for a in ("decrement", "stay", "increment")}
        out["simulations"] = int(out["simulations"])
        out["no_reward_found"] = bool(out["no_reward_found"])
        if "increment_held" in out:
            out["increment_held"] = bool(out["increment_held"])
        return out
