"""Teachers by name, and the presets that the benchmarks and the daemon share."""

from __future__ import annotations

from typing import Any

from .adaptive import AdaptiveTeacher
from .base import ACTIONS, BatchDecision, Decision, Teacher, TeacherConfig
from .baselines import FinalTeacher, RandomTeacher
from .continuous import THESIS_TREE, AdaptiveContinuousTeacher, IncrementalContinuousTeacher
from .fixed import FixedTeacher
from .incremental import IncrementalTeacher
from .matiisen import (
    MatiisenNaiveTeacher,
    MatiisenOnlineTeacher,
    MatiisenSamplingTeacher,
    MatiisenWindowTeacher,
)
from .pomcp import PomcpTeacher
from .robust import RobustPomcpTeacher

TEACHERS: dict[str, type[Teacher]] = {
    cls.name: cls
    for cls in (IncrementalTeacher, AdaptiveTeacher, MatiisenOnlineTeacher, MatiisenNaiveTeacher,
                MatiisenWindowTeacher, MatiisenSamplingTeacher, RandomTeacher, FinalTeacher,
                IncrementalContinuousTeacher, AdaptiveContinuousTeacher, PomcpTeacher, RobustPomcpTeacher,
                FixedTeacher)
}

#: Benchmark names that are a teacher with a given estimator.
PRESETS: dict[str, dict[str, Any]] = {
    "incremental-beta": {"teacher": "incremental", "estimator": "beta"},
    "incremental-particle": {"teacher": "incremental", "estimator": "particle"},
    "adaptive-cont-thesis": {"teacher": "adaptive-cont", "params": THESIS_TREE},
}


#: Per curriculum kind, the teacher to start with: the one that trained the zoo's and the thesis figures'
#: students in the fewest trials (docs/teachers.md has the numbers and when to choose another).
RECOMMENDED: dict[str, str] = {"discrete": "pomcp-robust", "continuous": "adaptive-cont"}

#: When to choose a teacher, in a sentence (``GET /v1/teachers``; docs/teachers.md).
USE_WHEN: dict[str, str] = {
    "pomcp": "the thesis's planner (with increment_min_success null, exactly its figures' teacher): 0.86x "
             "Adaptive's trials over the student zoo, never worse by 2 standard errors, 1.20x the oracle on "
             "Figure 3.7, at ~65 ms of CPU per decision at N = 10; pomcp-robust trains the zoo in 0.94x its trials "
             "at under a third of its CPU",
    "pomcp-robust": "discrete curricula up to about 10 levels (the one to start with): a fifth of POMCP's "
                    "CPU per decision at N = 10 (21-22 ms p50 on a slow VM where POMCP takes 110), students "
                    "decided on after every trial or after blocks of varying length, that lapse, forget, or have "
                    "one hard level: 0.81x Adaptive's trials over the student zoo (35 points, 6 repeats, two seed "
                    "sets), never capped where Adaptive trains; 1.10x the oracle on Figure 3.7 (five seed sets "
                    "pooled)",
    "adaptive": "discrete curricula when decisions must be cheap (~0.2 ms: many students per core, decisions "
                "every trial) or explainable: the thesis's interpretable tree, 1.36x the oracle on Figure 3.7",
    "incremental": "a baseline: moves up on success, never back; extinction waves undo its progress",
    "fixed": "control subjects whose training must be identical across subjects: a stated schedule of levels "
             "and counted trials (params.schedule), followed exactly, never adapted",
    "adaptive-cont": "continuous curricula (a difficulty and an increment): the fewest interactions on Figure 5.3",
}


def register(cls: type[Teacher]) -> type[Teacher]:
    """Add a teacher class to the registry (used by teachers defined in other modules)."""
    TEACHERS[cls.name] = cls
    return cls


def make_teacher(name: str, params: dict | None = None, estimator: str | None = None,
                 estimator_params: dict | None = None) -> Teacher:
    """A teacher by registry or preset name; a bad name or parameter raises ValueError naming it."""
    preset = PRESETS.get(name)
    if preset is not None:
        name, estimator = preset["teacher"], estimator or preset.get("estimator")
        params = {**preset.get("params", {}), **(params or {})}
    try:
        cls = TEACHERS[name]
    except KeyError:
        known = ", ".join(sorted([*TEACHERS, *PRESETS]))
        raise ValueError(f"unknown teacher {name!r}; known: {known}") from None
    return cls(params, estimator=estimator, estimator_params=estimator_params)


__all__ = [
    "ACTIONS",
    "PRESETS",
    "RECOMMENDED",
    "TEACHERS",
    "USE_WHEN",
    "BatchDecision",
    "Decision",
    "Teacher",
    "TeacherConfig",
    "make_teacher",
    "register",
]
