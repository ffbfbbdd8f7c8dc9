"""The trial post's answer, written by ``posted_json`` without models, is byte for byte the model's."""

from __future__ import annotations

from datetime import UTC, datetime

import pytest

from server.api.schemas.assignment import AssignmentPublic, DecisionPublic
from server.api.schemas.trials import TrialsPostedPublic, posted_json
from server.service.trials import PostedTrial, TrialsPosted
from server.teaching.config import Delivery
from server.teaching.records import DecisionRecord, verdict_reason

AT = datetime(2026, 12, 16, 20, 1, 2, 345678, tzinfo=UTC)
INIT = DecisionRecord(seq=0, action="init", level=1, previous_level=1, estimate={}, graduated=False, trial_count=0)
DECIDED = DecisionRecord(seq=4, action="increment", level=3, previous_level=2,
                         estimate={"success": 0.8240000000000001, "delta": 1e-05, "branch": "s > 0.8, ds > 0",
                                   "belief": [0.1, 2, None, True]},
                         graduated=False, trial_count=12, created_at=AT)
CONTINUOUS = DecisionRecord(seq=7, action="override", level=5, previous_level=3, estimate={}, graduated=True,
                            trial_count=30, reason="back one stage: «side bias»", difficulty=0.25, increment=1e-07,
                            created_at=AT, superseded_at=AT, superseded_by="t-1", recomputed_by="t-2")
TRIALS = [PostedTrial("s:1", 11, 2, "success", "counted", 2), PostedTrial("s:2", None, 2, "failure", "duplicate", None),
          PostedTrial("s:3", 12, 1, "omission", "off_level", 2), PostedTrial("s:4", 13, 2, "abort", "not_counted", 2),
          PostedTrial("s:5", 14, 2, "success", None, None), PostedTrial("s:6", 15, 1, "success", "late", 2)]
DELIVERIES = [Delivery(), Delivery(params=[{"odor": "A", "gain": 0.5}] * 5, applies="next_session")]


@pytest.mark.parametrize("delivery", DELIVERIES)
@pytest.mark.parametrize("posted", [
    TrialsPosted(accepted=1, duplicates=0, counted=1, decisions=[], assignment=INIT, trials=TRIALS[:1]),
    TrialsPosted(accepted=4, duplicates=1, counted=2, decisions=[DECIDED, CONTINUOUS], assignment=DECIDED,
                 trials=TRIALS),
    TrialsPosted(accepted=2, duplicates=0, counted=0, decisions=[], assignment=CONTINUOUS, decision_pending=True,
                 trials=TRIALS[4:]),
])
def test_posted_json_is_the_models(posted, delivery):
    model = TrialsPostedPublic.model_construct(
        accepted=posted.accepted, duplicates=posted.duplicates, counted=posted.counted,
        decisions=[DecisionPublic.of(d) for d in posted.decisions],
        trials=[{"trial_id": t.trial_id, "seq": t.seq, "verdict": t.verdict, "level": t.level,
                 "assigned_level": t.assigned_level,
                 "reason": verdict_reason(t.verdict, t.level, t.assigned_level, t.outcome)} for t in posted.trials],
        assignment=AssignmentPublic.of(posted.assignment, delivery, posted.decision_pending),
        decision_pending=posted.decision_pending)
    assert posted_json(posted, delivery) == model.model_dump_json().encode()
    # and the model validates what posted_json wrote, to the same bytes
    assert TrialsPostedPublic.model_validate_json(posted_json(posted, delivery)).model_dump_json().encode() == \
        posted_json(posted, delivery)
