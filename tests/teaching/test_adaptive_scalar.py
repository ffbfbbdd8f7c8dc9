"""The Adaptive teacher's scalar step (EMA estimator) is the batched step on a batch of one, to the bit."""

from __future__ import annotations

import json
import random

import pytest

from server.teaching.teachers.adaptive import AdaptiveTeacher
from server.teaching.teachers.base import Teacher

CONFIGS = [{}, {"graduate_tau": 0.7},
           {"splits": [0.6, 0.05], "leaves": ["stay", "increment", "decrement", "increment"]},
           {"splits": [0.675, 0.0], "leaves": ["decrement", "stay", "stay", "increment"], "band": [0.65, 0.70]}]


@pytest.mark.parametrize("params", CONFIGS)
@pytest.mark.parametrize("discount", [0.8, 0.3])
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_scalar_step_is_the_batched_one(params, discount, seed):
    teacher = AdaptiveTeacher(params, "ema", {"discount": discount})
    rng = random.Random(seed)
    state = teacher.init(rng.choice([1, 3, 6]), seed)
    for i in range(400):
        block = [int(rng.random() < rng.choice([0.3, 0.8, 0.97])) for _ in range(rng.choice([1, 3, 5]))]
        late = (rng.randint(1, 6), [rng.randint(0, 1) for _ in range(rng.randint(0, 3))]) if i % 7 == 0 else None
        fast = teacher.step(state, block, late)
        slow = Teacher.step(teacher, state, block, late)
        assert fast == slow
        assert json.dumps(fast[1]) == json.dumps(slow[1])  # the stored text, key order and types included
        state = fast[1]
        if i % 50 == 49:  # a trainer's override now and then (ends a graduation's hold)
            state = teacher.override(state, rng.randint(1, state["fields"]["levels"]))


def test_anything_else_takes_the_batched_path():
    teacher = AdaptiveTeacher({}, "ema")
    state = teacher.init(4, 1)
    with pytest.raises(ValueError, match="0 \\(failure\\) and 1"):
        teacher.step(state, [2])
    with pytest.raises(ValueError):
        teacher.step(state, [])
    assert teacher.step(state, [True, 1.0]) == Teacher.step(teacher, state, [True, 1.0])
