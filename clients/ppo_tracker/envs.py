"""Training envs for the tracker: tracking worlds in the curriculum wrapper, vectorised for SB3."""

from __future__ import annotations

from sim.tracking.ppo import N_ENVS, world_env_class

from .wrapper import CurriculumWrapper


class EnvFactory:
    """A picklable constructor of one training env (SubprocVecEnv sends it to a worker process)."""

    def __init__(self, world: str, curriculum=None, level: int = 1, env_kwargs: dict | None = None,
                 assignment_seq: int | None = None):
        self.world, self.curriculum, self.level, self.assignment_seq = world, curriculum, level, assignment_seq
        self.env_kwargs = dict(env_kwargs or {})

    def __call__(self):
        from stable_baselines3.common.monitor import Monitor

        env = world_env_class(self.world)(**self.env_kwargs)
        if self.curriculum is not None:
            env = CurriculumWrapper(env, self.curriculum, level=self.level, assignment_seq=self.assignment_seq)
        return Monitor(env, info_keywords=("is_success",))


def make_vec_env(world: str, n_envs: int = N_ENVS, *, curriculum=None, level: int = 1, seed: int = 0,
                 vec: str = "subproc", env_kwargs: dict | None = None, assignment_seq: int | None = None):
    """``n_envs`` training envs, starting on ``level`` of the assignment ``assignment_seq``.

    ``vec``: "subproc" (a process each, as the reference) or "dummy" (in-process).
    """
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    fns = [EnvFactory(world, curriculum, level, env_kwargs, assignment_seq) for _ in range(n_envs)]
    if vec == "subproc":
        venv = SubprocVecEnv(fns, start_method="spawn")
    elif vec == "dummy":
        venv = DummyVecEnv(fns)
    else:
        raise ValueError("vec must be 'subproc' or 'dummy'")
    venv.seed(seed)
    return venv
