"""Asynchronous clients (issue 28): how a client's trials reach the engine, crossed with the zoo's students.

A zoo run's client is in lockstep by default (``run.teach``): it posts each
trial as it ends and runs the next at the level the answer gave. A lab's or a
trainer's client is often not: it picks up an answer late, posts trials in
batches, runs sessions offline, or waits on a slow planner. A ``Client`` here
is one such pattern, driving one student's ``Engine`` in process exactly as
the daemon's ``observe`` would be driven by that client: the same calls, with
the same trials in them, and every trial tagged with the ``assignment_seq`` of
the assignment the client really ran it under (rule 7 of
``server.teaching.engine``). With ``tagged`` false the same client sends its
trials untagged, which is how such a client is judged without rule 7 (rule 1:
a trial run at a level other than the one in force is ``off_level``).

The patterns (``CLIENTS``; a point is one setting of a pattern's parameter):

* ``lockstep``: one trial per post, the answer applied at once; ``decide_every``
  (null: the student's) sets the block size. The baseline of every pattern.
* ``latency`` ``k``: one trial per post; the answer to a post is applied ``k``
  trials later (the trial right after the answer is still the old one's when
  ``k`` is 1). Every answer is applied in turn, so a decision reopened by the
  trials run meanwhile is run at each of its versions.
* ``batched`` ``B``: ``B`` trials at the level the client had when the batch
  began, posted in one call; the answer is applied before the next batch. Its
  fair baseline is lockstep at ``decide_every`` ``B``, the best that
  granularity allows.
* ``offline`` ``session_trials`` S, ``chunk``: sessions of S trials; the first
  is in lockstep, the next runs offline at the last level given and is posted
  at its end in calls of ``chunk`` trials, and so on in turn. Rule 7 makes the
  chunk size change no decision: the offline session is one block however it
  is cut (``tests/sim/test_zoo_async.py``).
* ``pending`` ``D``: one trial per post; a post that makes a decision is
  answered with the old assignment (the decision takes D trials of the client's
  time to arrive: a slow planner at a fixed trial rate), the next D trials are
  stored and judged together in one call once it arrives, as the daemon's
  settler does, and the client applies the assignment that call answers.

A client ends the run where ``run.teach`` does: at the first trial that finds
the student proficient (that trial counts and is not posted), or after ``cap``
trials. ``Driven`` keeps every trial posted, every verdict, the decisions in
force and the trial counts of those superseded (``settles``), which is what
``Engine.replay`` takes to rebuild the run exactly.
"""

from __future__ import annotations

import itertools
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from server.teaching.engine import Engine
from server.teaching.records import TrialObservation, Verdict

from .run import Taught, _observed, engine_for, step


@dataclass
class Driven(Taught):
    """``Taught``, with what a replay and the evidence share need: every verdict in order, and the trial counts at
    which a decision was made that later trials reopened."""

    verdicts: list[Verdict] = field(default_factory=list)
    settles: list[int] = field(default_factory=list)
    #: Trials posted whose outcome the config counts (success, failure; omission, abort where counted), and of
    #: those the ones whose verdict is not ``off_level``: kept as evidence (counted in a block, or ``late``).
    counted: int = 0
    kept: int = 0


class _Client:
    """One simulated client around one student: runs trials under the assignment it applied, posts, applies."""

    def __init__(self, engine: Engine, student, cap: int, tagged: bool, oracle: bool = False):
        self.engine, self.student, self.cap, self.tagged, self.oracle = engine, student, cap, tagged, oracle
        self.levels = engine.config.curriculum.size
        first, self.state = engine.start()
        self.decisions = [first]
        self.observations: list[TrialObservation] = []
        self.verdicts: list[Verdict] = []
        self.settles: list[int] = []
        self.applied = (first.seq, first.level)
        self.ran = 0
        self.proficient = False
        self.graduated: dict[str, Any] | None = None

    @property
    def over(self) -> bool:
        return self.proficient or self.ran >= self.cap

    @property
    def answer(self) -> tuple[int, int]:
        """The assignment the last answer carried: (seq, level) of the decision in force."""
        return self.state["seq"], self.state["level"]

    def apply(self, assignment: tuple[int, int]) -> None:
        self.applied = assignment

    def run(self) -> TrialObservation | None:
        """One trial under the applied assignment; None when it found the student proficient (the run ends)."""
        seq, level = self.applied
        self.ran += 1
        trial = step(self.student, level, self.levels)
        if trial is None:
            self.proficient = True
            return None
        return TrialObservation(trial.level, trial.outcome, trial.block_end,
                                assignment_seq=seq if self.tagged else None)

    def runs(self, n: int) -> list[TrialObservation]:
        """Up to ``n`` trials under the applied assignment, fewer when the run ends first."""
        out: list[TrialObservation] = []
        while len(out) < n and not self.over:
            trial = self.run()
            if trial is not None:
                out.append(trial)
        return out

    def post(self, trials: list[TrialObservation]) -> bool:
        """One ``observe`` call over ``trials``; whether it made a decision."""
        if not trials:
            return False
        if self.oracle:
            self.state = {**self.state, "teacher": _observed(self.engine, self.state["teacher"], self.student)}
        observed = self.engine.observe(self.state, trials)
        self.observations += trials
        if observed.reopened is not None:  # rule 7: the earlier version is superseded where it was made
            self.settles += [d.trial_count for d in self.decisions if d.seq >= observed.reopened]
            self.decisions = [d for d in self.decisions if d.seq < observed.reopened]
        self.decisions += observed.decisions
        self.verdicts += observed.verdicts
        self.state = observed.state
        if self.graduated is None and any(d.action == "graduate" for d in observed.decisions):
            self.graduated = self.state
        return bool(observed.decisions)

    def result(self) -> Driven:
        counts = self.engine._counts
        counted = [v for t, v in zip(self.observations, self.verdicts, strict=True)
                   if counts.get(t.outcome) is not None and v.verdict != "voided"]
        trials = self.ran if self.proficient else self.cap
        return Driven(trials, not self.proficient, self.state, self.observations, self.decisions, self.graduated,
                      self.verdicts, self.settles, len(counted), sum(v.verdict != "off_level" for v in counted))


def _at_least(**bounds: tuple[Any, int]) -> None:
    for name, (value, low) in bounds.items():
        if not isinstance(value, int) or isinstance(value, bool) or value < low:
            raise ValueError(f"{name} must be a whole number >= {low}, not {value!r}")


# -- the patterns -------------------------------------------------------------------------------------------
def _lockstep(c: _Client, decide_every: int | None = None) -> None:
    while not c.over:
        c.post(c.runs(1))
        c.apply(c.answer)


def _latency(c: _Client, k: int) -> None:
    _at_least(k=(k, 0))
    answers: deque[tuple[int, int]] = deque()
    while not c.over:
        c.post(c.runs(1))
        answers.append(c.answer)
        if len(answers) > k:  # the answer of k posts ago arrives
            c.apply(answers.popleft())


def _batched(c: _Client, batch: int) -> None:
    _at_least(batch=(batch, 1))
    while not c.over:
        c.post(c.runs(batch))
        c.apply(c.answer)


def _offline(c: _Client, session_trials: int, chunk: int) -> None:
    _at_least(session_trials=(session_trials, 1), chunk=(chunk, 1))
    for session in itertools.count():
        if c.over:
            return
        if session % 2 == 0:  # in lockstep
            for _ in range(session_trials):
                if c.over:
                    break
                c.post(c.runs(1))
                c.apply(c.answer)
        else:  # offline at the last level given, posted at the session's end
            trials = c.runs(session_trials)
            for i in range(0, len(trials), chunk):
                c.post(trials[i:i + chunk])
            c.apply(c.answer)


def _pending(c: _Client, delay: int) -> None:
    _at_least(delay=(delay, 0))
    while not c.over:
        if c.post(c.runs(1)):  # answered with the old assignment; the next trials wait for the decision
            c.post(c.runs(delay))
        c.apply(c.answer)


@dataclass(frozen=True)
class Client:
    """A pattern of posting: its driver, its parameters' defaults and the points run by default."""

    name: str
    summary: str
    drive: Callable[..., None]
    defaults: dict[str, Any]
    points: tuple[dict[str, Any], ...]
    _cadence: Callable[[dict[str, Any], int], int] | None = None

    def params(self, **overrides) -> dict[str, Any]:
        unknown = set(overrides) - set(self.defaults) - {"tagged"}
        if unknown:
            raise ValueError(f"client {self.name!r} has no parameter {', '.join(sorted(unknown))}; it has "
                             f"{', '.join(self.defaults)}")
        return {**self.defaults, "tagged": True, **overrides}

    def cadence(self, params: dict[str, Any], decide_every: int) -> int | None:
        """The ``decide_every`` of the lockstep client that decides as often as this one can, for a student whose
        own is ``decide_every``: B for batches of B; a decision's block of ``decide_every`` and the k (or D) trials
        the client runs before it applies the decision, for ``latency`` (``pending``); none for ``offline``."""
        return self._cadence(params, decide_every) if self._cadence else None


LOCKSTEP = Client("lockstep", "one trial per post, the answer applied at once", _lockstep,
                  {"decide_every": None}, ({"decide_every": None},))
CLIENTS: dict[str, Client] = {c.name: c for c in (
    LOCKSTEP,
    Client("latency", "one trial per post, each answer applied k trials after it", _latency,
           {"k": 4}, ({"k": 1}, {"k": 4}, {"k": 8}), lambda p, de: de + p["k"]),
    Client("batched", "B trials at one level, posted in one call", _batched,
           {"batch": 32}, ({"batch": 8}, {"batch": 32}, {"batch": 128}), lambda p, de: p["batch"]),
    Client("offline", "every other session of S trials offline, posted at its end in calls of chunk trials",
           _offline, {"session_trials": 100, "chunk": 100},
           ({"session_trials": 100, "chunk": 100}, {"session_trials": 100, "chunk": 10})),
    Client("pending", "one trial per post; a decision arrives D trials after the post that made it", _pending,
           {"delay": 4}, ({"delay": 1}, {"delay": 4}, {"delay": 8}), lambda p, de: de + p["delay"]),
)}


def client(name: str) -> Client:
    try:
        return CLIENTS[name]
    except KeyError:
        raise ValueError(f"unknown client {name!r}; known: {', '.join(CLIENTS)}") from None


def drive(engine: Engine, student, cap: int, name: str, params: dict[str, Any], oracle: bool = False) -> Driven:
    """Teach ``student`` through ``engine`` behind the client ``name`` at ``params`` (``tagged``: the trials carry
    their assignment's seq) until it is proficient or ``cap`` trials ran."""
    pattern = client(name)
    params = pattern.params(**params)
    c = _Client(engine, student, cap, bool(params.pop("tagged")), oracle)
    pattern.drive(c, **params)
    return c.result()


def client_engine(teacher: str, levels: int, student, seed: int, name: str, params: dict[str, Any],
                  teacher_params: dict | None = None) -> Engine:
    """The engine a client's student is taught by: the student's config, lockstep's ``decide_every`` when set."""
    de = params.get("decide_every") if name == "lockstep" else None
    return engine_for(teacher, levels, student, seed, teacher_params, decide_every=de)


def parse_clients(specs: list[str]) -> list[tuple[str, list[dict[str, Any]]]]:
    """``latency`` (its default points) or ``latency:k=2/3`` (k at 2 and 3), ``offline:chunk=1/10:session_trials=50``
    (every combination): per client, the points to run."""
    out = []
    for spec in specs:
        name, *settings = spec.split(":")
        pattern = client(name.strip())
        if not settings:
            out.append((pattern.name, [dict(p) for p in pattern.points]))
            continue
        axes = []
        for s in settings:
            key, sep, values = s.partition("=")
            if not sep or not values:
                raise ValueError(f"{spec!r}: a client's setting is NAME=V1/V2/..., not {s!r}")
            axes.append([(key.strip(), _value(v)) for v in values.split("/")])
        points = [dict(combo) for combo in itertools.product(*axes)]
        for p in points:
            pattern.params(**p)  # refuse an unknown parameter here
        out.append((pattern.name, points))
    return out


def _value(text: str) -> Any:
    text = text.strip()
    if text in ("null", "none"):
        return None
    try:
        return int(text)
    except ValueError:
        return float(text)

