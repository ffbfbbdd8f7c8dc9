"""One student's step: (config, stored state, new trials) -> (decisions, new state).

The daemon's only entry into the teaching core. Pure: no web, no database, no
clock. Everything a student is lives in two values the caller keeps:

* ``StudentConfig`` (``config``): the curriculum, teacher, estimator, block size
  and counting rules, and the seed, resolved in full once.
* the *engine state*: a JSON document holding the teacher's state, the block of
  counted outcomes not yet decided on (``pending``), the current assignment and
  counters. Created by ``Engine.start`` and replaced, never mutated.

The records it takes and returns (trials, verdicts, decisions, overrides) are in
``records``; the grid arithmetic of levels and difficulties is in ``curriculum``;
the walk over a run of trials, with rule 7, is ``judging.Walk``.

Rules, in the order the engine applies them to each trial:

1. **Delivered level.** A trial run at a level other than the current
   assignment (a rig that had not yet picked up a new level, or a trainer's
   manual choice on the rig) is recorded and never counted: its outcome says
   nothing about the assigned level, which is what the estimator and teacher
   estimate. Verdict ``off_level``. To move the student to the level a rig is
   really running, POST an override. A continuous curriculum's trial may
   report its difficulty instead: ``Engine.trial_level`` (the curriculum's
   ``grid_level``) maps it to the nearest grid level, and the caller stores and
   passes that level.
2. **Outcome.** ``success`` counts 1 and ``failure`` 0; ``omission`` and
   ``abort`` count 0 only when ``count_omission`` / ``count_abort`` say so,
   otherwise they are recorded and not counted (verdict ``not_counted``). A
   trial a correction voided (``TrialObservation.voided``) keeps its place in
   the transcript and counts nothing (verdict ``voided``).
3. **Blocks.** Counted outcomes collect in ``pending``; each time
   ``decide_every`` of them are there the teacher takes one step over exactly
   that block, and a decision is recorded. Because blocks are cut per trial, the
   decisions do not depend on how the client grouped trials into requests.
   Trials later in the same batch are judged against the new assignment.
4. **Override.** A trainer sets the level: recorded as a decision (``override``)
   and the teacher continues from it. Outcomes pending on the old level are
   dropped, for the same reason as rule 1.
5. **Late outcomes** (``count_late``, off unless the config asks). A trial
   run at the level assigned one decision earlier (``previous_level`` of the
   decision in force, when that decision was a teacher's move: an increment or
   a decrement) is a rig or an RL env that had not yet switched: a vectorised
   trainer's episode that began before the teacher moved, a rig one trial
   behind. Its outcome is evidence about the level it ran at, so it is kept,
   verdict ``late``: it joins no block and makes no decision, and the teacher
   takes it in at its next step, before that step's block, as what it is (an
   outcome at the earlier level: the estimator's update at that level, the
   planner's belief update at that level). At most ``decide_every`` late
   outcomes per decision; past that, and for any older level, the trial is
   ``off_level`` (a rig that never switched). An override, which sets a level
   by hand, drops the late outcomes waiting, as it drops the pending ones.
6. **Block end.** A client may mark the end of a block (an RL trainer's
   rollout, a rig's session): on a trial (``TrialObservation.block_end``: right
   after that trial, and later trials of the batch are judged against the new
   assignment), with a batch of trials (``observe(..., block_end=True)``: after
   its last trial) or alone (``end_block``). The teacher steps at once over the
   counted outcomes pending, however few (none: nothing happens). The decision
   is recorded with ``reason`` ``BLOCK_END``, which is how ``replay`` finds these
   points again. A batch of repeats only applies nothing and so decides
   nothing, as a retry must.

7. **A trial's own assignment.** A trial may say which assignment it ran
   under (``TrialObservation.assignment_seq``: the ``seq`` the client was
   answered). It is judged against that assignment, not the one in force on
   arrival; run under an earlier one, its outcome is evidence about the level
   it ran at for the teacher's next step; and a decision no trial has run
   under yet is provisional: trials run under the assignment before it reopen
   it, and the teacher decides again over the grown block (``judging``). A
   trial without the field is judged by rules 1 and 5, as it always was.

Determinism: a decision is a pure function of (config, transcript), where the
transcript is the stored trials in order with the overrides and block ends at
their positions (a block end given by position or flagged on the trial at that
position is the same block end).
``replay`` runs a transcript from ``start``; it reproduces every decision and
the final state exactly (``teachd replay`` checks this against the store).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

from .config import (
    MAX_DECIDE_EVERY,
    ConfigError,
    Delivery,
    EstimatorSpec,
    StudentConfig,
    TeacherSpec,
    build_teacher,
    default_seed,
    resolve_config,
)
from .curriculum import Purpose
from .judging import Walk
from .records import (
    BLOCK_END,
    DECISION_ACTIONS,
    OUTCOMES,
    VERDICTS,
    DecisionRecord,
    Observed,
    Outcome,
    Override,
    TrialObservation,
    Verdict,
)
from .teachers import Teacher

ENGINE_FORMAT = 1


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
        #: What a rig is told with each assignment (the level's task parameters, when it applies).
        self.delivery = Delivery.of_config(config.model_dump(mode="json"))
        self._counts = {"success": 1, "failure": 0,
                        "omission": 0 if config.count_omission else None,
                        "abort": 0 if config.count_abort else None}

    def trial_level(self, level: int | None, difficulty: float | None) -> int:
        """The grid level a trial ran at, from what it reports: ``level``, ``difficulty`` or both.

        The curriculum's ``grid_level`` (see ``curriculum``); ``ValueError``
        names the field and what to report instead.
        """
        return self.config.curriculum.grid_level(level, difficulty, Purpose.REPORT)

    def grid_level(self, level: int | None, difficulty: float | None) -> int:
        """``trial_level`` for an override: the messages say what to set instead."""
        return self.config.curriculum.grid_level(level, difficulty, Purpose.SET)

    def start(self) -> tuple[DecisionRecord, dict[str, Any]]:
        """Decision 0 (the first assignment) and the state before any trial."""
        tstate = self.teacher.init(self.config.curriculum, self.config.seed)
        level = Teacher.level(tstate)
        decision = DecisionRecord(seq=0, action="init", level=level, previous_level=level, estimate={},
                                  graduated=False, trial_count=0, **self._difficulty(level))
        return decision, _state(tstate, [], decision, late=[] if self.config.count_late else None)

    def observe(self, state: dict[str, Any], trials: Iterable[TrialObservation], block_end: bool = False
                ) -> Observed:
        """Apply trials in order (rules 1-3, 5 and 7 of the module docstring, and rule 6 after each trial flagged
        ``block_end``); ``block_end``: rule 6 after the last trial, when at least one was applied."""
        self._check(state)
        walk = self._walk(state)
        for trial in trials:
            walk.trial(trial)
        walk.finish()
        if block_end and walk.verdicts and walk.pending:
            walk.step(BLOCK_END)
        return Observed(verdicts=walk.verdicts, decisions=walk.decisions, state=self._state_of(walk),
                        reopened=walk.reopened)

    def _walk(self, state: dict[str, Any]) -> Walk:
        return Walk(state, self._counts, self.config.decide_every, self.config.count_late,
                    self.teacher.takes_late(), self._decide, self._fold)

    def end_block(self, state: dict[str, Any]) -> tuple[DecisionRecord | None, dict[str, Any]]:
        """Rule 6: decide now on the counted outcomes pending; (None, state) when there are none."""
        self._check(state)
        if not state["pending"]:
            return None, state
        walk = self._walk(state)
        walk.step(BLOCK_END)
        return walk.decisions[0], self._state_of(walk)

    def _decide(self, tstate: dict[str, Any], pending: list[int], level: int, seq: int, count: int,
                reason: str | None, late: list[tuple[int, list[int]]]) -> tuple[DecisionRecord, dict[str, Any]]:
        """One teacher step over ``pending``, as decision ``seq + 1`` after ``count`` trials; the late
        outcomes (rules 5 and 7: runs of (level, outcomes)) go in first."""
        decision, tstate = self.teacher.step(tstate, pending, late=late or None)
        return DecisionRecord(seq=seq + 1, action=decision.action, level=decision.level, previous_level=level,
                              estimate=_json_safe(decision.estimate), graduated=decision.graduated,
                              trial_count=count, reason=reason, **self._difficulty(decision.level, decision)), tstate

    def _fold(self, tstate: dict[str, Any], late: list[tuple[int, list[int]]], key: int) -> dict[str, Any]:
        """Rule 7's evidence at its cap, taken in without a step."""
        return self.teacher.take_late(tstate, late, key)

    def override(self, state: dict[str, Any], level: int, reason: str | None = None
                 ) -> tuple[DecisionRecord, dict[str, Any]]:
        """Rule 4: set the level; the teacher continues from it; pending (and late) outcomes are dropped, the
        evidence of earlier assignments (rule 7) is kept for the next step."""
        self._check(state)
        size = self.config.curriculum.size
        if not 1 <= level <= size:
            raise ValueError(f"level {level} is outside the curriculum's levels 1..{size}")
        walk = self._walk(state)
        walk.tstate = self.teacher.override(state["teacher"], level)
        decision = DecisionRecord(seq=state["seq"] + 1, action="override", level=level,
                                  previous_level=state["level"], estimate={}, graduated=state["graduated"],
                                  trial_count=state["trial_count"], reason=reason,
                                  **self._difficulty(level, None, state["last"].get("increment")))
        walk.overridden(decision)
        return decision, self._state_of(walk)

    def _state_of(self, walk: Walk) -> dict[str, Any]:
        state = _state(walk.tstate, walk.pending, walk.last, trial_count=walk.count,
                       late=walk.late if self.config.count_late else None)
        state.update(walk.fields())
        return state

    def replay(self, trials: Sequence[TrialObservation], overrides: Sequence[Override] = (),
               block_ends: Sequence[int] = (), settles: Sequence[int] = ()
               ) -> tuple[list[DecisionRecord], list[Verdict], dict[str, Any]]:
        """Run a whole transcript from ``start``: every decision in force (0 first), every verdict, the final
        state.

        ``block_ends``: the trial counts after which a block end decided (rule 6; the ``trial_count`` of the
        decisions whose reason is ``BLOCK_END``). A trial flagged ``block_end`` at such a position is the same
        block end: given either way, or both, the decisions are the same. ``settles``: the trial counts at which
        a decision was made that later trials reopened (rule 7: the ``trial_count`` of the decisions so
        superseded), where an answer told a client of it: the walk decides there too, so the trials judged
        against that version are judged the same.
        """
        first, state = self.start()
        decisions, verdicts = [first], []
        pending_overrides = sorted(overrides, key=lambda o: o.trial_count)
        ends = sorted(set(block_ends) | set(settles))
        block = set(block_ends)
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
            # Feed trials up to the next override, block end or settle in one call: the same result as one by one
            # (rule 7 decides once a block can no longer grow; ``judging``).
            stop = len(trials)
            if i < len(pending_overrides):
                stop = min(stop, pending_overrides[i].trial_count)
            if j < len(ends):
                stop = min(stop, ends[j])
            stop = max(stop, position + 1)
            result = self.observe(state, trials[position:stop], block_end=j < len(ends) and ends[j] == stop
                                  and stop in block)
            if result.reopened is not None:  # rule 7: its earlier version is superseded
                decisions = [d for d in decisions if d.seq < result.reopened]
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
            difficulty = curriculum.difficulty_of(level)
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


def _state(tstate: dict[str, Any], pending: list[int], last: DecisionRecord, trial_count: int | None = None,
           late: list[int] | None = None) -> dict[str, Any]:
    state = {"format": ENGINE_FORMAT, "teacher": tstate, "pending": pending, "level": last.level,
             "seq": last.seq, "graduated": last.graduated,
             "trial_count": last.trial_count if trial_count is None else trial_count, "last": last.as_dict()}
    if late is not None:  # rule 5's outcomes waiting for the teacher's next step (count_late configs only)
        state["late"] = late
    return state


def _json_safe(value: Any) -> Any:
    """Estimates as strict JSON: non-finite numbers become null (JSON has no NaN)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    return value


__all__ = [  # noqa: RUF022 (grouped: what this module owns, then the session's re-exports)
    "ENGINE_FORMAT",
    "Engine",
    "StateError",
    "assignment_of",
    # Re-exported for importers not yet moved to .config / .records; new code imports from those.
    "BLOCK_END",
    "DECISION_ACTIONS",
    "MAX_DECIDE_EVERY",
    "OUTCOMES",
    "VERDICTS",
    "ConfigError",
    "DecisionRecord",
    "EstimatorSpec",
    "Observed",
    "Outcome",
    "Override",
    "StudentConfig",
    "TeacherSpec",
    "TrialObservation",
    "Verdict",
    "build_teacher",
    "default_seed",
    "resolve_config",
]
