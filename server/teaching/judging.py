"""How the engine judges a run of trials and when the teacher steps: ``Walk``.

``Engine.observe`` makes one ``Walk`` over a state and feeds it trials in
order; the walk holds what changes on the way (the teacher's state, the block
pending, the decision in force) and gives back the verdicts, the decisions
and the new state. The rules are the engine's (its module docstring); this
module adds those for a trial that says which assignment it ran under
(``TrialObservation.assignment_seq``, a *tagged* trial). A trial without the
field is judged as it always was, so stored transcripts replay unchanged.

Tagged trials (rule 7 of ``engine``):

* **Judged against their own assignment.** A trial run under assignment
  ``k`` at a level that ``k`` named counts in the block of ``k`` when ``k`` is
  the assignment the block is collecting for; else it is evidence about the
  level it ran at (verdict ``late``): the student learned from it. A level
  that ``k`` never named is ``off_level``, as is a ``k`` not given yet.
* **Evidence for every teacher.** The outcomes of trials run under an
  earlier assignment collect per level (``stale``) and the teacher takes them
  in at its next step, before that step's block, as outcomes at the level they
  ran at (``Teacher.step``'s ``late`` runs: the estimator's update there, a
  planner's belief update there). A teacher that takes no such evidence
  (``takes_late()`` False) keeps none.
* **Provisional decisions.** A decision that no trial has run under yet may
  still take the evidence for the assignment before it: while it stands
  unseen, a trial run under that earlier assignment, at its level, reopens it
  (``provisional`` keeps what is needed to undo it). The block grows by that
  trial and the teacher decides again over the whole block, with the same
  ``seq`` (the earlier version is superseded: ``Observed.reopened``). So a
  rollout or a session posted in parts ends in one decision on all of it,
  whatever the parts. Within one call the walk decides only once a block can
  no longer grow (the next trial does not continue it, or the call ends), which
  gives the same decision as deciding and reopening at every trial. A
  decision becomes firm, and is never reopened, once a trial is judged under it
  (or an untagged trial, or an override, comes), and a block never grows past
  ``MAX_BLOCK`` outcomes.

A client that kept teaching with its own engine while the daemon was
unreachable (``teachd rig --local-engine``) marks the trials run under the
decisions its engine made (``assignment_local``) and the trial after which
each was made (``local_decision``: seq, level). The walk decides at that
trial when a block is due there, and a decision that is the client's, seq
and level, is recorded as made at the rig (reason ``DECIDED_LOCALLY``; the
client ran it, so it is firm). Where the daemon decided otherwise (a
trainer's override meanwhile, another state), its word stands: a local trial
at a level the daemon's assignment of that seq does not name is evidence
about the level it ran at (``late``), never ``off_level``.

The names of recent decisions' levels (``named``: seq, level; a reopened
decision names each of its levels) let a trial be judged against an
assignment that is no longer in force. These fields appear in a state once it
has seen a tagged trial; an untagged student's state stays as it was.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import Any

from .config import MAX_DECIDE_EVERY
from .records import BLOCK_END, DECIDED_LOCALLY, OUTCOMES, DecisionRecord, TrialObservation, Verdict

#: The most outcomes a block grows to by reopening; past it the decision is firm.
MAX_BLOCK = MAX_DECIDE_EVERY
#: The most outcomes of earlier assignments held for the teacher's next step; at the cap they are taken in.
MAX_STALE = MAX_DECIDE_EVERY
#: How many recent (seq, level) names a state keeps.
NAMED = 64

Runs = list[tuple[int, list[int]]]
Decide = Callable[[dict[str, Any], list[int], int, int, int, "str | None", Runs],
                  tuple[DecisionRecord, dict[str, Any]]]
Fold = Callable[[dict[str, Any], Runs, int], dict[str, Any]]


class Walk:
    """One pass of the engine's rules over trials, from ``state``; ``decide`` is the engine's teacher step
    (state, block, level, seq, trial count, reason, evidence runs) -> (decision, state)."""

    def __init__(self, state: dict[str, Any], counts: dict[str, int | None], decide_every: int, count_late: bool,
                 takes_late: bool, decide: Decide, fold: Fold):
        self.counts, self.decide_every, self.count_late = counts, decide_every, count_late
        self.takes_late, self._decide_fn, self._fold = takes_late, decide, fold
        self.tstate: dict[str, Any] = state["teacher"]
        self.pending: list[int] = list(state["pending"])
        self.late: list[int] = list(state.get("late", ()))
        self.last = DecisionRecord(**state["last"])
        self.count: int = state["trial_count"]
        self.tagged = "named" in state
        self.named: list[list[int]] = [list(n) for n in state.get("named", ())]
        self.stale: list[list[Any]] = [[lv, list(o)] for lv, o in state.get("stale", ())]
        self.provisional: dict[str, Any] | None = state.get("provisional")
        self.folds: int = state.get("folds", 0)  # stale evidence taken in at its cap since the last step
        self.due = False  # a block that is full (or was reopened) awaits its decision
        self.verdicts: list[Verdict] = []
        self.decisions: list[DecisionRecord] = []
        self.reopened: int | None = None  # a stored decision (its seq) this walk reopened
        self.late_level = self._late_level(self.last)

    @property
    def level(self) -> int:
        return self.last.level

    # -- trials ---------------------------------------------------------------------------
    def trial(self, trial: TrialObservation) -> None:
        if self.due and (trial.assignment_seq is None or not self._continues(trial)):
            self.step(None)  # the block can grow no more: decided where its last trial left it
        self.count += 1
        if trial.assignment_seq is None:
            self.provisional = None
            self._untagged(trial)
        else:
            self._tagged(trial)
        if trial.block_end and (self.pending or self.due):  # rule 6 (a full block decides as it would anyway)
            self.step(None if self.due else BLOCK_END)
        elif trial.local_decision is not None and self.due:
            self.step(None)  # where the client's engine decided: the block grows no more (its next trial is not)
        if trial.local_decision is not None:
            self._decided_locally(trial.local_decision)

    def _untagged(self, trial: TrialObservation) -> None:
        """Rules 1, 2, 3 and 5 of ``engine``."""
        level = self.level
        verdict = self._verdict(trial, level)
        if (verdict == "off_level" and trial.level == self.late_level and trial.outcome in self.counts
                and len(self.late) < self.decide_every):
            verdict = "late" if self.counts[trial.outcome] is not None else "not_counted"
            if verdict == "late":
                self.late.append(self.counts[trial.outcome])  # type: ignore[arg-type]
        self.verdicts.append(Verdict(level, verdict))
        if verdict == "counted":
            self.pending.append(self.counts[trial.outcome])  # type: ignore[arg-type]
            if len(self.pending) >= self.decide_every:
                self.step(None)

    def _tagged(self, trial: TrialObservation) -> None:
        """Rule 7: a trial judged against the assignment it ran under (the module docstring)."""
        if not self.tagged:
            self._start_tagging()
        k = trial.assignment_seq
        continues = self._continues(trial)
        if (not continues and not trial.voided and self.provisional is not None
                and k == self.provisional["parent"]["seq"] and trial.level == self.provisional["parent"]["level"]
                and self._counted(trial) and len(self.provisional["pending"]) < MAX_BLOCK):
            self._reopen()
            continues = True
        verdict = self._verdict(trial, self.level) if continues else self._earlier(trial)
        if verdict == "off_level" and trial.assignment_local and k is not None and k >= 0:
            # Run under the client's own decision, which the daemon did not make (its word stands): evidence.
            verdict = "late" if self._counted(trial) else "not_counted"
        self.verdicts.append(Verdict(self._own_level(trial, verdict), verdict))
        if k == self.last.seq:
            self.provisional = None  # a trial run under the decision in force: it is firm
        if verdict == "counted":
            self.pending.append(self.counts[trial.outcome])  # type: ignore[arg-type]
            if len(self.pending) >= self.decide_every:
                self.due = True
        elif verdict == "late" and self.takes_late:
            self._keep_stale(trial.level, self.counts[trial.outcome])  # type: ignore[arg-type]

    def _continues(self, trial: TrialObservation) -> bool:
        """Whether a tagged trial joins the block collecting under the assignment in force (a block that is
        due grows only up to ``MAX_BLOCK``)."""
        return (trial.assignment_seq == self.last.seq and trial.level == self.level and not trial.voided
                and not (self.due and len(self.pending) >= MAX_BLOCK))

    def _earlier(self, trial: TrialObservation) -> str:
        """The verdict of a tagged trial that does not continue the block: ``late`` (evidence at its level),
        ``not_counted``, ``voided`` or ``off_level`` (a level its assignment never named, or an assignment never
        given)."""
        k = trial.assignment_seq
        if trial.voided:
            return "voided"
        if trial.outcome not in self.counts:
            raise ValueError(f"unknown outcome {trial.outcome!r}; one of {', '.join(OUTCOMES)}")
        assert k is not None
        if k > self.last.seq or k < 0:
            return "off_level"
        remembered = [lv for s, lv in self.named if s == k]
        if k == self.last.seq:
            remembered.append(self.level)
        if remembered and trial.level not in remembered:
            return "off_level"
        if not remembered and k >= self.named[0][0]:
            return "off_level"  # within the window, yet named no level: cannot happen for a given assignment
        # Named by its assignment, or older than the names kept (taken at its word).
        return "late" if self._counted(trial) else "not_counted"

    def _own_level(self, trial: TrialObservation, verdict: str) -> int:
        """The assigned level a tagged trial's verdict records: the level of the assignment it ran under (its
        own, unless it was off that assignment's level), so it does not depend on how trials were posted."""
        if verdict != "off_level":
            return trial.level
        named = [lv for s, lv in self.named if s == trial.assignment_seq]
        return named[-1] if named else self.level

    def _counted(self, trial: TrialObservation) -> bool:
        return self.counts.get(trial.outcome) is not None

    def _verdict(self, trial: TrialObservation, level: int) -> str:
        """Rules 1 and 2: ``off_level``, ``not_counted`` or ``counted`` (``voided`` for a trial a correction took
        out); ValueError for an unknown outcome."""
        if trial.voided:
            return "voided"
        if trial.level != level:
            return "off_level"
        if trial.outcome not in self.counts:
            raise ValueError(f"unknown outcome {trial.outcome!r}; one of {', '.join(OUTCOMES)}")
        return "not_counted" if self.counts[trial.outcome] is None else "counted"

    # -- evidence of earlier assignments ----------------------------------------------------------
    def _keep_stale(self, level: int, outcome: int) -> None:
        for run in self.stale:
            if run[0] == level:
                run[1].append(outcome)
                break
        else:
            self.stale.append([level, [outcome]])
        if sum(len(o) for _, o in self.stale) >= MAX_STALE:
            self.folds += 1
            self.tstate = self._fold(self.tstate, self._runs(), self.folds)
            self.stale, self.late = [], []
            self.provisional = None  # the teacher's state moved on past what an undo would restore

    def _runs(self) -> Runs:
        runs = [(self.late_level, self.late)] if self.late_level is not None and self.late else []
        return runs + [(lv, o) for lv, o in self.stale]

    # -- decisions -----------------------------------------------------------------------------
    def _settle_due(self) -> None:
        if self.due:
            self.step(None)

    def step(self, reason: str | None) -> None:
        """The teacher's step over the block pending, as the decision after the one in force."""
        parent = self.last
        if self.tagged:
            self.provisional = {"parent": parent.as_dict(), "teacher": self.tstate, "pending": list(self.pending),
                                "late": list(self.late), "stale": [[lv, list(o)] for lv, o in self.stale],
                                "folds": self.folds}
        decision, self.tstate = self._decide_fn(self.tstate, self.pending, parent.level, parent.seq, self.count,
                                                reason, self._runs())
        self.decisions.append(decision)
        self.last, self.pending, self.late, self.stale, self.due, self.folds = decision, [], [], [], False, 0
        self.late_level = self._late_level(decision)
        if self.tagged:
            self._name(decision)

    def _decided_locally(self, claim: tuple[int, int]) -> None:
        """The client's engine decided ``claim`` (seq, level) after this trial: the daemon's decision made here, if
        it is that one, is recorded as made at the rig too."""
        made = self.decisions[-1] if self.decisions else None
        if (made is not None and made.trial_count == self.count and (made.seq, made.level) == claim
                and made.reason is None):
            marked = replace(made, reason=DECIDED_LOCALLY)
            self.decisions[-1] = marked
            if self.last is made:
                self.last = marked
            if self.provisional is not None:
                self.provisional = None  # the client ran it: firm

    def _reopen(self) -> None:
        """Undo the provisional decision in force: back to its parent, its block open again and due."""
        prov = self.provisional
        assert prov is not None
        seq = self.last.seq
        if self.decisions and self.decisions[-1].seq == seq:
            self.decisions.pop()  # made in this walk: never stored, so nothing to supersede
        elif self.reopened is None:
            self.reopened = seq
        after = self.stale  # evidence that came after the decision: still the next step's
        self.last = DecisionRecord(**prov["parent"])
        self.tstate, self.pending, self.late = prov["teacher"], list(prov["pending"]), list(prov["late"])
        self.stale = [[lv, list(o)] for lv, o in prov["stale"]]
        self.folds = prov["folds"]
        for lv, outcomes in after:
            for o in outcomes:
                self._keep_stale(lv, o)
        self.late_level = self._late_level(self.last)
        self.provisional, self.due = None, True

    def _late_level(self, last: DecisionRecord) -> int | None:
        """Rule 5: the level whose late outcomes count now (None: none do)."""
        if self.count_late and last.action in ("increment", "decrement"):
            return last.previous_level
        return None

    def _start_tagging(self) -> None:
        self.tagged = True
        if self.last.seq > 0:
            self.named.append([self.last.seq - 1, self.last.previous_level])
        self.named.append([self.last.seq, self.level])

    def _name(self, decision: DecisionRecord) -> None:
        if [decision.seq, decision.level] not in self.named:
            self.named.append([decision.seq, decision.level])
            del self.named[:-NAMED]

    def overridden(self, decision: DecisionRecord) -> None:
        """An override (rule 4) took effect: the block pending and rule 5's outcomes are dropped (they were run
        at a level the trainer set aside); the decision is firm, and named."""
        self.last, self.pending, self.late, self.due, self.provisional = decision, [], [], False, None
        self.late_level = self._late_level(decision)
        if self.tagged:
            self._name(decision)

    # -- the result -------------------------------------------------------------------------------
    def finish(self) -> None:
        self._settle_due()

    def fields(self) -> dict[str, Any]:
        """The walk's part of the engine state: rule 7's fields, for a state that has seen a tagged trial."""
        if not self.tagged:
            return {}
        out: dict[str, Any] = {"named": self.named, "stale": self.stale}
        if self.folds:
            out["folds"] = self.folds
        if self.provisional is not None:
            out["provisional"] = self.provisional
        return out
