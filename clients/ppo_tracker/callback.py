"""``TeacherCallback``: the SB3 side of the tracker (reference ``CurriculumCallback``, spec 5.1).

At training start it applies the teacher's first level to every env. At each
``VecEnv.step`` it takes the finished episodes' outcomes from ``infos`` (the
``CurriculumWrapper`` puts them there), hands them to the ``OutcomePoster``
with stable trial ids ``{run}.{segment}.{env}.{episode}`` (``run_id``: made
fresh per callback unless given, time and random, so a re-run script never
reuses the ids of an earlier run) and the ``assignment_seq`` the env ran the
episode under, and, when the poster holds a newer assignment, queues its level
and seq on all envs (they switch at their next reset). A newer assignment is
a new ``(seq, level)``: a new decision, or a decision the teacher reopened
(it took in more episodes of the assignment before it) and made again under
the same seq. Nothing here waits on the network.

Departure from the reference: the reference asks its teacher for a new level
every 3 x 1024 vector steps and evaluates the student on 20 deterministic
episodes for it; here the teacher sees every training episode, as the daemon
sees every trial of an animal, and decides every ``decide_every`` of them.
Evaluation on the target task is the harness's business (``clients.ppo_tracker.experiment``).

``block_end_rollouts`` (0: off): every that many PPO rollouts, mark the end
of a block, so the teacher also decides there on whatever episodes are
pending; with a large ``decide_every`` this follows the reference's timing (a
decision every 3 x 1024 vector steps: ``block_end_rollouts=3`` at
``n_steps=1024``). The mark's id is ``{run}.{segment}.rollout{n}``.

``stop_on_graduation``: end ``learn`` once the teacher graduates the student.
A ``FatalLinkError`` the poster met (a real error: the key or the student
refused, trial ids reused, many episodes in a row at levels their assignments
never named) is raised from the next step: training stops, with the fix. An
outage or a slow decision never stops it (the poster keeps the outcomes and
posts them when it can).
``trajectory`` records ``(num_timesteps, level, seq, decision)`` for every
assignment applied.
"""

from __future__ import annotations

import logging

from .contract import CurriculumOutcome, LevelQueue, rl_import
from .links import Assignment, new_run_id
from .poster import OutcomePoster

BaseCallback = rl_import("stable_baselines3.common.callbacks", "clients.ppo_tracker.TeacherCallback").BaseCallback
log = logging.getLogger(__name__)


class TeacherCallback(BaseCallback):
    """An SB3 callback that lets teachd set the level of every training env.

    Give it to ``model.learn(callback=...)`` with training envs that are ``LevelQueue``s (each a
    ``CurriculumWrapper`` around a ``CurriculumEnv``). It reports every finished episode's
    ``CurriculumOutcome`` to ``poster`` (an ``OutcomePoster``: batched, off the training loop) with the trial
    id ``{run_id}.{segment}.{env}.{episode}`` and the ``assignment_seq`` its env ran it under, and queues the
    newest assignment's level and seq on every env (applied at each env's next reset).
    ``block_end_rollouts``: every that many PPO rollouts, a block end (the teacher decides on what is
    pending); ``stop_on_graduation``: end ``learn`` when the teacher graduates the student.
    ``trajectory``: ``(num_timesteps, level, seq, decision)`` per assignment applied.
    """

    #: What the callback calls on each training env (``VecEnv.env_method``): ``LevelQueue.queue_level``.
    ENV_METHOD = LevelQueue.queue_level.__name__

    def __init__(self, poster: OutcomePoster, *, run_id: str | None = None, segment: int = 0,
                 stop_on_graduation: bool = False, block_end_rollouts: int = 0, verbose: int = 0):
        super().__init__(verbose=verbose)
        self.poster, self.run_id, self.segment = poster, run_id or new_run_id(), segment
        self.stop_on_graduation = stop_on_graduation
        self.block_end_rollouts = block_end_rollouts
        self.rollouts = 0
        self.applied_seq: int | None = None
        self.level: int | None = None
        self.trajectory: list[tuple[int, int, int, str]] = []
        self.outcomes_submitted = 0

    def _on_training_start(self) -> None:
        a = self.poster.latest
        if a is None:
            a = self.poster.start()
        self._apply(a)

    def _apply(self, a: Assignment) -> None:
        if (a.seq, a.level) != (self.applied_seq, self.level):
            self.training_env.env_method(self.ENV_METHOD, a.level, a.seq)
            self.trajectory.append((int(self.num_timesteps), a.level, a.seq, a.decision))
        self.level, self.applied_seq = a.level, a.seq
        self.logger.record("curriculum/level", a.level)
        log.debug("assignment seq %d: level %d (%s)", a.seq, a.level, a.decision)

    def _on_step(self) -> bool:
        failed = getattr(self.poster, "failed", None)
        if failed is not None:
            raise failed
        for i, info in enumerate(self.locals.get("infos", ())):
            out: CurriculumOutcome | None = info.get("curriculum_outcome")
            if out is None:
                continue
            trial = {"trial_id": f"{self.run_id}.{self.segment}.{i}.{out['episode']}", "level": out["level"],
                     "outcome": "success" if out["success"] else "failure"}
            if out.get("assignment_seq") is not None:
                trial["assignment_seq"] = out["assignment_seq"]
            self.poster.submit(trial)
            self.outcomes_submitted += 1
        a = self.poster.latest
        if a is not None and (a.seq, a.level) != (self.applied_seq, self.level):
            self._apply(a)
        return not (self.stop_on_graduation and a is not None and a.graduated)

    def _on_rollout_end(self) -> None:
        self.rollouts += 1
        if self.block_end_rollouts and self.rollouts % self.block_end_rollouts == 0:
            self.poster.mark_block_end(f"{self.run_id}.{self.segment}.rollout{self.rollouts}")

    def _on_training_end(self) -> None:
        if not self.poster.flush():
            log.warning("%d outcomes not posted yet as training ends; the poster keeps them and goes on trying "
                        "(OutcomePoster.close waits for them)", self.poster.queued)
