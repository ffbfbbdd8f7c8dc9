"""What the tracker asks of the things it is given: the curriculum env, the curriculum, and the training envs
the callback steers. Protocols (structural): any class with these members fits, no base class needed.

Importing this module needs nothing beyond the standard library; the RL pieces (``CurriculumWrapper``,
``TeacherCallback``, ``Tracker``) need the ``rl`` extra, and ``rl_import`` says so when it is missing.
"""

from __future__ import annotations

import importlib
from types import ModuleType
from typing import Any, Protocol, TypedDict, runtime_checkable

RL_EXTRA = "pip install 'teachd[rl]'"


@runtime_checkable
class CurriculumEnv(Protocol):
    """A gymnasium env a teacher can set the difficulty of (``sim.tracking.TrailEnv`` and ``PlumeEnv`` are).

    * ``set_params(params)``: run the next episodes on these task parameters (a level's, from
      ``LevelCurriculum.params``); ``CurriculumWrapper`` calls it on ``env.unwrapped`` just before a
      ``reset``, never in the middle of an episode.
    * ``reset(seed=..., options=...)`` and ``step(action)``: gymnasium's.
    * the outcome: the ``info`` of an episode's last step (terminated or truncated) has ``is_success``, a bool:
      whether the student solved the task. The teacher counts it as a success or a failure at the level
      the episode ran at.
    """

    def set_params(self, params: Any) -> None: ...

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[Any, dict[str, Any]]: ...

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]: ...


@runtime_checkable
class LevelCurriculum(Protocol):
    """The levels of a discrete curriculum (``sim.tracking.Curriculum`` is one): ``params(level)`` is level
    ``level``'s task parameters (1-based), and raises ``ValueError`` for a level it does not have."""

    def params(self, level: int) -> Any: ...


class CurriculumOutcome(TypedDict):
    """``info["curriculum_outcome"]`` at an episode's end, as ``CurriculumWrapper`` writes it."""

    level: int  # the level the episode ran at (which may be older than the one assigned since)
    success: bool
    episode: int  # the episode's number in its env, from 0: with the env's index, the trial's id
    #: The ``seq`` of the assignment the env applied when the episode began (None: the env was not told), which
    #: the teacher judges the episode against: its ``assignment_seq``.
    assignment_seq: int | None


class LevelQueue(Protocol):
    """A training env the callback steers (through ``VecEnv.env_method``): ``CurriculumWrapper`` is one."""

    def queue_level(self, level: int, assignment_seq: int | None = None) -> None:
        """Run ``level`` from the env's next episode on, under the assignment ``assignment_seq`` (the callback
        calls it for every new assignment, a new level or not; the episodes begun after it report that seq)."""
        ...


def rl_import(module: str, needed_by: str) -> ModuleType:
    """``module``, or an ImportError that names the extra to install."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise ImportError(f"{needed_by} needs {module.split('.')[0]}, from the rl extra: {RL_EXTRA}",
                          name=exc.name) from exc
