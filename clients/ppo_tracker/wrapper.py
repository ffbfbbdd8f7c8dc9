"""``CurriculumWrapper``: the level a teacher assigned, applied at an env's next reset.

Wraps a tracking env (``sim.tracking``) and a ``Curriculum``. ``queue_level(n)``
(called by the callback through ``VecEnv.env_method``) takes effect at the
next ``reset``, never in the middle of an episode; the episode then runs on
``curriculum.params(n)``. When an episode ends (terminated or truncated),
``info["curriculum_outcome"]`` says what the teacher needs: the level the
episode actually ran at, its success, and the episode's number in this env.
``info["curriculum_level"]`` is on every step and reset.

This mirrors the reference's ``queue_map`` (spec 4.2), except that it
carries a level number rather than a map object, so that the daemon's
``off_level`` rule can tell an episode that ran on an old level from one on
the level assigned.
"""

from __future__ import annotations

from typing import Any

from .contract import CurriculumEnv, CurriculumOutcome, LevelCurriculum, rl_import

gym = rl_import("gymnasium", "clients.ppo_tracker.CurriculumWrapper")


class CurriculumWrapper(gym.Wrapper):
    """A curriculum env taught by teachd: the level assigned runs from the env's next reset on, and every
    finished episode reports the level it ran at and whether it succeeded.

    ``env``: a gymnasium env whose ``unwrapped`` is a ``CurriculumEnv`` (it has ``set_params``, and puts
    ``is_success`` in the info of an episode's last step); ``curriculum``: a ``LevelCurriculum`` (its
    ``params(level)`` are what ``set_params`` gets); ``level``: the first level, 1-based.

    ``queue_level(n)`` (the ``LevelQueue`` the callback calls through ``VecEnv.env_method``) takes effect at
    the next ``reset``. At an episode's end ``info["curriculum_outcome"]`` is a ``CurriculumOutcome``;
    ``info["curriculum_level"]`` is on every step and reset.
    """

    def __init__(self, env: Any, curriculum: LevelCurriculum, level: int = 1):
        if not isinstance(env.unwrapped, CurriculumEnv):
            raise TypeError(f"{type(env.unwrapped).__name__} cannot be taught: a curriculum env has "
                            "set_params(params), reset and step (clients.ppo_tracker.contract.CurriculumEnv)")
        super().__init__(env)
        self.curriculum = curriculum
        self.level = int(level)
        self._queued: int | None = int(level)
        self.episodes = 0

    def queue_level(self, level: int) -> None:
        """Run ``level`` from the next episode on.

        1-based; checked now, so a bad level fails at the caller.
        """
        self.curriculum.params(level)
        self._queued = int(level)

    def reset(self, *, seed=None, options=None):
        if self._queued is not None:
            self.level, self._queued = self._queued, None
            self.env.unwrapped.set_params(self.curriculum.params(self.level))
        obs, info = self.env.reset(seed=seed, options=options)
        info["curriculum_level"] = self.level
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["curriculum_level"] = self.level
        if terminated or truncated:
            outcome: CurriculumOutcome = {"level": self.level, "success": bool(info.get("is_success", False)),
                                          "episode": self.episodes}
            info["curriculum_outcome"] = outcome
            self.episodes += 1
        return obs, reward, terminated, truncated, info
