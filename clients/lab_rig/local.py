"""``LocalEngine``: a rig that keeps teaching while the daemon is unreachable (``teachd rig --local-engine``).

The engine is pure and deterministic: a decision is a function of the
student's config, its engine state and the trials that follow. So the rig
keeps the daemon's last snapshot of the subject's engine (``GET
/v1/students/{id}/engine``, fetched after every delivery that left nothing
spooled) and, while the daemon cannot be reached, runs the same engine
(``server.teaching.engine``, in process) over the trials it spools, one at a
time, as the daemon would. Its decisions are the subject's assignments
meanwhile: each trial recorded under one carries ``assignment_seq`` with
``assignment_local``, and the trial after which the engine decided carries
``local_decision`` (``spool.Spool.decided_locally``).

When the daemon is back the spool delivers the backlog as always. The daemon
judges it with its own engine: where it reaches the same decisions it stores
them as made at the rig (reason ``decided at the rig``); where it does not (a
trainer's override meanwhile, a config changed, a newer state), its word
stands, the rig's trials are kept as evidence about the levels they ran at,
and the rig takes the daemon's assignment (``reconciled`` says which and why).
Nothing is lost or doubled either way: the trials are the spool's, delivered
once each.
"""

from __future__ import annotations

import logging
from typing import Any

from server.teaching.config import stored_config
from server.teaching.engine import Engine
from server.teaching.records import DecisionRecord, TrialObservation, outcome_word

from .spool import Spool

log = logging.getLogger(__name__)


class LocalEngine:
    """The subjects' engines, kept in the spool (so a rig restarted during an outage goes on teaching)."""

    def __init__(self, spool: Spool):
        self.spool = spool
        self._engines: dict[str, tuple[dict[str, Any], Engine]] = {}

    def keep(self, subject_id: str, snapshot: dict[str, Any]) -> bool:
        """The daemon's snapshot of the subject's engine, taken when every spooled trial was delivered and judged
        (``trial_count == appended``); False (kept as it was) otherwise."""
        if snapshot["trial_count"] != snapshot["appended"]:
            return False
        self.spool.set_engine(subject_id, snapshot["config"], snapshot["state"])
        return True

    def advance(self, subject_id: str) -> DecisionRecord | None:
        """Judge the trials recorded since the kept state, one at a time, as the daemon would; the decision in
        force after them (None: no engine kept for the subject)."""
        kept = self.spool.engine(subject_id)
        if kept is None:
            return None
        config, state, through = kept
        engine = self._engine(subject_id, config)
        for item in self.spool.recorded_after(subject_id, through):
            body = item.body
            level = engine.trial_level(body.get("level"), body.get("difficulty"))
            outcome = outcome_word(body["outcome"]) or str(body["outcome"])
            trial = TrialObservation(level, outcome, assignment_seq=body.get("assignment_seq"),
                                     assignment_local=bool(body.get("assignment_local")))
            result = engine.observe(state, [trial])
            decision = result.decisions[-1] if result.decisions else None
            state = result.state
            self.spool.decided_locally(subject_id, item, state, None if decision is None else {
                **decision.as_dict(), "decision": decision.action,
                "params": engine.delivery.params_of(decision.level), "applies": engine.delivery.applies})
        return DecisionRecord(**state["last"])

    def reconciled(self, subject_id: str, local: dict[str, Any] | None, daemon: dict[str, Any]) -> str | None:
        """Why the daemon's assignment after the backlog is not the rig's own (None: it is): logged, and the rig
        takes the daemon's."""
        if local is None or not local.get("local"):
            return None
        if (local["seq"], local["level"]) == (daemon["seq"], daemon["level"]):
            return None
        if daemon.get("decision") == "override":
            why = f"a trainer's override (decision {daemon['seq']}, level {daemon['level']}) stands"
        else:
            why = (f"the daemon decided level {daemon['level']} (decision {daemon['seq']}) from its own state, where "
                   f"the rig's engine had level {local['level']} (decision {local['seq']})")
        log.warning("%s: the rig's own decisions during the outage are not the daemon's: %s; the rig's trials "
                    "count as evidence about the levels they ran at, and the rig takes the daemon's level",
                    subject_id, why)
        return why

    def _engine(self, subject_id: str, config: dict[str, Any]) -> Engine:
        cached = self._engines.get(subject_id)
        if cached is None or cached[0] != config:
            cached = self._engines[subject_id] = (config, Engine(stored_config(config)))  # as the daemon builds it
        return cached[1]
