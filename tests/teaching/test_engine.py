"""The engine's rules (server.teaching.engine): blocks, counting, delivered level, overrides, replay."""

import json
import random

import pytest

from server.teaching.engine import (
    BLOCK_END,
    ConfigError,
    Engine,
    Override,
    StateError,
    StudentConfig,
    TrialObservation,
    resolve_config,
)

T = TrialObservation


def engine(teacher="adaptive", **kw) -> Engine:
    body = {"curriculum": {"kind": "discrete", "levels": 5}, "teacher": {"name": teacher}, "seed": 1, **kw}
    return Engine(resolve_config(StudentConfig.model_validate(body)))


def test_blocks_do_not_depend_on_how_trials_are_grouped():
    e = engine()
    rng = random.Random(0)
    trials = [T(1, rng.choice(["success", "failure"])) for _ in range(20)]
    _, one = e.start()
    decisions_one = []
    for t in trials:
        r = e.observe(one, [t])
        one, decisions_one = r.state, decisions_one + r.decisions
    _, batched = e.start()
    r1 = e.observe(batched, trials[:7])
    r2 = e.observe(r1.state, trials[7:])
    assert decisions_one == r1.decisions + r2.decisions
    assert json.dumps(one) == json.dumps(r2.state)


def test_off_level_trials_are_recorded_not_counted():
    e = engine()
    _, s = e.start()
    r = e.observe(s, [T(1, "success"), T(3, "success"), T(1, "success")])
    assert [v.verdict for v in r.verdicts] == ["counted", "off_level", "counted"]
    assert r.state["pending"] == [1, 1] and r.state["trial_count"] == 3 and not r.decisions


@pytest.mark.parametrize("count_omission,count_abort,pending", [(False, False, []), (True, False, [0]),
                                                                 (True, True, [0, 0])])
def test_omissions_and_aborts_count_as_failures_only_when_configured(count_omission, count_abort, pending):
    e = engine(count_omission=count_omission, count_abort=count_abort)
    _, s = e.start()
    assert e.observe(s, [T(1, "omission"), T(1, "abort")]).state["pending"] == pending


def test_a_decision_every_block_and_trials_after_it_meet_the_new_level():
    e = engine("final", decide_every=2)
    _, s = e.start()
    assert s["level"] == 5
    r = e.observe(s, [T(5, "success")] * 5)
    assert [d.trial_count for d in r.decisions] == [2, 4] and r.state["pending"] == [1]
    assert [d.seq for d in r.decisions] == [1, 2]


def test_override_drops_pending_outcomes_and_is_a_decision():
    e = engine()
    _, s = e.start()
    s = e.observe(s, [T(1, "success"), T(1, "success")]).state
    d, s = e.override(s, 4, "trainer")
    assert (d.action, d.level, d.previous_level, d.reason, d.trial_count) == ("override", 4, 1, "trainer", 2)
    assert s["pending"] == [] and s["level"] == 4
    with pytest.raises(ValueError, match="outside"):
        e.override(s, 6, "no such level")


def test_replay_reproduces_every_decision_and_the_state():
    e = engine("incremental-beta")
    rng = random.Random(3)
    _, s = e.start()
    trials, overrides, decisions = [], [], []
    for i in range(60):
        t = T(s["level"] if rng.random() < 0.9 else 1, rng.choice(["success", "success", "failure", "omission"]))
        r = e.observe(s, [t], block_end=i % 7 == 3)
        s, trials, decisions = r.state, trials + [t], decisions + r.decisions
        if i in (20, 21):
            d, s = e.override(s, 3, "x")
            overrides.append(Override(s["trial_count"], 3, "x"))
            decisions.append(d)
    ends = [d.trial_count for d in decisions if d.reason == BLOCK_END]
    assert len(ends) >= 3  # some block ends found outcomes pending, and decided
    replayed, _, state = e.replay(trials, overrides, ends)
    assert replayed[1:] == decisions and json.dumps(state) == json.dumps(s)
    assert e.replay(trials, overrides)[0][1:] != decisions  # without them it is another history


def test_a_block_end_decides_at_once_on_what_is_pending():
    e = engine()  # decide_every 3
    _, s = e.start()
    r = e.observe(s, [T(1, "success"), T(1, "success")], block_end=True)
    assert [(d.trial_count, d.reason) for d in r.decisions] == [(2, BLOCK_END)] and r.state["pending"] == []
    # Nothing pending (the block of 3 just decided): a block end adds no decision.
    r = e.observe(r.state, [T(r.state["level"], "success")] * 3, block_end=True)
    assert [(d.trial_count, d.reason) for d in r.decisions] == [(5, None)]


def test_configs_resolve_every_default_once():
    c = resolve_config(StudentConfig.model_validate({"curriculum": {"kind": "discrete", "levels": 3},
                                                     "teacher": {"name": "incremental-particle"}, "seed": 2}))
    assert c.estimator.name == "particle" and c.estimator.params["n_particles"] == 1000
    assert resolve_config(c) == c


@pytest.mark.parametrize("teacher,estimator,match", [
    ({"name": "nope"}, None, "teacher.name: unknown teacher"),
    ({"name": "adaptive", "params": {"splits": [0.8]}}, None, "teacher.params: splits"),
    ({"name": "random"}, {"name": "ema"}, "takes no estimator"),
    ({"name": "adaptive"}, {"name": "ema", "params": {"discount": 3}}, "estimator.params: discount"),
    ({"name": "adaptive-cont"}, None, "continuous curricula"),
])
def test_bad_configs_are_refused_naming_the_field(teacher, estimator, match):
    with pytest.raises(ConfigError, match=match):
        resolve_config(StudentConfig.model_validate({"curriculum": {"kind": "discrete", "levels": 3},
                                                     "teacher": teacher, "estimator": estimator, "seed": 0}))


def test_a_state_of_another_format_is_refused_with_what_to_do():
    e = engine()
    with pytest.raises(StateError, match="teachd replay --rebuild"):
        e.observe({"format": 99}, [T(1, "success")])
