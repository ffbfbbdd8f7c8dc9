"""The PPO tracker: an RL trainer taught by teachd (thesis chapter 4; reference ``CurriculumCallback``).

* ``CurriculumWrapper`` (wrapper): applies an assigned level at an env's next
  reset and reports each finished episode's level and outcome.
* ``TeacherCallback`` (callback): an SB3 callback that hands every outcome of
  every training env to an ``OutcomePoster`` and queues new levels on the envs.
* ``OutcomePoster`` (poster): posts outcomes in batches from a background
  thread, off the training loop's critical path; keeps them through an
  outage and posts them when the teacher is back, never waiting for a
  decision in the making.
* ``HttpLink`` / ``InProcessLink`` (links): the daemon over HTTP, or the
  daemon's engine in this process for quick runs; ``Posted``, what a post
  did (the assignment after it, each trial's verdict).
* ``student_spec`` (presets): the reference's deep-RL teacher settings as a
  daemon student.
* ``Tracker`` (tracker): all of it around one PPO student.

* ``CurriculumEnv``, ``LevelCurriculum``, ``LevelQueue``, ``CurriculumOutcome``
  (contract): what an env, a curriculum and a training env must provide.
* ``reach.ReachEnv`` / ``reach.reach_curriculum``: a 1-D reach task whose
  episodes last a few steps, for the plumbing at a high episode rate.

The links, the poster and the contract need only the base install; the
wrapper, the callback and the tracker need the ``rl`` extra (importing them
without it is an ImportError that says ``pip install 'teachd[rl]'``). Talks to
the daemon over HTTP only; the in-process link imports ``server.teaching``
when it is used.
"""

from __future__ import annotations

import importlib

from .contract import RL_EXTRA, CurriculumEnv, CurriculumOutcome, LevelCurriculum, LevelQueue
from .links import (
    Assignment,
    FatalLinkError,
    HttpLink,
    InProcessLink,
    LinkError,
    Posted,
    TeacherLink,
    new_run_id,
)
from .poster import OutcomePoster
from .presets import student_spec

#: The RL pieces, imported when asked for: they import gymnasium, SB3 and torch (the rl extra).
_RL = {"CurriculumWrapper": ".wrapper", "TeacherCallback": ".callback", "Tracker": ".tracker"}


def __getattr__(name):
    if name not in _RL:
        raise AttributeError(name)
    try:
        module = importlib.import_module(_RL[name], __name__)
    except ImportError as exc:
        if RL_EXTRA in str(exc):
            raise
        raise ImportError(f"clients.ppo_tracker.{name} needs {exc.name or 'the RL libraries'}, from the rl extra: "
                          f"{RL_EXTRA}", name=exc.name) from exc
    return getattr(module, name)


__all__ = ["Assignment", "CurriculumEnv", "CurriculumOutcome", "CurriculumWrapper", "FatalLinkError", "HttpLink",
           "InProcessLink", "LevelCurriculum", "LevelQueue", "LinkError", "OutcomePoster", "Posted", "TeacherCallback",
           "TeacherLink", "Tracker", "new_run_id", "student_spec"]
