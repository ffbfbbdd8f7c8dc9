"""``Tracker``: one PPO student in a tracking world, taught through a ``TeacherLink``.

Puts the pieces together: training envs in the curriculum wrapper
(``envs.make_vec_env``), the thesis's PPO (``sim.tracking.ppo``), an
``OutcomePoster`` on the link, and the ``TeacherCallback``. ``learn(steps)``
trains for that many env transitions (all envs together) and can be called
again to continue; ``save``/``load`` keep the PPO weights for resuming (the
teacher's state lives with the teacher: the daemon, or the in-process link).
"""

from __future__ import annotations

import logging
from typing import Any

from sim.tracking.ppo import N_ENVS, make_ppo

from .callback import TeacherCallback
from .envs import make_vec_env
from .links import TeacherLink
from .poster import OutcomePoster

log = logging.getLogger(__name__)


class Tracker:
    def __init__(self, world: str, curriculum, link: TeacherLink, *, n_envs: int = N_ENVS, seed: int = 0,
                 vec: str = "subproc", env_kwargs: dict | None = None,
                 ppo_overrides: dict[str, Any] | None = None, run_id: str | None = None, segment: int = 0,
                 model_path: str | None = None, device: str = "auto", stop_on_graduation: bool = False,
                 poster_kwargs: dict | None = None, block_end_rollouts: int = 0):
        self.world, self.curriculum = world, curriculum
        self.poster = OutcomePoster(link, **(poster_kwargs or {}))
        first = self.poster.start()
        self.venv = make_vec_env(world, n_envs, curriculum=curriculum, level=first.level, seed=seed, vec=vec,
                                 env_kwargs=env_kwargs, assignment_seq=first.seq)
        if model_path:
            from stable_baselines3 import PPO

            self.model = PPO.load(model_path, env=self.venv, device=device)
        else:
            self.model = make_ppo(world, self.venv, seed=seed, device=device, **(ppo_overrides or {}))
        self.callback = TeacherCallback(self.poster, run_id=run_id, segment=segment,
                                        stop_on_graduation=stop_on_graduation,
                                        block_end_rollouts=block_end_rollouts)

    def learn(self, timesteps: int) -> None:
        self.model.learn(total_timesteps=int(timesteps), callback=self.callback, reset_num_timesteps=False,
                         progress_bar=False)

    @property
    def assignment(self):
        return self.poster.latest

    def save(self, path: str) -> None:
        self.model.save(path)

    def close(self) -> None:
        self.poster.close()
        self.venv.close()
