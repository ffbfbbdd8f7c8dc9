"""The fixed teacher: the stated schedule followed to the counted trial, refused with the field named when it
cannot be, and replayed exactly."""

from __future__ import annotations

import random

import pytest

from server.teaching.curriculum import DiscreteCurriculum
from server.teaching.engine import (
    ConfigError,
    Engine,
    Override,
    StudentConfig,
    TeacherSpec,
    TrialObservation,
    resolve_config,
)


def engine(schedule, levels: int = 5, decide_every: int = 1, **extra) -> Engine:
    config = StudentConfig(curriculum=DiscreteCurriculum(levels=levels),
                           teacher=TeacherSpec(name="fixed", params={"schedule": schedule}),
                           decide_every=decide_every, seed=3, **extra)
    return Engine(resolve_config(config))


def run(e: Engine, n: int, seed: int = 0, noise: bool = True):
    """``n`` trials at the assigned level, some of them omissions (not counted) or off level (not counted), and
    the level each ran at, with its verdict."""
    rng = random.Random(seed)
    _, state = e.start()
    ran = []
    trials = []
    for _ in range(n):
        level = state["level"]
        r = rng.random()
        if noise and r < 0.1:
            trial = TrialObservation(level, "omission")
        elif noise and r < 0.2:
            trial = TrialObservation(level % 5 + 1, "success")  # a rig that ran another level
        else:
            trial = TrialObservation(level, rng.choice(["success", "failure"]))
        observed = e.observe(state, [trial])
        state = observed.state
        ran.append((trial.level, observed.verdicts[0].verdict))
        trials.append(trial)
    return ran, trials, state


@pytest.mark.parametrize("decide_every", [1, 3, 50])
def test_the_schedule_is_followed_to_the_counted_trial(decide_every):
    e = engine([[1, 150], [2, 300], [4, None]], decide_every=decide_every)
    ran, _, state = run(e, 900)
    counted = [level for level, verdict in ran if verdict == "counted"]
    assert len(counted) > 600
    assert counted[:150] == [1] * 150
    assert counted[150:450] == [2] * 300
    assert set(counted[450:]) == {4}
    assert not state["graduated"]  # the schedule, not the student, ends training


def test_trials_that_do_not_count_do_not_advance_the_schedule():
    e = engine([[1, 3], [2, None]])
    _, state = e.start()
    observed = e.observe(state, [TrialObservation(1, "omission"), TrialObservation(2, "success"),
                                 TrialObservation(1, "abort"), TrialObservation(1, "failure"),
                                 TrialObservation(1, "success")])
    assert [v.verdict for v in observed.verdicts] == ["not_counted", "off_level", "not_counted", "counted",
                                                      "counted"]
    assert observed.state["level"] == 1
    observed = e.observe(observed.state, [TrialObservation(1, "failure")])
    assert observed.state["level"] == 2


def test_every_decision_says_where_in_the_schedule_and_why():
    e = engine([[2, 4], [1, None]], decide_every=2)
    first, state = e.start()
    assert first.level == 2
    observed = e.observe(state, [TrialObservation(2, "success")] * 4 + [TrialObservation(1, "failure")] * 2)
    assert [(d.action, d.level) for d in observed.decisions] == [("stay", 2), ("decrement", 1), ("stay", 1)]
    assert observed.decisions[0].estimate == {"step": 1, "trials_in_step": 2, "step_trials": 4,
                                              "rule": "schedule step 1 of 2: level 2 for 4 counted trials (2 done)"}
    assert observed.decisions[1].estimate["rule"] == "schedule step 2 of 2: level 1 until the end"
    assert observed.decisions[2].estimate["step_trials"] is None


def test_replay_gives_the_same_decisions_and_state():
    e = engine([[1, 30], [3, 60], [5, None]], decide_every=3)
    _, state = e.start()
    rng = random.Random(5)
    trials, live = [], []
    for i in range(200):
        trial = TrialObservation(state["level"], rng.choice(["success", "failure", "omission"]))
        observed = e.observe(state, [trial])
        live.extend(observed.decisions)
        state = observed.state
        trials.append(trial)
        if i == 120:
            decision, state = e.override(state, 3, "trainer")
            live.append(decision)
    decisions, _, replayed = e.replay(trials, [Override(trial_count=121, level=3, reason="trainer")])
    assert decisions[1:] == live
    assert replayed == state


def test_an_override_continues_from_the_first_step_at_that_level():
    e = engine([[1, 5], [2, 5], [3, 5], [2, 5], [4, None]])
    _, state = e.start()
    _, state = e.override(state, 2, "trainer")
    levels = []
    for _ in range(20):
        state = e.observe(state, [TrialObservation(state["level"], "success")]).state
        levels.append(state["level"])
    assert levels == [2] * 4 + [3] * 5 + [2] * 5 + [4] * 6
    # A level the schedule never runs: one block there, then the first step above it.
    e = engine([[1, 5], [4, None]])
    _, state = e.start()
    _, state = e.override(state, 2, "trainer")
    assert state["level"] == 2
    assert e.observe(state, [TrialObservation(2, "success")]).state["level"] == 4


@pytest.mark.parametrize(("schedule", "message"), [
    ([], r"teacher\.params\.schedule: give the schedule"),
    ([[1, 201], [2, 300]], r"schedule\[1\]: the last step runs until the end: write \[2, null\]"),
    ([[1, None], [2, None]], r"schedule\[0\]: only the last step runs until the end"),
    ([[1, 201], [6, None]], r"schedule\[1\]: level 6 is outside the curriculum's levels 1\.\.5"),
    ([[1, 201], [2, 301], [3, None]], r"schedule\[1\]: 301 trials is not a whole number of blocks of "
                                      r"decide_every 3"),
    ([[0, 10], [2, None]], r"teacher\.params: schedule\.0\.0"),
    ([[1, 0], [2, None]], r"teacher\.params: schedule\.0\.1"),
    ([[1, "200"], [2, None]], r"teacher\.params: schedule\.0\.1"),
    ([[1, 200, 3], [2, None]], r"teacher\.params: schedule\.0"),
])
def test_a_schedule_that_cannot_be_followed_is_refused_by_name(schedule, message):
    with pytest.raises(ConfigError, match=message):
        engine(schedule, decide_every=3)


def test_the_fixed_teacher_runs_discrete_curricula_only():
    from server.teaching.curriculum import ContinuousCurriculum
    config = StudentConfig(curriculum=ContinuousCurriculum(high=1.0, resolution=0.1),
                           teacher=TeacherSpec(name="fixed", params={"schedule": [[1, None]]}), seed=1)
    with pytest.raises(ConfigError, match="discrete"):
        resolve_config(config)
