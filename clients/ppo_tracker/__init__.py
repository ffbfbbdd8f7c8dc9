"""The PPO tracker: an RL trainer taught by teachd (thesis chapter 4; reference ``CurriculumCallback``).

* ``CurriculumWrapper`` (wrapper): applies an assigned level at an env's next
  reset and reports each finished episode's level and outcome.
* ``TeacherCallback`` (callback): an SB3 callback that hands every outcome of
  every training env to an ``OutcomePoster`` and queues new levels on the envs.
* ``OutcomePoster`` (poster): posts outcomes in batches from a background
  thread, off the training loop's critical path.
* ``HttpLink`` / ``InProcessLink`` (links): the daemon over HTTP, or the
  daemon's engine in this process for quick runs.
* ``student_spec`` (presets): the reference's deep-RL teacher settings as a
  daemon student.
* ``Tracker`` (tracker): all of it around one PPO student.

Needs the ``rl`` extra. Talks to the daemon over HTTP only; the in-process
link imports ``server.teaching`` when it is used.
"""

from __future__ import annotations

from .links import Assignment, FatalLinkError, HttpLink, InProcessLink, LinkError, TeacherLink, new_run_id
from .poster import OutcomePoster
from .presets import student_spec
from .wrapper import CurriculumWrapper


def __getattr__(name):  # the SB3 pieces import torch: only when asked for
    if name == "TeacherCallback":
        from .callback import TeacherCallback

        return TeacherCallback
    if name == "Tracker":
        from .tracker import Tracker

        return Tracker
    raise AttributeError(name)


__all__ = ["Assignment", "CurriculumWrapper", "FatalLinkError", "HttpLink", "InProcessLink", "LinkError",
           "OutcomePoster", "TeacherCallback", "TeacherLink", "Tracker", "new_run_id", "student_spec"]
