"""The clients say what became of each trial: per-trial verdicts (filled in after a pending decision), a warning
per off-level trial, ``RefusedInARow`` after many trials in a row that taught the teacher nothing; the rig counts
them; a PPO run posting into another run's transcript stops at once. Against real local servers."""

from __future__ import annotations

import asyncio
import logging
import uuid

import pytest

from clients.http import AsyncTeachdClient, Conflict, RefusedInARow, TeachdClient, Trial
from clients.lab_rig import RecordOptions, Rig, RigError, Spool, SubjectConfig
from clients.lab_rig.daemon import RIG_RETRY
from clients.lab_rig.records import parse_record
from clients.ppo_tracker import new_run_id
from clients.testing import local_server
from server.teaching.records import OUTCOME_ALIASES, outcome_word

SLOW = {"name": "pomcp", "params": {"simulations": 20000, "particles": 200}}


@pytest.fixture(scope="module")
def server():
    with local_server() as s:
        yield s


def sid() -> str:
    return f"v-{uuid.uuid4().hex[:8]}"


def test_off_level_trials_are_warned_with_their_reason_and_counted_ones_are_not(server, caplog):
    with TeachdClient(server.url, server.key) as c:
        s = sid()
        c.put_student(s, 4, "adaptive", seed=1)
        with caplog.at_level(logging.INFO, logger="clients.http"):
            posted = c.post_trials(s, [Trial(level=1, outcome="success", trial_id="a"),
                                       Trial(level=3, outcome="success", trial_id="b"),
                                       Trial(level=1, outcome="omission", trial_id="c")])
        assert [t.verdict for t in posted.trials] == ["counted", "off_level", "not_counted"]
        assert [t.trial_id for t in posted.not_counted()] == ["b", "c"]
        warned = [r for r in caplog.records if r.levelno == logging.WARNING]
        assert [r.trial_id for r in warned] == ["b"]
        assert "delivered level 3, assigned level 1" in warned[0].getMessage()


def test_many_off_level_trials_in_a_row_raise_and_a_counted_one_resets_the_run(server):
    with TeachdClient(server.url, server.key, max_refusals=3) as c:
        s = sid()
        c.put_student(s, 4, "adaptive", seed=1)
        c.post_trials(s, [Trial(level=2, outcome="success") for _ in range(2)])
        c.post_trials(s, [Trial(level=1, outcome="success")])  # counted: the run starts again
        c.post_trials(s, [Trial(level=2, outcome="success") for _ in range(2)])
        with pytest.raises(RefusedInARow) as caught:
            c.post_trials(s, [Trial(level=2, outcome="success", trial_id="last")])
        assert caught.value.count == 3 and "trial last: delivered level 2, assigned level 1" in str(caught.value)
        assert caught.value.posted.accepted == 1  # stored all the same: the answer is in the exception
        assert c.get_student(s).trial_count == 6


def test_trial_ids_reused_are_conflicts_then_refused_in_a_row(server):
    with TeachdClient(server.url, server.key, max_refusals=4) as c:
        s = sid()
        c.put_student(s, 4, "adaptive", seed=1)
        c.post_trials(s, [Trial(level=1, outcome="success", trial_id=f"t{i}") for i in range(3)])
        redo = [Trial(level=1, outcome="failure", trial_id=f"t{i}") for i in range(3)]  # another run's outcomes
        with pytest.raises(Conflict) as first:
            c.post_trials(s, redo)
        assert first.value.code == "trial-id-reused"
        with pytest.raises(RefusedInARow) as caught:
            c.post_trials(s, redo)
        assert caught.value.count == 6 and caught.value.posted is None and "new student id" in str(caught.value)


def test_the_clients_fill_in_the_verdicts_of_a_pending_decision():
    with local_server(env={"TEACHD_DECISION_WAIT_S": "0.01"}) as slow, TeachdClient(slow.url, slow.key) as c:
        c.put_student("p1", 5, SLOW, seed=1)
        at_once = c.post_trials("p1", [Trial(level=1, outcome="success") for _ in range(3)], wait_pending_s=0)
        assert at_once.decision_pending and [t.verdict for t in at_once.trials] == [None] * 3
        waited = c.get_assignment("p1", wait_s=30)
        trials = [Trial(level=waited.level, outcome="success"), Trial(level=waited.level + 1, outcome="failure"),
                  Trial(level=waited.level, outcome="success")]
        posted = c.post_trials("p1", trials)  # waits for the decision, then reads the verdicts
        assert not posted.decision_pending and posted.counted == 2
        assert [t.verdict for t in posted.trials] == ["counted", "off_level", "counted"]
        assert "not counted" in posted.trials[1].reason

        async def run():
            async with AsyncTeachdClient(slow.url, slow.key) as a:
                await a.put_student("p2", 5, SLOW, seed=2)
                return await a.post_trials("p2", [Trial(level=1, outcome="success") for _ in range(3)])
        answer = asyncio.run(run())
        assert not answer.decision_pending and [t.verdict for t in answer.trials] == ["counted"] * 3


def test_the_rig_counts_trials_not_counted_and_stops_after_many_in_a_row(server, tmp_path):
    client = TeachdClient(server.url, server.key, retry=RIG_RETRY, max_refusals=4)
    config = SubjectConfig.discrete(4, teacher="incremental", seed=7)
    subject = sid()
    with Rig(client, Spool(tmp_path / "spool.sqlite"), config, options=RecordOptions()) as rig:
        assert rig.start(subject).level == 1

        def report(i: int, level: int, outcome: str = "correct"):
            return rig.report({"subject_id": subject, "session_id": "d1", "trial_index": i, "outcome": outcome,
                               "level": level})
        report(0, 1)
        report(1, 2)
        report(2, 1)  # counted: the run starts again
        report(3, 1, "no response")
        assert rig.not_counted == {"off_level": 1, "not_counted": 1}
        for i in range(4, 6):
            report(i, 3)
        for i in range(6, 26):  # a mouse that stopped responding: not counted, but not the rig's mistake
            report(i, 1, "omission")
        report(26, 3)
        with pytest.raises(RigError, match=r"4 trials in a row.*delivered level 3, assigned level 1.*override"):
            report(27, 3)
        assert rig.not_counted == {"off_level": 5, "not_counted": 21}
        assert rig.spool.counts()["pending"] == 0  # the trials are stored: none is sent again
    with TeachdClient(server.url, server.key) as c:
        assert c.get_student(subject).trial_count == 28


def test_the_rig_and_the_api_take_the_same_outcome_words():
    for word in OUTCOME_ALIASES:
        for sent in (word, word.upper(), f" {word.replace('_', ' ')} "):
            trial = parse_record({"subject_id": "m", "session_id": "s", "trial_index": 0, "level": 1,
                                  "outcome": sent})
            assert trial.outcome == outcome_word(word), sent
    for sent in (True, False, 1, 0):
        trial = parse_record({"subject_id": "m", "session_id": "s", "trial_index": 0, "level": 1, "outcome": sent})
        assert trial.outcome == outcome_word(sent)


def test_run_ids_are_unique_by_default():
    from clients.ppo_tracker.callback import TeacherCallback

    class Idle:
        failed = None
    ids = {TeacherCallback(Idle()).run_id for _ in range(50)} | {new_run_id() for _ in range(50)}
    assert len(ids) == 100
    assert TeacherCallback(Idle(), run_id="mine").run_id == "mine"
