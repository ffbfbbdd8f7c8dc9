"""Daemon student specs for the tracking curricula: the reference's deep-RL teacher settings (spec 5.3).

The reference's deep-RL teachers keep an EMA with discount 0.975 over
``trans_avg``, the per-episode-index mean of the 8 training envs' outcomes, so
one EMA update covers 8 episodes. The daemon's EMA updates once per outcome;
``0.975 ** (1 / n_envs)`` per outcome gives the same memory (about 40 x n_envs
episodes). Its thresholds, as parameters of the daemon's existing teachers:

* ``incremental``: advance when the estimate exceeds ``tau=0.7`` (the
  reference's ``decision_point``).
* ``adaptive``: the reference's deep-RL tree increments when ``s > 0.70`` and
  ``s`` did not fall, stays when ``s > 0.70`` and it fell, decrements when
  ``s < 0.65`` and it fell, stays otherwise (split 0.675 +- 0.025). As the
  daemon's Adaptive tree: ``splits=[0.675, 0]``, leaves (decrement, stay, stay,
  increment) and the dead band ``band=[0.65, 0.70]``. Exact but for ties: the
  reference counts ``ds == 0`` as not falling, the daemon's tree as falling
  (``tests/teaching/test_teacher_rules.py`` checks every other case).
* every teacher: ``graduate_tau`` = the curriculum's ``tau`` (0.95 trail, 0.9
  plume), judged by the daemon on the training episodes (the reference judges
  20 deterministic evaluation episodes instead; the harness reports both).

Other teachers (random, final, matiisen-*, the continuous ``*-cont`` on a
``ContinuousGrid``, ...) run with their defaults plus ``graduate_tau``.
``params`` and ``estimator`` override any of this.

``count_late`` (the engine's rule 5) is on for every teacher that takes late
outcomes (GET /v1/teachers: ``takes_late``): with n envs, the n episodes under
way when the teacher moves end on the level it left, and more begin there
until the trainer has the new assignment. Off, those are all ``off_level``
(37.5% of the episodes in a 4-env run); on, they count as evidence about the
level they ran at.
"""

from __future__ import annotations

from typing import Any

EMA_DISCOUNT = 0.975
DECIDE_EVERY = 64

TEACHER_PARAMS: dict[str, dict[str, Any]] = {
    "adaptive": {"splits": [0.675, 0.0], "leaves": ["decrement", "stay", "stay", "increment"],
                 "band": [0.65, 0.70]},
    "incremental": {"tau": 0.7},
}
#: Teachers whose default estimator is the EMA, which the preset tunes.
EMA_TEACHERS = ("adaptive", "incremental")


def ema_discount(n_envs: int) -> float:
    return EMA_DISCOUNT ** (1.0 / max(1, n_envs))


def takes_late(teacher: str) -> bool:
    """Whether a student taught by ``teacher`` (or a preset of one) may set ``count_late`` (the daemon's
    ``takes_late``: a preset's estimator is one its teacher takes by default, so the teacher's answer is the
    preset's)."""
    from server.teaching.teachers import PRESETS, TEACHERS

    cls = TEACHERS.get(PRESETS.get(teacher, {}).get("teacher", teacher))
    return cls is not None and cls.takes_late()


def student_spec(teacher: str, curriculum, *, n_envs: int = 8, decide_every: int = DECIDE_EVERY,
                 seed: int = 0, params: dict[str, Any] | None = None, estimator: dict[str, Any] | None = None,
                 metadata: dict[str, Any] | None = None, count_late: bool | None = None) -> dict[str, Any]:
    """The ``PUT /v1/students/{id}`` body for a tracker taught by ``teacher`` on ``curriculum``;
    ``count_late`` None: on when the teacher takes late outcomes."""
    p = {**TEACHER_PARAMS.get(teacher, {}), "graduate_tau": curriculum.tau, **(params or {})}
    if estimator is None and teacher in EMA_TEACHERS:
        estimator = {"name": "ema", "params": {"discount": ema_discount(n_envs)}}
    late = takes_late(teacher) if count_late is None else count_late
    return {"curriculum": curriculum.daemon_curriculum(),
            "teacher": {"name": teacher, "params": p}, "estimator": estimator,
            "decide_every": int(decide_every), "seed": int(seed), **({"count_late": True} if late else {}),
            "metadata": {"curriculum": curriculum.name, "n_envs": n_envs, **(metadata or {})}}
