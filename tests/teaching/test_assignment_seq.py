"""The engine's rule 7: a trial judged against the assignment it ran under (``judging``)."""

from __future__ import annotations

import random

import pytest

from server.teaching.config import StudentConfig, resolve_config
from server.teaching.engine import Engine
from server.teaching.judging import MAX_BLOCK
from server.teaching.records import DecisionRecord, Override, TrialObservation

S, F = "success", "failure"


def engine(teacher: str = "incremental", decide_every: int = 3, levels: int = 5, **params) -> Engine:
    return Engine(resolve_config(StudentConfig(
        curriculum={"kind": "discrete", "levels": levels}, teacher={"name": teacher, "params": params},
        decide_every=decide_every, seed=7)))


def t(level: int, seq: int | None, outcome: str = S, block_end: bool = False) -> TrialObservation:
    return TrialObservation(level, outcome, block_end, assignment_seq=seq)


def feed(e: Engine, state, chunks):
    """Observe chunk after chunk as separate posts; the decisions in force (a reopened one replaced) and the
    superseded ones."""
    current: list[DecisionRecord] = []
    superseded: list[DecisionRecord] = []
    verdicts = []
    for chunk in chunks:
        result = e.observe(state, chunk)
        if result.reopened is not None:
            superseded += [d for d in current if d.seq >= result.reopened]
            current = [d for d in current if d.seq < result.reopened]
        current += result.decisions
        verdicts += result.verdicts
        state = result.state
    return current, superseded, verdicts, state


def test_a_lockstep_client_that_tags_its_trials_gets_the_same_decisions_as_one_that_does_not():
    e = engine("adaptive")
    rnd = random.Random(3)
    outcomes = [S if rnd.random() < 0.7 else F for _ in range(60)]
    _, plain = e.start()
    _, tagged = e.start()
    for o in outcomes:
        a = e.observe(plain, [TrialObservation(plain["level"], o)])
        b = e.observe(tagged, [t(tagged["level"], tagged["seq"], o)])
        assert [d.as_dict() for d in a.decisions] == [d.as_dict() for d in b.decisions]
        assert [v.verdict for v in a.verdicts] == [v.verdict for v in b.verdicts] == ["counted"]
        plain, tagged = a.state, b.state
        assert b.reopened is None
    assert "named" not in plain and "named" in tagged


def test_a_post_of_trials_run_at_one_assignment_is_one_block_and_one_decision():
    e = engine(tau=0.4)
    _, state = e.start()
    result = e.observe(state, [t(1, 0)] * 32)
    assert [v.verdict for v in result.verdicts] == ["counted"] * 32
    assert [(d.seq, d.action, d.trial_count) for d in result.decisions] == [(1, "increment", 32)]
    assert result.state["provisional"]["pending"] == [1] * 32


def test_a_session_posted_in_parts_ends_in_one_decision_on_all_of_it_whatever_the_parts():
    e = engine("adaptive", levels=6)
    rnd = random.Random(11)
    session = [t(1, 0, S if rnd.random() < 0.8 else F) for _ in range(50)]
    _, start = e.start()
    whole, _, _, whole_state = feed(e, start, [session])
    assert len(whole) == 1 and whole[0].trial_count == 50
    for seed in range(5):
        cuts = sorted(random.Random(seed).sample(range(1, 50), 6))
        chunks = [session[a:b] for a, b in zip([0, *cuts], [*cuts, 50], strict=True)]
        current, superseded, verdicts, state = feed(e, start, chunks)
        assert [d.as_dict() for d in current] == [d.as_dict() for d in whole]
        # The same state, but for the levels the earlier versions named (a client was told of them).
        assert {**state, "named": None} == {**whole_state, "named": None}
        assert all(v.verdict == "counted" for v in verdicts)
        assert all(d.seq == 1 for d in superseded)  # every earlier version was the same provisional decision
        # Replay, told where the superseded versions were made, agrees exactly.
        decisions, replayed_verdicts, replayed = e.replay(session, settles=[d.trial_count for d in superseded])
        assert [d.as_dict() for d in decisions[1:]] == [d.as_dict() for d in current] and replayed == state
        assert replayed_verdicts == verdicts
    decisions, _, state = e.replay(session)
    assert [d.as_dict() for d in decisions[1:]] == [d.as_dict() for d in whole] and state == whole_state


def test_a_decision_is_firm_once_a_trial_ran_under_it_and_later_trials_of_the_old_assignment_are_evidence():
    e = engine(tau=0.4)
    _, state = e.start()
    state = e.observe(state, [t(1, 0)] * 3).state  # increment to 2, provisional
    state = e.observe(state, [t(2, 1)]).state  # run under it: firm
    assert "provisional" not in state
    result = e.observe(state, [t(1, 0, F), t(1, 0, S)])
    assert result.reopened is None and result.decisions == []
    assert [v.verdict for v in result.verdicts] == ["late", "late"]
    assert [v.assigned_level for v in result.verdicts] == [1, 1]
    assert result.state["stale"] == [[1, [0, 1]]]
    after = e.observe(result.state, [t(2, 1)] * 2)
    assert len(after.decisions) == 1 and after.state["stale"] == []


def test_the_evidence_of_an_earlier_assignment_reaches_the_estimator():
    e = engine("adaptive", levels=6)
    _, start = e.start()
    base = e.observe(start, [t(1, 0)] * 3).state
    base = e.observe(base, [t(base["level"], base["seq"])]).state
    with_evidence = e.observe(base, [t(1, 0, F)] * 5 + [t(base["level"], base["seq"])] * 2)
    without = e.observe(base, [t(base["level"], base["seq"])] * 2)
    assert with_evidence.decisions[0].estimate != without.decisions[0].estimate


def test_a_planner_takes_evidence_of_an_earlier_assignment_into_its_belief():
    e = engine("pomcp", levels=4, simulations=200)
    _, start = e.start()
    base = e.observe(start, [t(1, 0)] * 3).state
    base = e.observe(base, [t(base["level"], base["seq"])]).state
    level, seq = base["level"], base["seq"]
    with_evidence = e.observe(base, [t(1, 0, S)] * 6 + [t(level, seq)] * 2).state
    without = e.observe(base, [t(level, seq)] * 2).state
    assert with_evidence["teacher"] != without["teacher"]


def test_a_level_the_assignment_never_named_is_off_level_and_so_is_an_assignment_not_given_yet():
    e = engine(tau=0.4)
    _, state = e.start()
    result = e.observe(state, [t(3, 0), t(1, 5), t(1, 0)])
    assert [v.verdict for v in result.verdicts] == ["off_level", "off_level", "counted"]


def test_an_override_is_never_reopened_and_the_backlog_of_the_assignment_before_it_is_evidence():
    e = engine(tau=0.4)
    _, state = e.start()
    state = e.observe(state, [t(1, 0)] * 3).state  # seq 1: level 2, provisional
    decision, state = e.override(state, 4, "trainer")
    assert "provisional" not in state and decision.seq == 2
    result = e.observe(state, [t(1, 0)] * 4)
    assert result.reopened is None and result.decisions == [] and result.state["level"] == 4
    assert [v.verdict for v in result.verdicts] == ["late"] * 4
    _, verdicts, replayed = e.replay([t(1, 0)] * 3 + [t(1, 0)] * 4, [Override(3, 4, "trainer")])
    assert replayed == result.state and [v.verdict for v in verdicts][-4:] == ["late"] * 4


def test_a_reopened_decision_keeps_its_seq_and_a_trial_run_under_its_earlier_version_is_evidence():
    e = engine(tau=0.4)
    _, state = e.start()
    first = e.observe(state, [t(1, 0)] * 3)
    assert [(d.seq, d.level) for d in first.decisions] == [(1, 2)]
    again = e.observe(first.state, [t(1, 0, F)] * 6)  # the same assignment's failures: decided again
    assert again.reopened == 1 and [(d.seq, d.trial_count) for d in again.decisions] == [(1, 9)]
    level = again.state["level"]
    assert level == 1  # 3 of 9 is below tau
    result = e.observe(again.state, [t(2, 1), t(1, 1)])  # run under seq 1 at its first level, then its second
    assert [v.verdict for v in result.verdicts] == ["late", "counted"]


def test_blocks_grow_by_reopening_only_to_max_block():
    e = engine(tau=0.99)
    _, state = e.start()
    result = e.observe(state, [t(1, 0)] * (MAX_BLOCK + 5))
    assert [v.verdict for v in result.verdicts].count("counted") == MAX_BLOCK
    assert result.decisions[0].trial_count == MAX_BLOCK


@pytest.mark.parametrize("teacher", ["incremental", "adaptive", "random", "final", "matiisen-online"])
def test_every_teacher_judges_a_backlog_under_an_earlier_assignment_without_losing_it(teacher):
    e = engine(teacher)
    _, state = e.start()
    first = state["level"]
    state = e.observe(state, [t(first, 0)] * 3).state
    state = e.observe(state, [t(state["level"], state["seq"])]).state  # firm
    result = e.observe(state, [t(first, 0)] * 10)
    assert all(v.verdict == "late" for v in result.verdicts)


def teach_locally(e: Engine, state, outcomes, base_seq: int):
    """A rig's own engine from ``state`` (the daemon's, at decision ``base_seq``): one trial per call, each run at
    the level in force; the trials as the rig posts them later (local flags, and the decision after each)."""
    posted = []
    for o in outcomes:
        seq, level = state["seq"], state["level"]
        result = e.observe(state, [TrialObservation(level, o, assignment_seq=seq)])
        decided = result.decisions[-1] if result.decisions else None
        posted.append(TrialObservation(level, o, assignment_seq=seq, assignment_local=seq > base_seq,
                                       local_decision=(decided.seq, decided.level) if decided else None))
        state = result.state
    return posted, state


def test_a_backlog_taught_by_the_rigs_own_engine_gets_the_same_decisions_marked_as_made_at_the_rig():
    e = engine("adaptive", levels=6)
    _, state = e.start()
    state = e.observe(state, [t(1, 0)] * 3).state  # the daemon's decision 1, which the rig took offline
    rnd = random.Random(4)
    outcomes = [S if rnd.random() < 0.85 else F for _ in range(60)]
    posted, local = teach_locally(e, state, outcomes, base_seq=state["seq"])
    assert local["seq"] > state["seq"] + 2  # the rig's engine moved on by itself
    for size in (60, 7):  # the backlog in one post, or in posts of 7
        current, _, verdicts, daemon = feed(e, state, [posted[i:i + size] for i in range(0, 60, size)])
        assert [(d.seq, d.level, d.action) for d in current] == [
            (d.seq, d.level, d.action) for d in e.replay([t(1, 0)] * 3 + posted)[0][2:]]
        assert all(d.reason == "decided at the rig" for d in current)
        assert {v.verdict for v in verdicts} == {"counted"}
        assert daemon["seq"] == local["seq"] and daemon["level"] == local["level"]


def test_a_trainers_override_during_the_outage_stands_and_the_rigs_trials_are_evidence():
    e = engine("adaptive", levels=6)
    _, state = e.start()
    state = e.observe(state, [t(1, 0)] * 3).state
    rnd = random.Random(5)
    posted, _ = teach_locally(e, state, [S if rnd.random() < 0.85 else F for _ in range(40)], state["seq"])
    _, daemon = e.override(state, 5, "moved by hand")
    result = e.observe(daemon, posted)
    assert result.state["level"] == 5 and not any(d.reason == "decided at the rig" for d in result.decisions)
    assert "off_level" not in {v.verdict for v in result.verdicts}
    assert [v.verdict for v in result.verdicts].count("late") >= 30
