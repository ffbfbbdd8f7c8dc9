"""Fitting a cohort's prior: from its finished students' stored states to a ``teaching.priors.Prior``.

Pure CPU work on data already read (the use case, ``cohorts``, runs it in the
compute pool and stores the result in a short write of its own). Each
student's data is its planner's belief particles at its *finish*
(``priors.posterior_samples``): its first graduation, or its archive when it
never graduated (``store.models``), never as they stand when the fit runs, so
a prior is a pure function of the cohort's transcripts. The store keeps that
belief when it can (``finished_beliefs``); ``state_at_finish`` replays the
transcript to the finish otherwise. The particles were drawn under the prior
the student's config started from (``teacher.params.prior``; None: the flat
one), so that ``priors.fit_prior`` can divide that prior out.

``summary`` describes a distribution in natural units (eps as is, lr and lapse
as rates): the mean, sd and 5 % / 95 % quantiles per parameter.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..store import FinishedStudent
from ..teaching import priors, rng
from ..teaching.config import stored_config
from ..teaching.engine import BLOCK_END, DecisionRecord, Engine, Override, build_teacher
from .replay import reopened_at, stored_observation

#: Fewer finished students than this and no prior is fit (one student's posterior is not a population).
MIN_STUDENTS = 2
#: Points drawn (with a fixed key: a summary is a function of the prior) to summarise a prior.
SUMMARY_DRAWS = 4000
_SUMMARY_KEY = 0x5EED


class CannotFit(ValueError):
    """A cohort whose prior cannot be fit: the message says why and what would do."""


@dataclass(frozen=True)
class Fit:
    prior: priors.Prior
    #: per student: {"student_id", "trials", "finished", "decision_seq", "mean": {param: x}, "sd": {param: x}}
    fit_on: list[dict[str, Any]]


def belief_of(config: dict[str, Any]) -> Any:
    """The teacher config of a stored student or cohort config when its teacher has a belief a prior covers
    (``prior_params``); None otherwise."""
    teacher = build_teacher(stored_config({"seed": 0, **config}))
    return teacher.config if getattr(teacher.config, "prior_params", None) else None


def fit(students: Sequence[FinishedStudent]) -> Fit:
    """The prior that best explains these students' posteriors (``priors.fit_prior``, its defaults), and what it
    was fit on. ``CannotFit`` with fewer than ``MIN_STUDENTS`` whose teacher has a belief."""
    samples, started, fit_on = [], [], []
    params: tuple[str, ...] = ()
    bounds: dict[str, tuple[float, float]] = {}
    for s in students:
        cfg = belief_of(s.config)
        if cfg is None:
            continue
        params, bounds = tuple(cfg.prior_params), cfg.prior_bounds()
        x = priors.posterior_samples(json.loads(s.state)["teacher"], params)
        samples.append(x)
        started.append(cfg.prior)
        natural = _natural(params, x)
        fit_on.append({"student_id": s.student_id, "trials": s.trials, "finished": s.how,
                       "decision_seq": s.decision_seq,
                       "mean": {p: float(natural[:, j].mean()) for j, p in enumerate(params)},
                       "sd": {p: float(natural[:, j].std()) for j, p in enumerate(params)}})
    if len(samples) < MIN_STUDENTS:
        raise CannotFit(f"{len(samples)} finished student(s) with a planner's belief; a prior is fit on at least "
                        f"{MIN_STUDENTS}: let more of the cohort's students graduate (or archive those the trainer "
                        "stopped), then fit again")
    return Fit(priors.fit_prior(samples, started, bounds, params), fit_on)


def state_at_finish(engine: Engine, trials: Sequence[Any], stored: Sequence[DecisionRecord],
                    student: FinishedStudent) -> dict[str, Any]:
    """The engine state at the student's finish, replayed from its transcript (``Store.transcript`` of its first
    ``student.trials`` trials, every decision): those trials in order (voided ones in place), the overrides in
    force and the block ends up to there (at a graduation: those before the graduate decision only). Exact, as
    every replay: the state the live teacher had there."""
    at, seq = student.trials, student.decision_seq
    before = (lambda d: d.seq < seq) if student.how == "graduated" and seq is not None else (lambda d: True)
    observations = [stored_observation(t, voided=t.voided_at is not None) for t in trials[:at]]
    overrides = [Override(d.trial_count, d.level, d.reason) for d in stored
                 if d.action == "override" and d.superseded_at is None and d.trial_count <= at and before(d)]
    ends = {d.trial_count for d in stored if d.action != "override" and d.reason == BLOCK_END and d.trial_count <= at}
    ends.update(t.seq for t in trials[:at] if t.block_end)
    decisions, _, state = engine.replay(observations, overrides, sorted(ends), reopened_at(stored, at))
    if student.how == "graduated" and seq is not None and (decisions[-1].seq, decisions[-1].action) != (
            seq, "graduate"):
        raise RuntimeError(f"student {student.student_id!r}: its transcript to trial {at} replays to decision "
                           f"{decisions[-1].seq} ({decisions[-1].action}), not its graduation, decision {seq}; check "
                           "it with `teachd replay`")
    return state


def summary(prior: priors.Prior, bounds: priors.Bounds) -> dict[str, dict[str, float]]:
    """Per parameter, in natural units: mean, sd, q05 and q95 of the population the prior describes (its mixture,
    without the ``broad`` share that only guards a new student's belief against outliers)."""
    population = prior.model_copy(update={"broad": 0.0})
    drawn = priors.draw(population, bounds, rng.key(np.array([_SUMMARY_KEY], dtype=np.uint64)), SUMMARY_DRAWS)
    return {p: _describe(drawn[p][0]) for p in prior.params}


def _natural(params: Sequence[str], free: np.ndarray) -> np.ndarray:
    return np.stack([priors.from_free(p, free[:, j]) for j, p in enumerate(params)], axis=1)


def _describe(x: np.ndarray) -> dict[str, float]:
    q05, q95 = np.quantile(x, [0.05, 0.95])
    return {"mean": float(x.mean()), "sd": float(x.std()), "q05": float(q05), "q95": float(q95)}
