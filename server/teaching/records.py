"""The plain records of a student's transcript and of the engine's decisions.

A *transcript* is the stored trials in order (``TrialObservation``: the level a
trial ran at, its outcome, and whether a block ended after it), with the
trainer's overrides (``Override``) and the client's block ends at their
positions (a trial count). The engine judges each trial (``Verdict``) and
decides (``DecisionRecord``); ``Observed`` is what one ``Engine.observe``
returns.

Decision numbers (``seq``) count from 0: decision 0 is the initial assignment
(action ``init``); each teacher step or override adds one. A decision taken at a
block end the client marked has ``reason`` ``BLOCK_END``.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime
from typing import Any, Literal

#: The ``reason`` of a decision taken at a block end that the client marked (rule 5 of ``engine``).
BLOCK_END = "block end"

Outcome = Literal["success", "failure", "omission", "abort"]
OUTCOMES: tuple[str, ...] = ("success", "failure", "omission", "abort")
#: Every action a decision may carry: the teacher's four, plus the engine's own.
DECISION_ACTIONS: tuple[str, ...] = ("init", "increment", "stay", "decrement", "graduate", "override")
#: Why a stored trial was not counted (``voided``: a correction took it out of the count; it stays in place).
VERDICTS: tuple[str, ...] = ("counted", "off_level", "not_counted", "voided")


@dataclass(frozen=True)
class TrialObservation:
    """What the engine needs of a trial: the level it ran at and its outcome.

    ``block_end``: a block ended after this trial (rule 5 of ``engine``): the
    teacher steps at once over the counted outcomes pending, if any, and later
    trials meet the new assignment.

    ``voided``: a correction took the trial out of the count (verdict
    ``voided``). It keeps its place, so every later position (overrides, block
    ends, ``trial_count``) stays where it was.
    """

    level: int
    outcome: str
    block_end: bool = False
    voided: bool = False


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
    """One decision: the engine makes it, the store keeps it, the API serves it (the one record of a decision).

    ``trial_count``: trials in the transcript when it was made. ``created_at``:
    when it was stored (set by the store; the engine, which has no clock, leaves
    it None, and it is not part of the engine state). The store's audit of
    corrections, None from the engine too: ``superseded_at`` / ``superseded_by``
    (the id of the voided trial whose correction recomputed it away) and
    ``recomputed_by`` (the voided trial whose correction made it).
    """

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
    created_at: datetime | None = None
    superseded_at: datetime | None = None
    superseded_by: str | None = None
    recomputed_by: str | None = None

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


__all__ = [
    "BLOCK_END",
    "DECISION_ACTIONS",
    "OUTCOMES",
    "VERDICTS",
    "DecisionRecord",
    "Observed",
    "Outcome",
    "Override",
    "TrialObservation",
    "Verdict",
]
