"""The engine's rules (server.teaching.engine): blocks, counting, delivered level, overrides, block ends,
replay; and the curriculum's grid arithmetic it maps trials and overrides with."""

import json
import math
import random
import re

import pytest

from server.teaching.config import ConfigError, StudentConfig, resolve_config
from server.teaching.curriculum import ContinuousCurriculum, DiscreteCurriculum, Purpose
from server.teaching.engine import Engine, StateError
from server.teaching.records import BLOCK_END, Override, TrialObservation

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
        s, trials, decisions = r.state, [*trials, t], decisions + r.decisions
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


def test_a_trial_flagged_block_end_decides_right_after_it():
    e = engine()  # decide_every 3
    _, s = e.start()
    r = e.observe(s, [T(1, "success"), T(1, "success", block_end=True), T(1, "failure")])
    assert [(d.trial_count, d.reason) for d in r.decisions] == [(2, BLOCK_END)]
    level = r.decisions[0].level
    # The trial after it met the new assignment and starts the next block.
    assert [v.assigned_level for v in r.verdicts] == [1, 1, level]
    assert r.state["pending"] == ([0] if level == 1 else []) and r.state["trial_count"] == 3
    # The same as observing up to the flag, ending the block, and observing the rest.
    _, s2 = e.start()
    a = e.observe(s2, [T(1, "success"), T(1, "success")])
    d, s2 = e.end_block(a.state)
    b = e.observe(s2, [T(1, "failure")])
    assert r.decisions == [d, *b.decisions] and r.verdicts == a.verdicts + b.verdicts
    assert json.dumps(r.state) == json.dumps(b.state)


def test_a_flagged_block_end_with_nothing_pending_decides_nothing():
    e = engine()
    _, s = e.start()
    r = e.observe(s, [T(1, "omission", block_end=True), T(2, "success", block_end=True)])
    assert r.decisions == [] and r.state["pending"] == []  # not counted, off level: nothing pending
    # A flag on the trial that completes a block: the block's decision only.
    r = e.observe(s, [T(1, "success"), T(1, "success"), T(1, "success", block_end=True)], block_end=True)
    assert [(d.trial_count, d.reason) for d in r.decisions] == [(3, None)]


def test_an_off_level_trial_flagged_block_end_decides_on_what_is_pending():
    e = engine()
    _, s = e.start()
    r = e.observe(s, [T(1, "success"), T(4, "failure", block_end=True)])
    assert [v.verdict for v in r.verdicts] == ["counted", "off_level"]
    assert [(d.trial_count, d.reason) for d in r.decisions] == [(2, BLOCK_END)]


@pytest.mark.parametrize("teacher", ["incremental-beta", "adaptive"])
def test_replay_is_the_same_whether_block_ends_are_positions_or_flags(teacher):
    e = engine(teacher)
    rng = random.Random(11)
    _, s = e.start()
    trials, overrides = [], []
    for i in range(80):
        level = s["level"] if rng.random() < 0.85 else 1
        trials.append(T(level, rng.choice(["success", "failure", "omission"])))
        s = e.observe(s, trials[-1:]).state
        if i in (30, 55):
            overrides.append(Override(i + 1, 2, "x"))
            _, s = e.override(s, 2, "x")
    ends = [*rng.sample(range(1, len(trials) + 1), 15), 30, 31, 56]  # some at an override's position
    flagged = [T(t.level, t.outcome, block_end=k + 1 in ends) for k, t in enumerate(trials)]
    by_position = e.replay(trials, overrides, ends)
    assert any(d.reason == BLOCK_END for d in by_position[0])
    by_flag = e.replay(flagged, overrides)
    assert by_flag[0] == by_position[0] and by_flag[1] == by_position[1]
    assert json.dumps(by_flag[2]) == json.dumps(by_position[2])
    both = e.replay(flagged, overrides, ends)
    assert both[0] == by_position[0] and json.dumps(both[2]) == json.dumps(by_position[2])
    # And the live run with flags, in batches of any size, is that history too.
    _, live = e.start()
    decisions, position = [], 0
    for o in [*overrides, Override(len(trials), 0)]:
        while position < o.trial_count:
            step = rng.randint(1, 9)
            r = e.observe(live, flagged[position:min(o.trial_count, position + step)])
            live, decisions, position = r.state, decisions + r.decisions, min(o.trial_count, position + step)
        if o.level:
            d, live = e.override(live, o.level, o.reason)
            decisions.append(d)
    assert decisions == by_position[0][1:] and json.dumps(live) == json.dumps(by_position[2])


DISCRETE = DiscreteCurriculum(levels=5)
CONTINUOUS = ContinuousCurriculum(high=3, resolution=0.01, increment=1)  # grid levels 1..300


def test_a_curriculum_is_a_grid_of_levels():
    assert DISCRETE.size == 5 and CONTINUOUS.size == CONTINUOUS.steps == 300
    assert CONTINUOUS.difficulty_of(100) == pytest.approx(1.0)
    assert CONTINUOUS.difficulty_of(300) == pytest.approx(3.0)


def test_a_discrete_curriculum_takes_levels_in_range_only():
    assert [DISCRETE.grid_level(k, None) for k in (1, 5)] == [1, 5]
    for bad in (0, 6, -1):
        with pytest.raises(ValueError, match=rf"^level: {bad} is outside this student's levels 1\.\.5$"):
            DISCRETE.grid_level(bad, None)
    with pytest.raises(ValueError, match=r"^difficulty: this student's curriculum is discrete: "
                       r"set level \(1\.\.5\), not difficulty$"):
        DISCRETE.grid_level(2, 0.5)
    with pytest.raises(ValueError, match="discrete: report level"):
        DISCRETE.grid_level(None, math.nan, Purpose.REPORT)
    with pytest.raises(ValueError, match=r"^give level or difficulty "
                       r"\(the level or the difficulty to report\)$"):
        DISCRETE.grid_level(None, None, Purpose.REPORT)


@pytest.mark.parametrize("level, difficulty, grid", [
    (None, 1.0, 100), (None, 0.996, 100), (None, 1.004, 100), (100, 1.0001, 100),  # nearest grid point
    (None, 0.006, 1), (None, 3.004, 300),  # within half a grid step of (low, high]
    (300, None, 300), (7, None, 7),
])
def test_a_continuous_curriculum_maps_a_difficulty_to_its_nearest_grid_level(level, difficulty, grid):
    assert CONTINUOUS.grid_level(level, difficulty) == grid
    assert CONTINUOUS.grid_level(level, difficulty, Purpose.REPORT) == grid


@pytest.mark.parametrize("difficulty", [0.005, 0.004, 0.0, -1.0, 3.006, 4.0, 1e308, -1e308,
                                        math.inf, -math.inf, math.nan])
def test_a_continuous_difficulty_outside_the_range_is_refused_saying_what_to_send(difficulty):
    shown = f"{difficulty:g}"
    with pytest.raises(ValueError, match=rf"^difficulty: {re.escape(shown)} is outside this student's range "
                       r"\(0, 3\] \(grid step 0\.01\): set a difficulty within it$"):
        CONTINUOUS.grid_level(None, difficulty)
    with pytest.raises(ValueError, match=r"is outside .*: report the difficulty the rig delivered$"):
        CONTINUOUS.grid_level(None, difficulty, Purpose.REPORT)
    with pytest.raises(ValueError, match="is outside"):  # the range is checked before any level given with it
        CONTINUOUS.grid_level(5, difficulty)


def test_a_continuous_level_and_difficulty_that_disagree_are_refused():
    with pytest.raises(ValueError, match=r"^level 99 and difficulty 1 \(grid level 100\) disagree: send the "
                       "difficulty alone, or a level and difficulty of the same grid point$"):
        CONTINUOUS.grid_level(99, 1.0)
    with pytest.raises(ValueError, match=r"^level: 301 is outside this student's levels 1\.\.300$"):
        CONTINUOUS.grid_level(301, None)
    with pytest.raises(ValueError, match="the level or the difficulty to set"):
        CONTINUOUS.grid_level(None, None)


def test_the_engine_maps_trials_and_overrides_with_its_curriculum():
    e = Engine(resolve_config(StudentConfig.model_validate(
        {"curriculum": CONTINUOUS.model_dump(), "teacher": {"name": "adaptive-cont"}, "seed": 5})))
    assert e.trial_level(None, 1.0) == e.grid_level(None, 1.0) == 100
    with pytest.raises(ValueError, match="report the difficulty the rig delivered"):
        e.trial_level(None, 3.2)
    with pytest.raises(ValueError, match="set a difficulty within it"):
        e.grid_level(None, 3.2)
    with pytest.raises(ValueError, match="discrete: report level"):
        engine().trial_level(1, 0.5)
    with pytest.raises(ValueError, match="discrete: set level"):
        engine().grid_level(None, 0.5)
    first, _ = e.start()
    assert first.difficulty == pytest.approx(CONTINUOUS.difficulty_of(first.level))
