"""``CurriculumWrapper``: the level a teacher assigned, applied at an env's next reset.

Wraps a tracking env (``sim.tracking``) and a ``Curriculum``. ``queue_level(n,
seq)`` (called by the callback through ``VecEnv.env_method`` for every new
assignment) takes effect at the next ``reset``, never in the middle of an
episode; the episode then runs on ``curriculum.params(n)`` under assignment
``seq``. When an episode ends (terminated or truncated),
``info["curriculum_outcome"]`` says what the teacher needs: the level the
episode actually ran at, the assignment it ran under (the one applied when it
began: the teacher judges it against that one, however late it is posted), its
success, and the episode's number in this env. ``info["curriculum_level"]``
is on every step and reset.

This mirrors the reference's ``queue_map`` (spec 4.2), except that it
carries a level number and the assignment's ``seq`` rather than a map
object, so that the teacher can judge each episode against the assignment it
ran under: one begun before the teacher moved is evidence about the level it
ran at (``late``), never a level the env got wrong (``off_level``).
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
    ``params(level)`` are what ``set_params`` gets); ``level``: the first level, 1-based, and
    ``assignment_seq`` the ``seq`` of the assignment that named it (``OutcomePoster.start()``'s); left out,
    the first episode does not say which assignment it ran under, and the client guesses it.

    ``queue_level(n, seq)`` (the ``LevelQueue`` the callback calls through ``VecEnv.env_method``) takes effect
    at the next ``reset``. At an episode's end ``info["curriculum_outcome"]`` is a ``CurriculumOutcome``;
    ``info["curriculum_level"]`` is on every step and reset.
    """

    def __init__(self, env: Any, curriculum: LevelCurriculum, level: int = 1, assignment_seq: int | None = None):
        if not isinstance(env.unwrapped, CurriculumEnv):
            raise TypeError(f"{type(env.unwrapped).__name__} cannot be taught: a curriculum env has "
                            "set_params(params), reset and step (clients.ppo_tracker.contract.CurriculumEnv)")
        super().__init__(env)
        self.curriculum = curriculum
        self.level = int(level)
        self.assignment_seq = assignment_seq  # the assignment the episode under way runs under
        self._queued: tuple[int, int | None] | None = (int(level), assignment_seq)
        self.episodes = 0

    def queue_level(self, level: int, assignment_seq: int | None = None) -> None:
        """Run ``level`` from the next episode on, under assignment ``assignment_seq``.

        1-based; checked now, so a bad level fails at the caller.
        """
        self.curriculum.params(level)
        self._queued = (int(level), None if assignment_seq is None else int(assignment_seq))

    def reset(self, *, seed=None, options=None):
        if self._queued is not None:
            (self.level, self.assignment_seq), self._queued = self._queued, None
            self.env.unwrapped.set_params(self.curriculum.params(self.level))
        obs, info = self.env.reset(seed=seed, options=options)
        info["curriculum_level"] = self.level
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["curriculum_level"] = self.level
        if terminated or truncated:
            outcome: CurriculumOutcome = {"level": self.level, "success": bool(info.get("is_success", False)),
                                          "episode": self.episodes, "assignment_seq": self.assignment_seq}
            info["curriculum_outcome"] = outcome
            self.episodes += 1
        return obs, reward, terminated, truncated, info
