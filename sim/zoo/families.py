"""The student zoo's learners (issue 12 §1): the thesis learner and the departures a lab meets.

Every student here is the thesis sequence learner (thesis 3.1, eq. 3.2; one
``SequenceStudents`` of one, ``sim.sequence``) trained **one episode per
trial**, plus one departure from the model the teachers assume. A student
runs a trial at a level and answers its outcome as a rig reports it
(``success``, ``failure``, ``omission``, ``abort``); it keeps its true hidden
state ``(q_r, eps per level, lr)``, on which proficiency is judged
(``knows``: true log s_N > -0.05, Figure 3.7's criterion; for a lapsing
student that is what it knows, never its raw success rate) and which the
oracle reads (``hidden``).

How the client around the student decides (a student/config property, not a
teacher's): ``decide_every`` and the counting rules go into the teacher's
``StudentConfig``; ``block_end()`` says whether the client marks a block end
after the trial just run (engine rule 5).

Randomness: the learner draws from its seed as ``SequenceStudents`` does
(keyed by the episodes it has trained); a departure draws from
``STREAM_ZOO`` keyed by (seed, trial index). So a student is the same under
every teacher that gives it the same levels, and a rerun is the same student.

A family (``Family``) names a student class with its default parameters and
the range of each parameter it varies; ``FAMILIES`` is the zoo.
"""

from __future__ import annotations

import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from server.teaching import learner_model as lm
from server.teaching import rng
from server.teaching.config import MAX_DECIDE_EVERY
from sim.sequence import SequenceStudents

STREAM_ZOO = 12
BASE_EPS = -1.5  # the zoo's bias where a family does not vary it: between Figure 3.7's easy and hard students


class ZooStudent:
    """The thesis learner at learning rate ``lr`` and bias ``eps`` (one per level, or one for all).

    Subclasses add one departure each by overriding ``trial`` (and, for the
    decision schedule, ``decide_every`` / ``block_end``).
    """

    decide_every: int = lm.EPISODES_PER_INTERACTION
    count_omission: bool = False
    count_abort: bool = False

    def __init__(self, levels: int, seed: int, eps: float = BASE_EPS, lr: float = lm.LEARNING_RATE):
        self.levels, self.seed = int(levels), int(seed)
        self.learner = self._learner(eps, lr)
        self.trials = 0  # trials run, whatever their outcome

    def _learner(self, eps, lr) -> SequenceStudents:
        return SequenceStudents(np.array([float(eps)]), self.levels, [self.seed], lr=float(lr), episodes=1)

    # -- one trial -------------------------------------------------------------
    def trial(self, level: int) -> str:
        """One trial at ``level``: the student learns from it; returns the outcome."""
        self.trials += 1
        return self._learn(level)

    def _learn(self, level: int) -> str:
        ok = self.learner.train(np.array([int(level)]))[0, 0]
        return "success" if ok else "failure"

    def _draw(self, n: int = 1) -> np.ndarray:
        """``n`` uniforms for the departure of the trial being run (call after ``trials`` is advanced)."""
        return rng.uniform(rng.key(self.seed, STREAM_ZOO, self.trials), (n,))

    def block_end(self) -> bool:
        """Whether the client marks a block end after the trial just run."""
        return False

    # -- the true hidden state ---------------------------------------------------
    @property
    def lr(self) -> float:
        return float(self.learner.lr)

    def hidden(self) -> tuple[np.ndarray, np.ndarray, float]:
        """``(q_r (1, L), eps (1, L), lr)``: what the student knows and is, as the oracle takes it."""
        return self.learner.q, self.learner.eps, self.lr

    def log_success(self, level: int) -> float:
        """True log success probability at ``level`` of what the student knows (no lapses, no omissions)."""
        return float(self.learner.log_success(np.array([int(level)]))[0])

    def knows(self, level: int) -> bool:
        """Proficient at ``level`` by Figure 3.7's criterion on the true state: log s > -0.05."""
        return self.log_success(level) > lm.TRAINED_LOG_SUCCESS


class HeterogeneousStudent(ZooStudent):
    """One bias per level, drawn from N(eps, sigma) (as ``SequenceStudents.heterogeneous``), and
    optionally one *hard step*: level ``hard_level``'s bias lowered by ``hard_drop`` (``hard_level``
    None: the middle level, N // 2 + 1)."""

    def __init__(self, levels, seed, eps=BASE_EPS, sigma=0.5, hard_level=None, hard_drop=0.0,
                 lr=lm.LEARNING_RATE):
        self.sigma, self.hard_drop = float(sigma), float(hard_drop)
        self.hard_level = levels // 2 + 1 if hard_level is None else int(hard_level)
        if not 1 <= self.hard_level <= levels:
            raise ValueError(f"hard_level must be a level 1..{levels} (or null: the middle one), not {hard_level}")
        super().__init__(levels, seed, eps, lr)

    def _learner(self, eps, lr):
        learner = SequenceStudents.heterogeneous(np.array([float(eps)]), self.sigma, self.levels, [self.seed],
                                                 lr=float(lr), episodes=1)
        if self.hard_drop:
            learner.eps[:, self.hard_level - 1] -= self.hard_drop
        return learner


class LapsingStudent(ZooStudent):
    """On a share ``lapse_rate`` of trials the student fails whatever it knows, and learns nothing."""

    def __init__(self, levels, seed, lapse_rate=0.1, **kw):
        if not 0.0 <= lapse_rate < 1.0:
            raise ValueError(f"lapse_rate must lie in [0, 1), not {lapse_rate}")
        self.lapse_rate = float(lapse_rate)
        super().__init__(levels, seed, **kw)

    def trial(self, level):
        self.trials += 1
        if self._draw()[0] < self.lapse_rate:
            return "failure"
        return self._learn(level)


class OmittingStudent(ZooStudent):
    """Omits (no response) ``omission_rate`` of trials and aborts ``abort_rate``; neither teaches
    anything. ``counted``: the client counts both as failures (``count_omission``, ``count_abort``);
    otherwise the teacher records them and waits for responses."""

    def __init__(self, levels, seed, omission_rate=0.1, abort_rate=0.05, counted=False, **kw):
        if omission_rate < 0 or abort_rate < 0 or omission_rate + abort_rate >= 1:
            raise ValueError("omission_rate and abort_rate must be >= 0 with a sum below 1")
        self.omission_rate, self.abort_rate = float(omission_rate), float(abort_rate)
        self.count_omission = self.count_abort = bool(counted)
        super().__init__(levels, seed, **kw)

    def trial(self, level):
        self.trials += 1
        u = self._draw()[0]
        if u < self.omission_rate:
            return "omission"
        if u < self.omission_rate + self.abort_rate:
            return "abort"
        return self._learn(level)


class ForgettingStudent(ZooStudent):
    """Sessions of ``session_trials`` trials; between sessions every learned value shrinks by
    ``forgetting`` (q_r *= 1 - forgetting). ``break_after`` > 0: one long break after that many trials,
    across which the values shrink by ``break_forgetting`` instead."""

    def __init__(self, levels, seed, session_trials=50, forgetting=0.1, break_after=0, break_forgetting=0.5,
                 **kw):
        if session_trials < 1 or not 0 <= forgetting <= 1 or not 0 <= break_forgetting <= 1 or break_after < 0:
            raise ValueError("session_trials >= 1, break_after >= 0, forgetting and break_forgetting in [0, 1]")
        self.session_trials, self.forgetting = int(session_trials), float(forgetting)
        self.break_after, self.break_forgetting = int(break_after), float(break_forgetting)
        super().__init__(levels, seed, **kw)

    def trial(self, level):
        outcome = super().trial(level)
        if self.break_after and self.trials == self.break_after:
            self.learner.q *= 1.0 - self.break_forgetting
        elif self.trials % self.session_trials == 0:
            self.learner.q *= 1.0 - self.forgetting
        return outcome


class ScheduledStudent(ZooStudent):
    """The thesis learner under another decision schedule: a decision after every ``decide_every``
    counted trials, or (``block_mean`` > 0) only at block ends the client marks, after blocks of
    1..2*block_mean-1 trials (uniform; an RL trainer's rollouts, a rig's sessions)."""

    def __init__(self, levels, seed, decide_every=1, block_mean=0, **kw):
        if not 1 <= decide_every <= MAX_DECIDE_EVERY or block_mean < 0:
            raise ValueError(f"decide_every in 1..{MAX_DECIDE_EVERY}, block_mean >= 0")
        self.block_mean = int(block_mean)
        self.decide_every = MAX_DECIDE_EVERY if self.block_mean else int(decide_every)
        self._block_left = 0
        super().__init__(levels, seed, **kw)

    def block_end(self):
        if not self.block_mean:
            return False
        if self._block_left <= 0:  # a new block starts with the trial just run: draw its length
            self._block_left = 1 + int(self._draw()[0] * (2 * self.block_mean - 1))
        self._block_left -= 1
        return self._block_left == 0


class NonStationaryStudent(ZooStudent):
    """A learning rate that changes during training: ``lr`` for the first ``change_after`` trials,
    ``lr_after`` from then on (a subject that tires or loses motivation; one that catches on)."""

    def __init__(self, levels, seed, lr=lm.LEARNING_RATE, lr_after=0.03, change_after=100, **kw):
        if not 0 < lr_after <= 1 or change_after < 0:
            raise ValueError("lr_after in (0, 1], change_after >= 0")
        self.lr_after, self.change_after = float(lr_after), int(change_after)
        super().__init__(levels, seed, lr=lr, **kw)

    def trial(self, level):
        if self.trials == self.change_after:
            self.learner.lr = self.lr_after
        return super().trial(level)


@dataclass(frozen=True)
class Family:
    """A named kind of student: its class, default parameters, and the range of each varied one."""

    name: str
    student: Callable[..., ZooStudent]
    summary: str
    defaults: dict[str, Any] = field(default_factory=dict)
    ranges: dict[str, tuple[Any, Any]] = field(default_factory=dict)
    #: The oracle's model (the thesis learner on its true state) is this student's dynamics: the oracle is a
    #: lower bound here. Elsewhere it still knows the true state but not the departure.
    oracle_exact: bool = True

    def params(self, **overrides) -> dict[str, Any]:
        unknown = set(overrides) - set(self.defaults)
        if unknown:
            raise ValueError(f"family {self.name!r} has no parameter {', '.join(sorted(unknown))}; "
                             f"it has {', '.join(self.defaults)}")
        return {**self.defaults, **overrides}

    def points(self, which: str = "ends") -> list[dict[str, Any]]:
        """Parameter sets to run: ``default``; ``ends``: the default, then each varied parameter at the
        low and high end of its range (the others at default), duplicates dropped."""
        out = [self.params()]
        if which == "ends":
            for name, ends in self.ranges.items():
                for value in ends:
                    p = self.params(**{name: value})
                    if p not in out:
                        out.append(p)
        elif which != "default":
            raise ValueError(f"points: 'default' or 'ends', not {which!r}")
        return out

    def make(self, levels: int, seed: int, params: dict[str, Any] | None = None) -> ZooStudent:
        return self.student(levels, seed, **self.params(**(params or {})))

    def seed(self, repeat: int, base_seed: int = 0) -> int:
        """The seed of repeat ``repeat``: stable under additions to the zoo (a hash of the name)."""
        return base_seed + 1000 * (zlib.crc32(self.name.encode()) % 1_000_000) + repeat


#: The learner every family starts from; every family has these parameters, so ``--set eps=-3`` moves the zoo.
THESIS = {"eps": BASE_EPS, "lr": lm.LEARNING_RATE}

FAMILIES: dict[str, Family] = {f.name: f for f in (
    Family("rate", ZooStudent, "the thesis learner at another learning rate",
           {**THESIS, "lr": 0.05}, {"lr": (0.02, 0.5)}),
    Family("bias", ZooStudent, "the thesis learner at another bias",
           {**THESIS, "eps": -3.0}, {"eps": (-4.0, 2.0)}),
    Family("hetero", HeterogeneousStudent, "one bias per level from N(eps, sigma)",
           {**THESIS, "sigma": 0.75}, {"sigma": (0.25, 1.5)}),
    Family("hard-step", HeterogeneousStudent, "one level much harder than the rest",
           {**THESIS, "sigma": 0.0, "hard_level": None, "hard_drop": 2.0}, {"hard_drop": (1.0, 3.0)}),
    Family("lapses", LapsingStudent, "a share of trials fails whatever the student knows",
           {**THESIS, "lapse_rate": 0.1}, {"lapse_rate": (0.05, 0.25)}, oracle_exact=False),
    Family("omissions", OmittingStudent, "omitted and aborted trials, not counted or counted as failures",
           {**THESIS, "omission_rate": 0.1, "abort_rate": 0.05, "counted": False},
           {"omission_rate": (0.02, 0.3), "counted": (False, True)}),
    Family("forgetting", ForgettingStudent, "decay of what was learned between sessions of K trials",
           {**THESIS, "session_trials": 50, "forgetting": 0.1},
           {"forgetting": (0.02, 0.3), "session_trials": (20, 200)}, oracle_exact=False),
    Family("long-break", ForgettingStudent, "one long break mid-training",
           {**THESIS, "session_trials": 50, "forgetting": 0.0, "break_after": 100, "break_forgetting": 0.5},
           {"break_forgetting": (0.2, 0.9)}, oracle_exact=False),
    Family("decide-every", ScheduledStudent, "a decision after blocks of another size (1: every trial)",
           {**THESIS, "decide_every": 1}, {"decide_every": (1, 10)}),
    Family("block-end", ScheduledStudent, "decisions only at block ends the client marks",
           {**THESIS, "block_mean": 5}, {"block_mean": (2, 20)}),
    Family("nonstationary", NonStationaryStudent, "a learning rate that changes during training",
           {**THESIS, "lr_after": 0.03, "change_after": 100}, {"lr_after": (0.02, 0.5)}, oracle_exact=False),
)}

#: The thesis learner itself, at the zoo's bias: the student behind the asynchronous clients (``sim.zoo.clients``)
#: unless another family is named. Not in ``FAMILIES``, so the default zoo is what it was.
THESIS_FAMILY = Family("thesis", ZooStudent, "the thesis learner at the zoo's bias", dict(THESIS))


def family(name: str) -> Family:
    """The family called ``name``: one of ``FAMILIES``, or ``thesis``."""
    if name == THESIS_FAMILY.name:
        return THESIS_FAMILY
    try:
        return FAMILIES[name]
    except KeyError:
        raise ValueError(f"unknown family {name!r}; known: {', '.join([*FAMILIES, THESIS_FAMILY.name])}") from None
