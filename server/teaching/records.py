"""The plain records of a student's transcript and of the engine's decisions.

A *transcript* is the stored trials in order (``TrialObservation``: the level a
trial ran at, its outcome, and whether a block ended after it), with the
trainer's overrides (``Override``) and the client's block ends at their
positions (a trial count). The engine judges each trial (``Verdict``) and
decides (``DecisionRecord``); ``Observed`` is what one ``Engine.observe``
returns.

The words a client may send for an outcome (``OUTCOME_ALIASES``, read by
``outcome_word``: one table for the API and the rig client) and why a trial
did not count, in words (``REASONS``, said by ``verdict_reason``; one line per
verdict) are here too: they are the transcript's vocabulary.

Decision numbers (``seq``) count from 0: decision 0 is the initial assignment
(action ``init``); each teacher step or override adds one. A decision taken at a
block end the client marked has ``reason`` ``BLOCK_END``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from datetime import datetime
from typing import Any, Literal, NamedTuple

#: The ``reason`` of a decision taken at a block end that the client marked (rule 5 of ``engine``).
BLOCK_END = "block end"
#: The ``reason`` of a decision the client's own engine made too, while the daemon was unreachable (``judging``).
DECIDED_LOCALLY = "decided at the rig"

Outcome = Literal["success", "failure", "omission", "abort"]
OUTCOMES: tuple[str, ...] = ("success", "failure", "omission", "abort")
#: Every action a decision may carry: the teacher's four, plus the engine's own.
DECISION_ACTIONS: tuple[str, ...] = ("init", "increment", "stay", "decrement", "graduate", "override")
#: How the engine judged a stored trial (``engine``'s rules 1, 2, 5 and 7): counted in a block; run at a level
#: other than its assignment; an outcome the config does not count; run under an earlier assignment and kept
#: as evidence about the level it ran at (a trial that names its assignment, or ``count_late``); taken out of
#: the count by a correction (``voided``: it stays in place).
VERDICTS: tuple[str, ...] = ("counted", "off_level", "not_counted", "late", "voided")

#: The one table of outcome words, for the API and the rig client alike: a word (ASCII, any case; spaces, hyphens
#: and underscores alike) -> the outcome stored. Booleans (and 1 / 0) are a trial's correctness. "miss" is not
#: here on purpose: in a go/no-go task it is no response to a go cue (an omission to some labs, a failure to others).
OUTCOME_ALIASES: dict[str, str] = {
    **{o: o for o in OUTCOMES},
    **dict.fromkeys(("correct", "hit", "rewarded", "reward", "pass", "true", "1"), "success"),
    **dict.fromkeys(("incorrect", "error", "wrong", "fail", "punished", "false_alarm", "false", "0"), "failure"),
    **dict.fromkeys(("omit", "omitted", "no_response", "noresponse", "timeout"), "omission"),
    **dict.fromkeys(("aborted", "bailed", "premature", "early"), "abort"),
}
_SEPARATORS = re.compile(r"[ _-]+")


def outcome_word(value: Any) -> str | None:
    """The outcome ``value`` names (``OUTCOME_ALIASES``; ``True`` / ``1``: success, ``False`` / ``0``: failure), or
    None when it names none."""
    if type(value) is str and value in OUTCOME_ALIASES:  # a word as stored or listed: nearly every trial
        return OUTCOME_ALIASES[value]
    if isinstance(value, bool):
        return "success" if value else "failure"
    if isinstance(value, (int, float)):
        return "success" if value == 1 else "failure" if value == 0 else None
    if not isinstance(value, str) or not value.isascii():
        return None
    return OUTCOME_ALIASES.get(_SEPARATORS.sub("_", value.lower()))


def local_decision(seq: int | None, level: int | None) -> tuple[int, int] | None:
    """A trial's ``local_decision`` from its stored columns (None: none)."""
    return None if seq is None or level is None else (seq, level)


def accepted_outcomes() -> str:
    """The words ``outcome_word`` takes, for a refusal to list."""
    words = ", ".join(w for w in OUTCOME_ALIASES if w not in OUTCOMES and not w.isdigit() and w not in ("true",
                                                                                                        "false"))
    return (f"{', '.join(OUTCOMES)}; or (any case) {words}; or true / false, 1 / 0 "
            "(correct or not)")


#: Why a trial in an answer did or did not count, by verdict: a template over the trial's ``level`` (delivered),
#: ``assigned`` (the assignment it met) and ``outcome``. A verdict the engine adds is one line here. None (the key)
#: is a trial that awaits the teacher; "duplicate" a trial id already stored.
REASONS: dict[str | None, str | None] = {
    "counted": None,
    "off_level": ("delivered level {level}, assigned level {assigned}: recorded, not counted; run level {assigned}, "
                  "or post an override to move the student to level {level}"),
    "not_counted": ("{outcome}: recorded, not counted (the student's config has count_{outcome} false; a student "
                    "created with count_{outcome} true counts it as a failure)"),
    "late": ("delivered level {level} under an earlier assignment: kept as evidence about level {level}, "
             "which the student practised"),
    "voided": "voided by a correction: kept in place, counts nothing",
    "duplicate": "trial_id already stored: acknowledged, not applied again",
    None: ("awaiting the teacher (decision_pending): GET .../assignment?wait=S waits for the decision, then "
           "GET .../trials?after=<seq - 1> gives each trial's verdict"),
}


def verdict_reason(verdict: str | None, level: int | None, assigned: int | None, outcome: str) -> str | None:
    """Why a trial with this verdict did not count, in words (None: it counted)."""
    template = REASONS.get(verdict, "{verdict}")
    return None if template is None else template.format(level=level, assigned=assigned, outcome=outcome,
                                                         verdict=verdict)


class TrialObservation(NamedTuple):
    """What the engine needs of a trial: the level it ran at and its outcome. A tuple: the daemon makes one per
    trial posted, and a frozen dataclass cost five times as much to make.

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
    #: The ``seq`` of the assignment the trial ran under, as the client says (``judging``: rule 7 of
    #: ``engine``); None: judged against the assignment in force when it arrives.
    assignment_seq: int | None = None
    #: That assignment was decided by the client's own engine, not given by the daemon (a rig teaching
    #: through an outage): where the daemon's own decision with that seq names another level, the trial is
    #: evidence about the level it ran at, never off-level.
    assignment_local: bool = False
    #: The client's own engine decided (seq, level) after this trial: the daemon's decision here, if it is the
    #: same, is recorded as made at the rig (reason ``DECIDED_LOCALLY``).
    local_decision: tuple[int, int] | None = None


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
    #: The seq of the stored decision these trials reopened (``judging``): the store supersedes it, and
    #: ``decisions`` holds its new version. None: none.
    reopened: int | None = None


@dataclass(frozen=True)
class Override:
    """A trainer's override at a position in the transcript (after ``trial_count`` trials)."""

    trial_count: int
    level: int
    reason: str | None = None


__all__ = [
    "BLOCK_END",
    "DECIDED_LOCALLY",
    "DECISION_ACTIONS",
    "OUTCOMES",
    "OUTCOME_ALIASES",
    "REASONS",
    "VERDICTS",
    "DecisionRecord",
    "Observed",
    "Outcome",
    "Override",
    "TrialObservation",
    "Verdict",
    "accepted_outcomes",
    "local_decision",
    "outcome_word",
    "verdict_reason",
]
