"""Replay: recompute a student's decisions and snapshot from its transcript and compare (``teachd replay``)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from ..store import Conflict, ReplayReport, Step
from ..store.records import dump_state
from ..teaching.engine import BLOCK_END, DecisionRecord, Engine, Override, TrialObservation
from .base import ServiceCore

_FIELDS = ("action", "level", "previous_level", "estimate", "graduated", "trial_count", "reason", "difficulty",
           "increment")


class Replay(ServiceCore):
    async def replay(self, tenant_id: int, student_id: str, rebuild: bool = False) -> ReplayReport:
        """Recompute every decision and the snapshot from the judged transcript; compare.

        ``rebuild``: when the snapshot differs (or cannot be read), replace it
        by the replayed one. Stored decisions are history (what clients were
        told) and are never rewritten; their differences are reported. Trials
        still awaiting the teacher are not part of the comparison.
        """
        store = self.store
        head = await store.head(tenant_id, student_id)
        tenant = await store.read_async(store.tenant_name, tenant_id)
        trials, stored = await store.read_async(store.transcript, head.pk, head.judged)
        engine = await self.engines.get(head.config_sha256, head.pk)
        overrides = [Override(d.trial_count, d.level, d.reason) for d in stored if d.action == "override"]
        block_ends = [d.trial_count for d in stored if d.action != "override" and d.reason == BLOCK_END]
        decisions, verdicts, state = await self.engines.run(
            tenant_id, engine, head.config_sha256, len(trials), Engine.replay,
            [TrialObservation(t.level, t.outcome) for t in trials], overrides, block_ends)
        mismatches = compare(stored, decisions, trials, verdicts, head.state, state)
        rebuilt = False
        if rebuild and any(m.startswith("snapshot") for m in mismatches):
            if await store.write_async(store.commit_tx(head, Step([], [], state))) is None:
                raise Conflict("the student changed during replay; run it again", code="changed")
            rebuilt = True
        return ReplayReport(student_id=student_id, tenant=tenant, trials=len(trials), decisions=len(stored),
                            mismatches=mismatches, rebuilt=rebuilt)


def compare(stored: Sequence[DecisionRecord], replayed: Sequence[DecisionRecord], trials: Sequence[Any],
            verdicts: Sequence[Any], stored_state: str, state: dict[str, Any]) -> list[str]:
    out = []
    if len(stored) != len(replayed):
        out.append(f"decisions: {len(stored)} stored, {len(replayed)} replayed")
    for s, r in zip(stored, replayed, strict=False):  # a difference in number is reported above
        for f in _FIELDS:
            if getattr(s, f) != getattr(r, f):
                out.append(f"decision {s.seq}: {f} stored {getattr(s, f)!r}, replayed {getattr(r, f)!r}")
    for t, v in zip(trials, verdicts, strict=True):
        if (t.verdict, t.assigned_level) != (v.verdict, v.assigned_level):
            out.append(f"trial {t.seq}: stored {t.verdict} at {t.assigned_level}, replayed {v.verdict} at "
                       f"{v.assigned_level}")
    if stored_state != dump_state(state):
        out.append("snapshot: the stored state differs from the replayed one")
    return out


