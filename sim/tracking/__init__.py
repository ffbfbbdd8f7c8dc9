"""The naturalistic tracking worlds of thesis chapter 4: odour trails and plumes as Gymnasium environments.

* ``trail``: generalized worm-like-chain trails (``TrailParams``, ``sample_trail``).
* ``plume``: the Vergassola encounter-rate plume (``PlumeParams``, ``Plume``).
* ``render``: the egocentric observation, drawn incrementally, and the redraw baseline.
* ``env``: ``TrailEnv`` and ``PlumeEnv``.
* ``curricula``: the thesis's and the reference's difficulty schedules, discrete and continuous.
* ``picture``: pictures of a world and an agent's path (``render_mode="rgb_array"``).
* ``ppo``: the thesis's PPO student (stable-baselines3; imported only when asked for).
* ``speed``: env steps per second of the renderers (``teachd bench envs``).

Needs the ``rl`` extra (gymnasium); ``import sim`` alone does not import this package.
"""

from __future__ import annotations

import gymnasium as gym

from .curricula import PLUME_SCHEDULES, TRAIL_SCHEDULES, Curriculum, plume_curriculum, trail_curriculum
from .env import PlumeEnv, TrackingEnv, TrailEnv
from .plume import Plume, PlumeParams
from .render import IncrementalRenderer, RedrawRenderer, ViewGeometry
from .trail import Trail, TrailParams, sample_trail

for _id, _cls in (("teachd/Trail-v0", "TrailEnv"), ("teachd/Plume-v0", "PlumeEnv")):
    if _id not in gym.registry:
        gym.register(id=_id, entry_point=f"sim.tracking.env:{_cls}")

__all__ = [
    "PLUME_SCHEDULES",
    "TRAIL_SCHEDULES",
    "Curriculum",
    "IncrementalRenderer",
    "Plume",
    "PlumeEnv",
    "PlumeParams",
    "RedrawRenderer",
    "TrackingEnv",
    "Trail",
    "TrailEnv",
    "TrailParams",
    "ViewGeometry",
    "plume_curriculum",
    "sample_trail",
    "trail_curriculum",
]
