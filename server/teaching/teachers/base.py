"""The one contract every teacher follows.

A teacher picks the next level from the student's transcript alone. It is
configured once (a pydantic model: a bad parameter is refused with a message
naming it) and is otherwise stateless: everything that changes lives in an
explicit state that the caller keeps.

* ``init(curriculum, seed) -> state``: the state before any trial; its ``level``
  is the first assignment.
* ``step(state, outcomes) -> (decision, state)``: one block of outcomes
  (1 = success) observed on the assigned level, the decision, the new state.
* ``override(state, level) -> state``: a trainer set the level; the teacher
  continues from there.
* ``step(..., late=[(level, outcomes), ...])``: outcomes observed at other
  levels since the last step (the engine's late outcomes: trials run under an
  earlier assignment, by a rig or env that had not yet switched), taken in
  before the block, run by run (``_take_late``): by the estimator's update at
  that level, or the teacher's own model. ``take_late`` takes runs in without
  a step. A teacher with neither does not take them (``takes_late()``
  False). Each run has a key of its own (``late_key``, its index), so a
  filter that draws never reuses a draw.

Decisions are a pure function of (config, seed, transcript): randomness comes
from ``rng`` keyed by (seed, step), never from a hidden generator, so a stored
transcript replayed gives the same decisions. State round-trips through JSON
(``state.to_json`` / ``from_json``) without changing any later decision.

The logic is written once, over a batch of students (``init_batch`` /
``step_batch`` on ``BatchState`` arrays); the single-student methods are that
code on a batch of one. The daemon uses the latter, the benchmarks the former.

Graduation: a student graduates the first time the teacher judges the final
level mastered. A teacher with a model of the learner may judge it by that
model (``_mastered``); teachers with an estimator ask it
(``mastered(graduate_tau)``); the others keep an EMA of the outcomes seen on
the final level. A graduated
student is held on the final level (the teacher keeps estimating but no longer
moves it; e.g. the reference Adaptive tree would otherwise walk a saturated
student back down, reading ``ds == 0`` at an EMA of exactly 1.0 as worsening).
An override ends the hold: the teacher takes over from the trainer's level
and may graduate the student again. So does the teacher's own model, for a
teacher that has one (``_unlearned``): when it judges the student has lost
the final level (it forgot, say, over a long break), the hold ends and the
student is taught again.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from .. import state as state_codec
from ..curriculum import ContinuousCurriculum, DiscreteCurriculum
from ..estimators import Estimator, make_estimator
from ..state import BatchState

DECREMENT, STAY, INCREMENT, GRADUATE = 0, 1, 2, 3
ACTIONS = ("decrement", "stay", "increment", "graduate")
_EST = "est."
#: The estimator's step key for late outcomes taken in before step ``t``'s block: ``LATE_STEP - t`` (the first
#: run of key 0); any other run (``late_key`` k, index i) draws under ``_late_step``, far below.
LATE_STEP = -3
_LATE_RUNS = -(1 << 40)


class TeacherConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    graduate_tau: float = Field(0.95, gt=0.0, lt=1.0,
                                description="success estimate on the final level at which the student graduates")

    #: Parameters added after students were stored, with the value in effect before they existed: a stored
    #: config that lacks one takes that value, not today's default (``config.stored_config``), so a student
    #: keeps deciding as it did.
    ADDED_LATER: ClassVar[dict[str, Any]] = {}


@dataclass(frozen=True)
class Decision:
    action: str
    level: int
    estimate: dict[str, Any] = field(default_factory=dict)
    graduated: bool = False
    #: Continuous curricula only: ``low + level * resolution`` and the current increment.
    difficulty: float | None = None
    increment: float | None = None


@dataclass
class BatchDecision:
    action: np.ndarray  # (B,) codes into ACTIONS
    level: np.ndarray  # (B,) next level, 1-based
    estimate: dict[str, np.ndarray]


class Teacher(ABC):
    """Base of all teachers; subclasses implement ``_init`` and ``_step`` over batches."""

    name: ClassVar[str]
    Config: ClassVar[type[TeacherConfig]] = TeacherConfig
    #: Name of the estimator used when none is given; None: the teacher takes none.
    default_estimator: ClassVar[str | None] = None
    #: The curriculum kind the teacher works on.
    curriculum_kind: ClassVar[str] = "discrete"
    final_discount: ClassVar[float] = 0.8
    #: An instance of ``Config``; each subclass narrows the type to its own config class.
    config: TeacherConfig
    #: None exactly when ``default_estimator`` is; teachers that take one narrow the type to ``Estimator``.
    estimator: Estimator | None

    def __init__(self, params: TeacherConfig | dict | None = None, estimator: Estimator | str | None = None,
                 estimator_params: dict | None = None):
        self.config = params if isinstance(params, self.Config) else self.Config.model_validate(params or {})
        if self.default_estimator is None:
            if estimator is not None:
                raise ValueError(f"teacher {self.name!r} takes no estimator")
            self.estimator = None
        elif isinstance(estimator, Estimator):
            self.estimator = estimator
        else:
            self.estimator = make_estimator(estimator or self.default_estimator, estimator_params)

    # -- what subclasses provide ------------------------------------------------
    @abstractmethod
    def _init(self, n_levels: np.ndarray, seeds: np.ndarray) -> BatchState:
        """Teacher fields of the initial state; must include ``level``."""

    @abstractmethod
    def _step(self, state: BatchState, est: BatchState | None, outcomes: np.ndarray
              ) -> tuple[np.ndarray, dict[str, np.ndarray], BatchState]:
        """Return (next level, estimate, updated teacher fields)."""

    def _mastered(self, state: BatchState, estimate: dict[str, np.ndarray]) -> np.ndarray | None:
        """Whether the final level is mastered, by the teacher's own model (checked on the final level only);
        None: by the estimator, or else the EMA of outcomes (see the module docstring)."""
        return None

    def _unlearned(self, state: BatchState, estimate: dict[str, np.ndarray]) -> np.ndarray | None:
        """Whether a graduated student has lost the final level, by the teacher's own model (which then ends the
        hold); None: never (the hold lasts until an override)."""
        return None

    def check(self, curriculum: DiscreteCurriculum | ContinuousCurriculum, decide_every: int) -> None:
        """Refuse (``ValueError``, naming the parameter) a config that cannot run on ``curriculum`` with blocks of
        ``decide_every``: a constraint between the teacher's parameters and the rest of the student's config."""
        return None

    def describe(self, estimate: dict[str, Any]) -> dict[str, Any]:
        """Turn one student's numeric estimate into its public form."""
        return estimate

    @classmethod
    def takes_late(cls) -> bool:
        """Whether ``step`` can take outcomes observed at another level (``late``): by the estimator (a teacher
        with a default estimator always has one), or the teacher's own ``_take_late``."""
        return cls.default_estimator is not None or cls._take_late is not Teacher._take_late

    def _take_late(self, state: BatchState, level: int, outcomes: np.ndarray, run: tuple[int, int] = (0, 0)
                   ) -> BatchState:
        """The batch-of-one state after ``outcomes`` (1 = success) observed at ``level``, before the next block:
        the estimator's update at that level. ``run``: (late key, index) of the run, which keys its draws."""
        est = self.estimator_state(state)
        if self.estimator is None or est is None:
            raise ValueError(f"teacher {self.name!r} takes no late outcomes")
        # Keyed apart from the block's update at the same step (an estimator that draws, the particle filter,
        # must not reuse its draws): steps counted down from LATE_STEP, below the initial draws' -1 and -2.
        est = self.estimator.update_batch(est, np.array([level]), outcomes[None, :], _late_step(state["step"], run))
        return {**state, **{_EST + k: v for k, v in est.items()}}

    def _take_runs(self, batch: BatchState, late: Any, late_key: int) -> BatchState:
        for i, (level, outcomes) in enumerate(_runs(late)):
            if len(outcomes):
                batch = self._take_late(batch, int(level), _outcome_row(outcomes), (late_key, i))
        return batch

    def take_late(self, state: dict[str, Any], late: Any, late_key: int) -> dict[str, Any]:
        """``late`` runs (level, outcomes) taken in without a step, keyed ``late_key`` (the engine's cap on the
        outcomes it holds for the next step)."""
        return state_codec.to_json(self._take_runs(state_codec.from_json(state), late, late_key))

    # -- batched contract -------------------------------------------------------
    def init_batch(self, n_levels, seeds) -> BatchState:
        n_levels = np.asarray(n_levels, dtype=np.int64)
        seeds = np.asarray(seeds, dtype=np.int64)
        if n_levels.ndim != 1 or np.any(n_levels < 1) or seeds.shape != n_levels.shape:
            raise ValueError("n_levels must be positive and match seeds in shape")
        b = len(n_levels)
        state: BatchState = {"levels": n_levels.copy(), "seed": seeds.copy(), "step": np.zeros(b, dtype=np.int64),
                             "graduated": np.zeros(b, dtype=bool), "final_avg": np.zeros(b)}
        state.update(self._init(n_levels, seeds))
        if self.estimator is not None:
            for k, v in self.estimator.init_batch(n_levels, seeds).items():
                state[_EST + k] = v
        return state

    def estimator_state(self, state: BatchState) -> BatchState | None:
        if self.estimator is None:
            return None
        return {k[len(_EST):]: v for k, v in state.items() if k.startswith(_EST)}

    def step_batch(self, state: BatchState, outcomes) -> tuple[BatchDecision, BatchState]:
        outcomes = np.asarray(outcomes)
        if outcomes.ndim != 2 or outcomes.shape[0] != len(state["level"]) or outcomes.shape[1] < 1:
            raise ValueError("outcomes must have shape (students, trials) with at least one trial")
        level, n = state["level"], state["levels"]
        estimator, est = self.estimator, self.estimator_state(state)  # est is None exactly when estimator is
        if estimator is not None and est is not None:
            est = estimator.update_batch(est, level, outcomes, state["step"])
        next_level, estimate, fields = self._step(state, est, outcomes)
        next_level = np.clip(np.asarray(next_level, dtype=np.int64), 1, n)

        on_final = level == n
        final_avg = state["final_avg"]
        by_model = self._mastered(state, estimate)
        if by_model is not None:
            final_mastered = by_model
        elif estimator is not None and est is not None:
            final_mastered = estimator.mastered(est, self.config.graduate_tau)
        else:
            d = self.final_discount
            for x in outcomes.T.astype(np.float64):
                final_avg = np.where(on_final, (1 - d) * x + d * final_avg, final_avg)
            final_mastered = final_avg > self.config.graduate_tau
        held = state["graduated"]
        unlearned = self._unlearned(state, estimate)
        if unlearned is not None:
            held = held & ~unlearned
        graduate_now = on_final & final_mastered & ~held
        next_level = np.where(graduate_now | held, n, next_level)
        action = np.sign(next_level - level).astype(np.int8) + 1
        action = np.where(graduate_now, GRADUATE, action).astype(np.int8)

        new_state = dict(state)
        new_state.update(fields)
        if est is not None:
            new_state.update({_EST + k: v for k, v in est.items()})
        new_state.update({"level": next_level, "step": state["step"] + 1, "final_avg": final_avg,
                          "graduated": held | graduate_now})
        return BatchDecision(action=action, level=next_level, estimate=estimate), new_state

    def override_batch(self, state: BatchState, level) -> BatchState:
        new_state = dict(state)
        new_state["level"] = np.clip(np.asarray(level, dtype=np.int64), 1, state["levels"])
        new_state["graduated"] = np.zeros_like(state["graduated"])
        return new_state

    # -- single student (JSON state) --------------------------------------------
    def init(self, curriculum: DiscreteCurriculum | ContinuousCurriculum | int, seed: int) -> dict[str, Any]:
        if isinstance(curriculum, int):
            curriculum = DiscreteCurriculum(levels=curriculum)
        if curriculum.kind != self.curriculum_kind:
            raise ValueError(f"teacher {self.name!r} teaches {self.curriculum_kind} curricula, "
                             f"not {curriculum.kind} ones")
        return state_codec.to_json(self._init_one(curriculum, seed))

    def _init_one(self, curriculum: DiscreteCurriculum | ContinuousCurriculum, seed: int) -> BatchState:
        """The initial batch-of-one state on ``curriculum``, of this teacher's ``curriculum_kind``."""
        if not isinstance(curriculum, DiscreteCurriculum):
            raise TypeError(f"teacher {self.name!r} has no initial state for a {curriculum.kind} curriculum")
        return self.init_batch(np.array([curriculum.levels]), np.array([seed]))

    def step(self, state: dict[str, Any], outcomes, late: Any = None) -> tuple[Decision, dict[str, Any]]:
        """One block of ``outcomes`` on the assigned level; ``late``: the runs (level, outcomes) observed at other
        levels since the last step (or one such pair), taken in first (``_take_late``)."""
        row = _outcome_row(outcomes)
        batch = state_codec.from_json(state)
        if late is not None:
            batch = self._take_runs(batch, late, 0)
        decision, new_state = self.step_batch(batch, row[None, :])
        estimate = {k: _scalar(v[0]) for k, v in decision.estimate.items()}
        level = int(decision.level[0])
        continuous = {}
        if "resolution" in new_state:
            res = float(new_state["resolution"][0])
            continuous = {"difficulty": float(new_state["low"][0]) + level * res,
                          "increment": float(new_state["inc"][0]) * res}
        return (Decision(action=ACTIONS[int(decision.action[0])], level=level, estimate=self.describe(estimate),
                         graduated=bool(new_state["graduated"][0]), **continuous),
                state_codec.to_json(new_state))

    def override(self, state: dict[str, Any], level: int) -> dict[str, Any]:
        return state_codec.to_json(self.override_batch(state_codec.from_json(state), np.array([level])))

    @staticmethod
    def level(state: dict[str, Any]) -> int:
        return int(state["fields"]["level"])


def _runs(late: Any) -> list[tuple[int, Any]]:
    """``late`` as a list of (level, outcomes) runs: one pair is one run."""
    if isinstance(late, tuple) and len(late) == 2 and isinstance(late[0], (int, np.integer)):
        return [late]
    return list(late)


def _late_step(step: np.ndarray, run: tuple[int, int]) -> np.ndarray:
    """The estimator's step key of a late run: ``LATE_STEP - step`` for the first run of key 0 (as every rule-5
    outcome has), else one of its own per (step, key, index)."""
    key, index = run
    if key == 0 and index == 0:
        return LATE_STEP - step
    return _LATE_RUNS - (step * 4096 + key) * 65536 - index


def _outcome_row(outcomes) -> np.ndarray:
    row = np.asarray(list(outcomes), dtype=np.int64)
    if row.ndim != 1 or row.size == 0 or np.any((row != 0) & (row != 1)):
        raise ValueError("outcomes must be a non-empty sequence of 0 (failure) and 1 (success)")
    return row


def _scalar(v):
    v = np.asarray(v)
    return v.item() if v.ndim == 0 else v.tolist()
