"""The engine's rule 5: late outcomes (``count_late``), kept as evidence about the level they ran at."""

from __future__ import annotations

import json

import pytest

from server.store.records import sha256_of
from server.teaching.config import ConfigError, StudentConfig, resolve_config
from server.teaching.engine import Engine
from server.teaching.records import Override, TrialObservation

S, F = "success", "failure"


def engine(teacher: str = "incremental", count_late: bool = True, decide_every: int = 3, levels: int = 5,
           **params) -> Engine:
    return Engine(resolve_config(StudentConfig(
        curriculum={"kind": "discrete", "levels": levels}, teacher={"name": teacher, "params": params},
        decide_every=decide_every, seed=7, count_late=count_late)))


def t(level: int, outcome: str = S, block_end: bool = False) -> TrialObservation:
    return TrialObservation(level, outcome, block_end)


def moved_up(e: Engine):
    """A state just after an increment from level 1 to 2 (incremental with tau 0.4 moves on three successes)."""
    _, state = e.start()
    result = e.observe(state, [t(1)] * 3)
    assert [(d.action, d.level) for d in result.decisions] == [("increment", 2)]
    return result.state


def test_an_outcome_at_the_level_assigned_one_decision_earlier_is_late_and_waits_for_the_next_step():
    e = engine(tau=0.4)
    state = moved_up(e)
    result = e.observe(state, [t(1, F), t(1, S), t(3), t(1, "omission")])
    assert [v.verdict for v in result.verdicts] == ["late", "late", "off_level", "not_counted"]
    assert [v.assigned_level for v in result.verdicts] == [2, 2, 2, 2]
    assert result.decisions == [] and result.state["late"] == [0, 1] and result.state["pending"] == []
    # The next block at level 2 takes them in first and empties the list.
    after = e.observe(result.state, [t(2)] * 3)
    assert len(after.decisions) == 1 and after.state["late"] == []


def test_late_outcomes_are_capped_at_one_block_per_decision_and_older_levels_stay_off_level():
    e = engine(tau=0.4)
    state = moved_up(e)
    result = e.observe(state, [t(1)] * 5)
    assert [v.verdict for v in result.verdicts] == ["late"] * 3 + ["off_level"] * 2
    state = e.observe(result.state, [t(2)] * 3).state  # increment to 3: level 1 is two decisions back
    assert state["level"] == 3
    assert [v.verdict for v in e.observe(state, [t(1), t(2)]).verdicts] == ["off_level", "late"]


def test_no_late_outcomes_after_a_stay_an_override_or_the_first_assignment():
    e = engine(tau=0.99)  # never advances: every decision is a stay
    _, state = e.start()
    assert [v.verdict for v in e.observe(state, [t(2)]).verdicts] == ["off_level"]
    state = e.observe(state, [t(1)] * 3).state
    assert state["last"]["action"] == "stay"
    assert [v.verdict for v in e.observe(state, [t(2)]).verdicts] == ["off_level"]
    up = moved_up(engine(tau=0.4))
    with_late = engine(tau=0.4).observe(up, [t(1)]).state
    _, overridden = engine(tau=0.4).override(with_late, 4)
    assert overridden["late"] == []
    assert [v.verdict for v in engine(tau=0.4).observe(overridden, [t(2)]).verdicts] == ["off_level"]


def test_the_estimator_takes_late_outcomes_in_before_the_block_in_their_order():
    """EMA (Adaptive's estimator): the estimate after the step is the EMA run over the late outcomes, then the
    block, from the estimate before."""
    e = engine("adaptive", leaves=["increment", "increment", "increment", "increment"])  # always moves up
    _, state = e.start()
    state = e.observe(state, [t(1), t(1, F), t(1)]).state
    assert state["level"] == 2
    before = state["teacher"]["fields"]["est.avg"]
    result = e.observe(state, [t(1, F), t(1, F), t(2), t(2), t(2, F)])
    (decision,) = result.decisions
    d = e.teacher.estimator.config.discount
    expected = before
    for x in (0, 0, 1, 1, 0):
        expected = (1 - d) * x + d * expected
    assert decision.estimate["success"] == pytest.approx(expected, abs=1e-12)
    without = engine("adaptive", count_late=False, leaves=["increment"] * 4)
    _, s0 = without.start()
    s0 = without.observe(s0, [t(1), t(1, F), t(1)]).state
    (plain,) = without.observe(s0, [t(1, F), t(1, F), t(2), t(2), t(2, F)]).decisions
    assert plain.estimate["success"] != pytest.approx(expected, abs=1e-6)  # the late failures mattered


def test_the_planner_updates_its_belief_at_the_level_the_late_outcomes_ran_at():
    params = {"simulations": 200, "particles": 200}
    late, plain = engine("pomcp", **params), engine("pomcp", count_late=False, **params)
    states = []
    for e in (late, plain):
        _, state = e.start()
        result = e.observe(state, [t(1)] * 3)
        assert result.decisions[0].action == "increment"
        states.append(e.observe(result.state, [t(1, F)] * 3 + [t(2, F)] * 3))
    with_late, without = states
    assert [v.verdict for v in with_late.verdicts[:3]] == ["late"] * 3
    assert [v.verdict for v in without.verdicts[:3]] == ["off_level"] * 3
    # Three more failures in the belief: a harder student (higher eps) than without them.
    assert with_late.decisions[0].estimate["eps_mean"] > without.decisions[0].estimate["eps_mean"]


@pytest.mark.parametrize("teacher", ["incremental", "adaptive", "pomcp"])
def test_replay_and_any_batching_give_the_same_decisions_and_state(teacher):
    e = engine(teacher, tau=0.4) if teacher == "incremental" else engine(teacher)
    trials, level = [], 1
    _, state = e.start()
    pattern = [S, S, F, S, S, S, F, S]
    for i in range(60):  # a rig that lags one trial behind every move
        trial = t(level if i % 7 else max(1, level - 1), pattern[i % len(pattern)], block_end=i % 11 == 10)
        trials.append(trial)
        result = e.observe(state, [trial])
        state, level = result.state, result.state["level"]
    decisions, verdicts, replayed = e.replay(trials)
    assert json.dumps(replayed) == json.dumps(state)
    halves = e.observe(e.start()[1], trials[:25])
    rest = e.observe(halves.state, trials[25:])
    assert json.dumps(rest.state) == json.dumps(state)
    assert [v.verdict for v in halves.verdicts + rest.verdicts] == [v.verdict for v in verdicts]
    assert "late" in [v.verdict for v in verdicts] or teacher != "incremental"
    assert len(decisions) >= 2
    # An override in the replayed transcript drops the late outcomes waiting.
    _, _, with_override = e.replay(trials, overrides=[Override(trial_count=30, level=1)])
    assert "late" in with_override


def test_a_block_end_with_only_late_outcomes_decides_nothing():
    e = engine(tau=0.4)
    state = moved_up(e)
    result = e.observe(state, [t(1, block_end=True)], block_end=True)
    assert result.decisions == [] and result.state["late"] == [1]
    decision, same = e.end_block(result.state)
    assert decision is None and same == result.state


def test_configs_without_count_late_dump_and_hash_as_before_and_keep_no_late_field():
    cfg = resolve_config(StudentConfig(curriculum={"kind": "discrete", "levels": 5}, teacher={"name": "adaptive"},
                                       seed=1))
    dumped = cfg.model_dump(mode="json")
    assert "count_late" not in dumped
    assert StudentConfig.model_validate(dumped) == cfg and sha256_of(dumped) == sha256_of(
        StudentConfig.model_validate(dumped).model_dump(mode="json"))
    e = Engine(cfg)
    _, state = e.start()
    result = e.observe(state, [t(2), t(1)])
    assert "late" not in result.state and result.verdicts[0].verdict == "off_level"
    on = resolve_config(cfg.model_copy(update={"count_late": True})).model_dump(mode="json")
    assert on["count_late"] is True and sha256_of(on) != sha256_of(dumped)


@pytest.mark.parametrize("teacher", ["random", "final", "matiisen-online"])
def test_a_teacher_with_no_estimate_to_take_late_outcomes_into_is_refused(teacher):
    with pytest.raises(ConfigError, match="count_late"):
        engine(teacher)


def test_an_unknown_outcome_at_the_level_just_left_stays_off_level_as_any_off_level_trial():
    e = engine(tau=0.4)
    state = moved_up(e)
    assert [v.verdict for v in e.observe(state, [t(1, "bogus")]).verdicts] == ["off_level"]
