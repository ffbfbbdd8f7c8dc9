"""One student's step: (config, stored state, new trials) -> (decisions, new state).

The daemon's only entry into the teaching core. Pure: no web, no database, no
clock. Everything a student is lives in two values the caller keeps:

* ``StudentConfig``: the curriculum, teacher, estimator, block size and counting
  rules, and the seed. Fixed when the student is created.
  ``resolve_config`` makes every default explicit (teacher and estimator
  parameters in full), so a stored config never depends on this version's
  defaults.
* the *engine state*: a JSON document holding the teacher's state, the block of
  counted outcomes not yet decided on (``pending``), the current assignment and
  counters. Created by ``Engine.start`` and replaced, never mutated.

Rules, in the order the engine applies them to each trial:

1. **Delivered level.** A trial run at a level other than the current
   assignment (a rig that had not yet picked up a new level, or a trainer's
   manual choice on the rig) is recorded and never counted: its outcome says
   nothing about the assigned level, which is what the estimator and teacher
   estimate. Verdict ``off_level``. To move the student to the level a rig is
   really running, POST an override. A continuous curriculum's trial may
   report its difficulty instead: ``Engine.trial_level`` maps it to the
   nearest grid level, and the caller stores and passes that level.
2. **Outcome.** ``success`` counts 1 and ``failure`` 0; ``omission`` and
   ``abort`` count 0 only when ``count_omission`` / ``count_abort`` say so,
   otherwise they are recorded and not counted (verdict ``not_counted``).
3. **Blocks.** Counted outcomes collect in ``pending``; each time
   ``decide_every`` of them are there the teacher takes one step over exactly
   that block, and a decision is recorded. Because blocks are cut per trial, the
   decisions do not depend on how the client grouped trials into requests.
   Trials later in the same batch are judged against the new assignment.
4. **Override.** A trainer sets the level: recorded as a decision (``override``)
   and the teacher continues from it. Outcomes pending on the old level are
   dropped, for the same reason as rule 1.
5. **Block end.** A client may mark the end of a block (an RL trainer's
   rollout, a rig's session), with a batch of trials or alone (``end_block``):
   the teacher steps at once over the counted outcomes pending, however few
   (none: nothing happens). The decision is recorded with ``reason``
   ``BLOCK_END``, which is how ``replay`` finds these points again. A batch of
   repeats only applies nothing and so decides nothing, as a retry must.

Determinism: a decision is a pure function of (config, transcript), where the
transcript is the stored trials in order with the overrides and block ends at
their positions.
``replay`` runs a transcript from ``start``; it reproduces every decision and
the final state exactly (``teachd replay`` checks this against the store).

Decision numbers (``seq``) count from 0: decision 0 is the initial assignment
(action ``init``); each teacher step or override adds one.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from .curriculum import Curriculum
from .estimators import ESTIMATORS
from .teachers import PRESETS, TEACHERS, Teacher, make_teacher

ENGINE_FORMAT = 1
#: The ``reason`` of a decision taken at a block end that the client marked (rule 5).
BLOCK_END = "block end"
MAX_DECIDE_EVERY = 1000

Outcome = Literal["success", "failure", "omission", "abort"]
OUTCOMES: tuple[str, ...] = ("success", "failure", "omission", "abort")
#: Every action a decision may carry: the teacher's four, plus the engine's own.
DECISION_ACTIONS: tuple[str, ...] = ("init", "increment", "stay", "decrement", "graduate", "override")
#: Why a stored trial was not counted.
VERDICTS: tuple[str, ...] = ("counted", "off_level", "not_counted")


class ConfigError(ValueError):
    """A student config that cannot be run: the message names the field and what to do."""


class TeacherSpec(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str = Field(..., min_length=1, max_length=64,
                      description="teacher name as `teachd bench` uses it (see GET /v1/teachers)")
    params: dict[str, Any] = Field(default_factory=dict, description="teacher parameters; omitted ones take defaults")


class EstimatorSpec(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str = Field(..., min_length=1, max_length=64, description="estimator name (see GET /v1/teachers)")
    params: dict[str, Any] = Field(default_factory=dict, description="estimator parameters")


class StudentConfig(BaseModel):
    """What a student is taught with. Immutable once the student exists."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    curriculum: Curriculum
    teacher: TeacherSpec
    estimator: EstimatorSpec | None = Field(
        None, description="for teachers that take one; null: the teacher's default (or none)")
    decide_every: int = Field(3, ge=1, le=MAX_DECIDE_EVERY, description="counted trials per decision (a block)")
    count_omission: bool = Field(False, description="count an omission as a failure (else record it only)")
    count_abort: bool = Field(False, description="count an abort as a failure (else record it only)")
    seed: int = Field(..., ge=0, le=2**62, description="the student's seed: all teacher randomness derives from it")


def default_seed(student_id: str) -> int:
    """A seed derived from a student's id, for configs that give none: stable across versions and hosts."""
    return int.from_bytes(hashlib.sha256(student_id.encode()).digest()[:4], "big")


def build_teacher(config: StudentConfig) -> Teacher:
    """The teacher a config describes; ConfigError names a bad name or parameter and where it is."""
    spec, est = config.teacher, config.estimator
    preset = PRESETS.get(spec.name, {})
    cls = TEACHERS.get(preset.get("teacher", spec.name))
    if cls is None:
        known = ", ".join(sorted([*TEACHERS, *PRESETS]))
        raise ConfigError(f"teacher.name: unknown teacher {spec.name!r}; known: {known}")
    if getattr(cls, "simulation_only", False):
        raise ConfigError(f"teacher.name: {spec.name!r} needs the simulated student's hidden state; it runs in "
                          "simulations only, not for a real student")
    if getattr(cls, "curriculum_kind", "discrete") != config.curriculum.kind:
        raise ConfigError(f"teacher.name: teacher {spec.name!r} works on {cls.curriculum_kind} curricula, "
                          f"not {config.curriculum.kind}")
    try:
        params = cls.Config.model_validate({**preset.get("params", {}), **spec.params})
    except ValidationError as exc:
        raise ConfigError(f"teacher.params: {_short(exc)} (see GET /v1/teachers for {spec.name!r})") from None
    est_name = est.name if est else preset.get("estimator")
    if cls.default_estimator is None and est_name is not None:
        raise ConfigError(f"estimator: teacher {spec.name!r} takes no estimator; send null")
    est_name = est_name or cls.default_estimator
    if est_name is not None:
        if est_name not in ESTIMATORS:
            raise ConfigError(f"estimator.name: unknown estimator {est_name!r}; known: {', '.join(sorted(ESTIMATORS))}")
        try:
            ESTIMATORS[est_name].Config.model_validate(est.params if est else {})
        except ValidationError as exc:
            raise ConfigError(f"estimator.params: {_short(exc)} (see GET /v1/teachers for {est_name!r})") from None
    try:
        return make_teacher(spec.name, params.model_dump(), est_name, est.params if est else None)
    except (ValidationError, ValueError) as exc:  # a constraint across parameters
        raise ConfigError(f"teacher: {exc}") from None


def _short(exc: ValidationError) -> str:
    parts = []
    for err in exc.errors():
        loc = ".".join(str(x) for x in err.get("loc", ())) or "(root)"
        parts.append(f"{loc}: {err.get('msg')}")
    return "; ".join(parts)


def resolve_config(config: StudentConfig) -> StudentConfig:
    """The same config with every default made explicit; ConfigError when it cannot run.

    Resolving twice gives the same config, so a client that repeats its request
    body is recognised however much of it it left to defaults.
    """
    teacher = build_teacher(config)
    estimator = None
    if teacher.estimator is not None:
        estimator = EstimatorSpec(name=teacher.estimator.name,
                                  params=teacher.estimator.config.model_dump(mode="json"))
    return config.model_copy(update={
        "teacher": TeacherSpec(name=config.teacher.name, params=teacher.config.model_dump(mode="json")),
        "estimator": estimator,
    })


@dataclass(frozen=True)
class TrialObservation:
    """What the engine needs of a trial: the level it ran at and its outcome."""

    level: int
    outcome: str


@dataclass(frozen=True)
class Verdict:
    """How a trial entered the transcript: the assignment it met and whether it counted."""

    assigned_level: int
    verdict: str  # one of VERDICTS

    @property
    def counted(self) -> bool:
        return self.verdict == "counted"


@dataclass(frozen=True)
class DecisionRecord:
    """One decision, as stored and as served. ``trial_count``: trials in the transcript when it was made."""

    seq: int
    action: str
    level: int
    previous_level: int
    estimate: dict[str, Any]
    graduated: bool
    trial_count: int
    reason: str | None = None
    #: Continuous curricula only: the difficulty of ``level`` and the teacher's current increment.
    difficulty: float | None = None
    increment: float | None = None

    def as_dict(self) -> dict[str, Any]:
        return {"seq": self.seq, "action": self.action, "level": self.level, "previous_level": self.previous_level,
                "estimate": self.estimate, "graduated": self.graduated, "trial_count": self.trial_count,
                "reason": self.reason, "difficulty": self.difficulty, "increment": self.increment}


@dataclass(frozen=True)
class Observed:
    """Result of ``Engine.observe``: one verdict per trial, the decisions made, the new state."""

    verdicts: list[Verdict]
    decisions: list[DecisionRecord]
    state: dict[str, Any]


@dataclass(frozen=True)
class Override:
    """A trainer's override at a position in the transcript (after ``trial_count`` trials)."""

    trial_count: int
    level: int
    reason: str | None = None


class StateError(ValueError):
    """An engine state this version cannot continue from; rebuild it with `teachd replay --rebuild`."""


class Engine:
    """Runs one config. Stateless itself: every call takes a state and returns a new one.

    Safe to share between threads and to cache per config: it holds only the
    config and the teacher built from it.
    """

    def __init__(self, config: StudentConfig):
        self.config = config
        self.teacher = build_teacher(config)
        self._counts = {"success": 1, "failure": 0,
                        "omission": 0 if config.count_omission else None,
                        "abort": 0 if config.count_abort else None}

    @property
    def levels(self) -> int:
        """Number of levels (grid points of a continuous curriculum): assignments are 1..levels."""
        curriculum = self.config.curriculum
        return curriculum.levels if curriculum.kind == "discrete" else curriculum.steps

    def trial_level(self, level: int | None, difficulty: float | None) -> int:
        """The grid level a trial ran at, from what it reports: ``level``, ``difficulty`` or both.

        A continuous curriculum's difficulty maps to the nearest grid index
        ``round((difficulty - low) / resolution)``, which must lie in
        ``1..steps`` (the difficulty within half a grid step of ``(low, high]``);
        both given must name the same index. A discrete curriculum takes levels
        only. ``ValueError`` names the field and what to send instead.
        """
        return self.grid_level(level, difficulty, "report", "the difficulty the rig delivered")

    def grid_level(self, level: int | None, difficulty: float | None, verb: str = "set",
                   what: str = "a difficulty within it") -> int:
        """``trial_level`` for any use (an override: ``verb`` "set"); the messages say what to ``verb``."""
        curriculum = self.config.curriculum
        if level is None and difficulty is None:
            raise ValueError(f"give level or difficulty (the level or the difficulty to {verb})")
        if difficulty is not None:
            if curriculum.kind == "discrete":
                raise ValueError(f"difficulty: this student's curriculum is discrete: {verb} level "
                                 f"(1..{self.levels}), not difficulty")
            steps = curriculum.to_steps(difficulty) if math.isfinite(difficulty) else math.nan
            grid = round(steps) if math.isfinite(steps) else 0  # a huge difficulty: outside, not OverflowError
            if not 1 <= grid <= self.levels:
                raise ValueError(f"difficulty: {difficulty:g} is outside this student's range "
                                 f"({curriculum.low:g}, {curriculum.high:g}] (grid step {curriculum.resolution:g}): "
                                 f"{verb} {what}")
            if level is not None and level != grid:
                raise ValueError(f"level {level} and difficulty {difficulty:g} (grid level {grid}) disagree: send "
                                 "the difficulty alone, or a level and difficulty of the same grid point")
            return grid
        if not 1 <= level <= self.levels:
            raise ValueError(f"level: {level} is outside this student's levels 1..{self.levels}")
        return level

    def start(self) -> tuple[DecisionRecord, dict[str, Any]]:
        """Decision 0 (the first assignment) and the state before any trial."""
        tstate = self.teacher.init(self.config.curriculum, self.config.seed)
        level = Teacher.level(tstate)
        decision = DecisionRecord(seq=0, action="init", level=level, previous_level=level, estimate={},
                                  graduated=False, trial_count=0, **self._difficulty(level))
        return decision, _state(tstate, [], decision)

    def observe(self, state: dict[str, Any], trials: Iterable[TrialObservation], block_end: bool = False
                ) -> Observed:
        """Apply trials in order (rules 1-3 of the module docstring); ``block_end``: then rule 5."""
        self._check(state)
        tstate, pending = state["teacher"], list(state["pending"])
        level, seq, count = state["level"], state["seq"], state["trial_count"]
        last = assignment_of(state)
        verdicts: list[Verdict] = []
        decisions: list[DecisionRecord] = []
        for trial in trials:
            count += 1
            if trial.level != level:
                verdicts.append(Verdict(level, "off_level"))
                continue
            value = self._counts.get(trial.outcome)
            if value is None:
                if trial.outcome not in self._counts:
                    raise ValueError(f"unknown outcome {trial.outcome!r}; one of {', '.join(OUTCOMES)}")
                verdicts.append(Verdict(level, "not_counted"))
                continue
            verdicts.append(Verdict(level, "counted"))
            pending.append(value)
            if len(pending) < self.config.decide_every:
                continue
            last, tstate = self._decide(tstate, pending, level, seq, count)
            decisions.append(last)
            seq, level, pending = last.seq, last.level, []
        new_state = _state(tstate, pending, last, trial_count=count)
        if block_end and verdicts:
            decision, new_state = self.end_block(new_state)
            if decision is not None:
                decisions.append(decision)
        return Observed(verdicts=verdicts, decisions=decisions, state=new_state)

    def end_block(self, state: dict[str, Any]) -> tuple[DecisionRecord | None, dict[str, Any]]:
        """Rule 5: decide now on the counted outcomes pending; (None, state) when there are none."""
        self._check(state)
        if not state["pending"]:
            return None, state
        count = state["trial_count"]
        last, tstate = self._decide(state["teacher"], state["pending"], state["level"], state["seq"], count,
                                    BLOCK_END)
        return last, _state(tstate, [], last, trial_count=count)

    def _decide(self, tstate: dict[str, Any], pending: list[int], level: int, seq: int, count: int,
                reason: str | None = None) -> tuple[DecisionRecord, dict[str, Any]]:
        """One teacher step over ``pending``, as decision ``seq + 1`` after ``count`` trials."""
        decision, tstate = self.teacher.step(tstate, pending)
        return DecisionRecord(seq=seq + 1, action=decision.action, level=decision.level, previous_level=level,
                              estimate=_json_safe(decision.estimate), graduated=decision.graduated,
                              trial_count=count, reason=reason, **self._difficulty(decision.level, decision)), tstate

    def override(self, state: dict[str, Any], level: int, reason: str | None = None
                 ) -> tuple[DecisionRecord, dict[str, Any]]:
        """Rule 4: set the level; the teacher continues from it; pending outcomes are dropped."""
        self._check(state)
        if not 1 <= level <= self.levels:
            raise ValueError(f"level {level} is outside the curriculum's levels 1..{self.levels}")
        tstate = self.teacher.override(state["teacher"], level)
        decision = DecisionRecord(seq=state["seq"] + 1, action="override", level=level,
                                  previous_level=state["level"], estimate={}, graduated=state["graduated"],
                                  trial_count=state["trial_count"], reason=reason,
                                  **self._difficulty(level, None, state["last"].get("increment")))
        return decision, _state(tstate, [], decision, trial_count=state["trial_count"])

    def replay(self, trials: Sequence[TrialObservation], overrides: Sequence[Override] = (),
               block_ends: Sequence[int] = ()) -> tuple[list[DecisionRecord], list[Verdict], dict[str, Any]]:
        """Run a whole transcript from ``start``: every decision (0 first), every verdict, the final state.

        ``block_ends``: the trial counts after which a block end decided (rule 5; the ``trial_count`` of the
        decisions whose reason is ``BLOCK_END``).
        """
        first, state = self.start()
        decisions, verdicts = [first], []
        pending_overrides = sorted(overrides, key=lambda o: o.trial_count)
        ends = sorted(set(block_ends))
        i = j = 0
        position = 0
        while True:
            while i < len(pending_overrides) and pending_overrides[i].trial_count <= position:
                o = pending_overrides[i]
                decision, state = self.override(state, o.level, o.reason)
                decisions.append(decision)
                i += 1
            if position >= len(trials):
                break
            while j < len(ends) and ends[j] <= position:
                j += 1
            # Feed trials up to the next override or block end in one call: same result as one by one.
            stop = len(trials)
            if i < len(pending_overrides):
                stop = min(stop, pending_overrides[i].trial_count)
            if j < len(ends):
                stop = min(stop, ends[j])
            stop = max(stop, position + 1)
            result = self.observe(state, trials[position:stop], block_end=j < len(ends) and ends[j] == stop)
            decisions.extend(result.decisions)
            verdicts.extend(result.verdicts)
            state = result.state
            position = stop
        return decisions, verdicts, state

    def _difficulty(self, level: int, decision: Any = None, increment: float | None = None) -> dict[str, Any]:
        """Difficulty and increment of a continuous curriculum's decision (nothing for discrete ones)."""
        curriculum = self.config.curriculum
        if curriculum.kind == "discrete":
            return {}
        difficulty = getattr(decision, "difficulty", None)
        if difficulty is None:
            difficulty = curriculum.low + level * curriculum.resolution
        inc = getattr(decision, "increment", None)
        if inc is None:
            inc = increment if increment is not None else curriculum.increment
        return {"difficulty": float(difficulty), "increment": float(inc)}

    def _check(self, state: dict[str, Any]) -> None:
        if not isinstance(state, dict) or state.get("format") != ENGINE_FORMAT:
            got = state.get("format") if isinstance(state, dict) else type(state).__name__
            raise StateError(f"engine state format {got!r} is not {ENGINE_FORMAT}; "
                             "rebuild it from the transcript with `teachd replay --rebuild`")


def assignment_of(state: dict[str, Any]) -> DecisionRecord:
    """The decision in force: its level is what the student should be given next."""
    return DecisionRecord(**state["last"])


def _state(tstate: dict[str, Any], pending: list[int], last: DecisionRecord, trial_count: int | None = None
           ) -> dict[str, Any]:
    return {"format": ENGINE_FORMAT, "teacher": tstate, "pending": pending, "level": last.level,
            "seq": last.seq, "graduated": last.graduated,
            "trial_count": last.trial_count if trial_count is None else trial_count, "last": last.as_dict()}


def _json_safe(value: Any) -> Any:
    """Estimates as strict JSON: non-finite numbers become null (JSON has no NaN)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    return value


__all__ = [
    "DECISION_ACTIONS",
    "OUTCOMES",
    "VERDICTS",
    "ConfigError",
    "DecisionRecord",
    "Engine",
    "EstimatorSpec",
    "Observed",
    "Override",
    "StateError",
    "StudentConfig",
    "TeacherSpec",
    "TrialObservation",
    "Verdict",
    "assignment_of",
    "default_seed",
    "resolve_config",
]
