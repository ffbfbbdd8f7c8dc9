"""``ReachEnv``: a 1-D reach task whose episodes last a few steps, and its curriculum ``reach_curriculum``.

The agent starts at 0 on a line and must reach the goal at ``distance``
(steps right) within ``max_steps``; each action (0 left, 1 right) slips to the
other one with probability ``slip``. Level ``k`` of ``reach_curriculum(n)``
puts the goal ``k + 1`` steps away with ``k + 3`` steps to get there, so an
episode lasts two to ``n + 3`` steps and a vectorised trainer of 8 envs
finishes a thousand episodes a second or more on one core. That is what it is for: the
plumbing between a trainer and the teacher at a high episode rate (many
episodes under way when the teacher moves, many per post, a backlog after an
outage), not learning anything of interest.

Fits ``contract.CurriculumEnv`` (``set_params``, ``info["is_success"]`` at an
episode's end) and ``contract.LevelCurriculum`` (with ``n_levels``, ``tau``,
``name`` and ``daemon_curriculum()``, what ``student_spec`` reads). Needs the
``rl`` extra (gymnasium).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .contract import rl_import

gym = rl_import("gymnasium", "clients.ppo_tracker.reach")


@dataclass(frozen=True)
class ReachParams:
    distance: int = 1
    max_steps: int = 3
    slip: float = 0.1


@dataclass(frozen=True)
class ReachCurriculum:
    """Level ``k`` (1-based): the goal ``k + 1`` steps away, ``k + 3`` steps allowed."""

    n_levels: int = 8
    slip: float = 0.1
    tau: float = 0.9
    name: str = "reach"

    def params(self, level: int) -> ReachParams:
        if not 1 <= int(level) <= self.n_levels:
            raise ValueError(f"level must be in 1..{self.n_levels}, got {level}")
        return ReachParams(distance=int(level) + 1, max_steps=int(level) + 3, slip=self.slip)

    def daemon_curriculum(self) -> dict:
        return {"kind": "discrete", "levels": self.n_levels}


def reach_curriculum(n_levels: int = 8, slip: float = 0.1, tau: float = 0.9) -> ReachCurriculum:
    return ReachCurriculum(n_levels=n_levels, slip=slip, tau=tau)


class ReachEnv(gym.Env):
    """Observation: (position / distance, steps left / max_steps); reward 1 on reaching the goal."""

    metadata = {"render_modes": []}  # noqa: RUF012 (gymnasium's class attribute)

    def __init__(self, params: ReachParams | None = None):
        self.params = params or ReachParams()
        self.observation_space = gym.spaces.Box(low=-2.0, high=2.0, shape=(2,), dtype=np.float32)
        self.action_space = gym.spaces.Discrete(2)
        self._pos = 0
        self._t = 0

    def set_params(self, params: ReachParams) -> None:
        self.params = params

    def _obs(self) -> np.ndarray:
        p = self.params
        return np.array([self._pos / p.distance, (p.max_steps - self._t) / p.max_steps], dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self._pos, self._t = 0, 0
        return self._obs(), {}

    def step(self, action):
        p = self.params
        right = int(action) == 1
        if self.np_random.random() < p.slip:
            right = not right
        self._pos = max(self._pos + (1 if right else -1), -p.distance)
        self._t += 1
        success = self._pos >= p.distance
        truncated = not success and self._t >= p.max_steps
        return self._obs(), float(success), success, truncated, {"is_success": success}
