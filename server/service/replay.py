"""Replay: recompute a student's decisions and snapshot from its transcript and compare (``teachd replay``).

``replayed`` is the one replay of a stored transcript, used here and by a void (``corrections``), which replays
the transcript it corrects: the trials in order (voided ones in place, marked), the overrides of the current
decisions at their positions, and every block end: those flagged on a trial and those a decision recorded
(superseded decisions included: a block end stays where the client put it whatever a correction recomputes).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from ..store import Conflict, ReplayReport, Step
from ..store.records import dump_state
from ..teaching.engine import BLOCK_END, DecisionRecord, Engine, Override, TrialObservation, Verdict
from ..teaching.records import local_decision
from .base import ServiceCore

_FIELDS = ("action", "level", "previous_level", "estimate", "graduated", "trial_count", "reason", "difficulty",
           "increment")


class Replay(ServiceCore):
    async def replay(self, tenant_id: int, student_id: str, rebuild: bool = False) -> ReplayReport:
        """Recompute every decision and the snapshot from the judged transcript; compare.

        ``rebuild``: when the snapshot differs (or cannot be read), replace it
        by the replayed one. Stored decisions are history (what clients were
        told) and are never rewritten; their differences are reported. Trials
        still awaiting the teacher are not part of the comparison; decisions a
        correction superseded are history too, compared with nothing.
        """
        store = self.store
        head = await store.head(tenant_id, student_id)
        tenant = await store.read_async(store.tenant_name, tenant_id)
        trials, stored = await store.read_async(store.transcript, head.pk, head.judged)
        decisions, verdicts, state = await self.replayed(tenant_id, head.config_sha256, head.pk, trials, stored)
        current = [d for d in stored if d.superseded_at is None]
        mismatches = compare(current, decisions, trials, verdicts, head.state, state)
        rebuilt = False
        if rebuild and any(m.startswith("snapshot") for m in mismatches):
            if await store.write_async(store.commit_tx(head, Step([], [], state))) is None:
                raise Conflict("the student changed during replay; run it again", code="changed")
            rebuilt = True
        return ReplayReport(student_id=student_id, tenant=tenant, trials=len(trials), decisions=len(current),
                            mismatches=mismatches, rebuilt=rebuilt)

    async def replayed(self, tenant_id: int, sha: str, pk: int, trials: Sequence[Any],
                       stored: Sequence[DecisionRecord], void: int | None = None
                       ) -> tuple[list[DecisionRecord], list[Verdict], dict[str, Any]]:
        """The engine's replay of a stored transcript (``Store.transcript``), with trial ``void`` (a seq) taken
        out of the count as well as those voided already; in the compute pool when it is long."""
        engine = await self.engines.get(sha, pk)
        observations = [stored_observation(t, voided=t.voided_at is not None or t.seq == void) for t in trials]
        overrides = [Override(d.trial_count, d.level, d.reason) for d in stored
                     if d.action == "override" and d.superseded_at is None]
        block_ends = {d.trial_count for d in stored if d.action != "override" and d.reason == BLOCK_END}
        block_ends.update(t.seq for t in trials if t.block_end)
        return await self.engines.run(tenant_id, engine, sha, len(trials), Engine.replay, observations, overrides,
                                      sorted(block_ends), reopened_at(stored))


def stored_observation(t: Any, voided: bool) -> TrialObservation:
    """A trial of ``Store.transcript`` as the engine takes it."""
    return TrialObservation(t.level, t.outcome, voided=voided, assignment_seq=t.assignment_seq,
                            assignment_local=t.assignment_local,
                            local_decision=local_decision(t.local_decision_seq, t.local_decision_level))


def reopened_at(stored: Sequence[DecisionRecord], at: int | None = None) -> list[int]:
    """Where the engine decided what later trials reopened (rule 7: the trial counts of the decisions superseded
    that way, their ``superseded_by`` null; a void's names its trial), up to trial ``at``: ``Engine.replay``'s
    ``settles``."""
    return sorted({d.trial_count for d in stored if d.superseded_at is not None and d.superseded_by is None
                   and (at is None or d.trial_count <= at)})


def compare(stored: Sequence[DecisionRecord], replayed: Sequence[DecisionRecord], trials: Sequence[Any],
            verdicts: Sequence[Any], stored_state: str, state: dict[str, Any]) -> list[str]:
    out = []
    if len(stored) != len(replayed):
        out.append(f"decisions: {len(stored)} stored, {len(replayed)} replayed")
    for s, r in zip(stored, replayed, strict=False):  # a difference in number is reported above
        out.extend(f"decision {s.seq}: {f} stored {getattr(s, f)!r}, replayed {getattr(r, f)!r}"
                   for f in differing(s, r))
    for t, v in zip(trials, verdicts, strict=True):
        if (t.verdict, t.assigned_level) != (v.verdict, v.assigned_level):
            out.append(f"trial {t.seq}: stored {t.verdict} at {t.assigned_level}, replayed {v.verdict} at "
                       f"{v.assigned_level}")
    if stored_state != dump_state(state):
        out.append("snapshot: the stored state differs from the replayed one")
    return out


def differing(a: DecisionRecord, b: DecisionRecord) -> list[str]:
    """The fields of two decisions that differ, of those the engine makes (not the store's times and audit)."""
    return [f for f in _FIELDS if getattr(a, f) != getattr(b, f)]
