"""One suite over every teacher: state round-trip, determinism, batch == alone, bad config refused."""

import json

import numpy as np
import pytest

from server.teaching.curriculum import ContinuousCurriculum, DiscreteCurriculum
from server.teaching.teachers import ACTIONS, PRESETS, TEACHERS, make_teacher
from sim.sequence import SequenceStudents

from .conftest import FAST_PARAMS

NAMES = sorted(n for n in [*TEACHERS, *PRESETS] if not getattr(TEACHERS.get(n), "simulation_only", False))
N = 5


def teacher(name):
    return make_teacher(name, FAST_PARAMS.get(name))


def curriculum(t):
    """N levels, or an effective length N on a grid of 0.1 for continuous teachers (50 steps)."""
    if t.curriculum_kind == "continuous":
        return ContinuousCurriculum(high=N, resolution=0.1, increment=1.0)
    return DiscreteCurriculum(levels=N)


def n_levels(t):
    return curriculum(t).steps if t.curriculum_kind == "continuous" else N


def student(t, eps, seeds):
    if t.curriculum_kind == "continuous":
        return SequenceStudents.continuous(np.asarray(eps, dtype=float), N, seeds, resolution=0.1)
    return SequenceStudents(np.asarray(eps, dtype=float), N, seeds)


def drive(t, seed, blocks, roundtrip=False, eps=0.0):
    """Decisions of teacher ``t`` on a simulated student, optionally through JSON every step."""
    student_ = student(t, [eps], np.array([seed]))
    state = t.init(curriculum(t), seed)
    levels = [t.level(state)]
    decisions = []
    for _ in range(blocks):
        out = student_.train(np.array([t.level(state)]))[0]
        d, state = t.step(state, out.tolist())
        if roundtrip:
            state = json.loads(json.dumps(state))
        decisions.append((d.action, d.level, d.graduated))
        levels.append(d.level)
    return decisions, state


@pytest.mark.parametrize("name", NAMES)
def test_decisions_are_well_formed(name):
    t = teacher(name)
    decisions, state = drive(t, seed=1, blocks=40, eps=1.0)
    for action, level, _ in decisions:
        assert action in ACTIONS
        assert 1 <= level <= n_levels(t)
    json.dumps(state)  # plain JSON, no numpy objects


@pytest.mark.parametrize("name", NAMES)
def test_state_round_trips_through_json_without_changing_decisions(name):
    live, live_state = drive(teacher(name), seed=2, blocks=30, eps=-1.0)
    stored, stored_state = drive(teacher(name), seed=2, blocks=30, eps=-1.0, roundtrip=True)
    assert live == stored
    assert json.dumps(live_state, sort_keys=True) == json.dumps(stored_state, sort_keys=True)


@pytest.mark.parametrize("name", NAMES)
def test_same_seed_same_decisions(name):
    a, state_a = drive(teacher(name), seed=3, blocks=30)
    b, state_b = drive(teacher(name), seed=3, blocks=30)
    assert a == b
    assert json.dumps(state_a, sort_keys=True) == json.dumps(state_b, sort_keys=True)


@pytest.mark.parametrize("name", NAMES)
def test_a_student_is_taught_the_same_alone_or_in_a_batch(name):
    t = teacher(name)
    seeds = np.array([10, 11, 12])
    n = n_levels(t)
    students = student(t, [-1.0, 0.0, 1.0], seeds)
    batch = t.init_batch(np.array([3, n, 4]), seeds)
    single = t.init(curriculum(t), 11)
    if t.curriculum_kind == "continuous":  # same start and increment as the single student
        batch = t.init_batch(np.array([3, n, 4]), seeds, start=np.full(3, 10.0), increment=np.full(3, 10.0))
    for _ in range(15):
        out = students.train(batch["level"])
        assert t.level(single) == batch["level"][1]
        d, single = t.step(single, out[1].tolist())
        bd, batch = t.step_batch(batch, out)
        assert d.level == bd.level[1]


@pytest.mark.parametrize("name", NAMES)
def test_unknown_parameter_is_refused_by_name(name):
    with pytest.raises(ValueError, match="no_such_parameter"):
        make_teacher(name, {"no_such_parameter": 1})


@pytest.mark.parametrize("name", NAMES)
def test_out_of_range_parameter_is_refused_by_name(name):
    with pytest.raises(ValueError, match="graduate_tau"):
        make_teacher(name, {"graduate_tau": 1.5})


@pytest.mark.parametrize("name", NAMES)
def test_outcomes_must_be_zeros_and_ones(name):
    t = teacher(name)
    state = t.init(curriculum(t), 0)
    for bad in ([], [2], [1, -1]):
        with pytest.raises(ValueError, match="outcomes"):
            t.step(state, bad)


@pytest.mark.parametrize("name", NAMES)
def test_override_moves_the_student_and_teaching_continues(name):
    t = teacher(name)
    state = t.override(t.init(curriculum(t), 0), 4)
    assert t.level(state) == 4
    d, state = t.step(state, [1, 1, 1])
    assert 1 <= d.level <= n_levels(t)


def test_unknown_teacher_names_the_known_ones():
    with pytest.raises(ValueError, match="adaptive"):
        make_teacher("no-such-teacher")


def test_a_teacher_without_an_estimator_refuses_one():
    with pytest.raises(ValueError, match="takes no estimator"):
        make_teacher("random", estimator="beta")


def test_a_teacher_refuses_the_other_kind_of_curriculum():
    with pytest.raises(ValueError, match="continuous"):
        make_teacher("adaptive").init(ContinuousCurriculum(high=3), 0)
    with pytest.raises(ValueError, match="discrete"):
        make_teacher("adaptive-cont").init(DiscreteCurriculum(levels=3), 0)
