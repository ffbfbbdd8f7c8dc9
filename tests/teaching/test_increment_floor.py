"""The planners' ``increment_min_success``: no move up for a student the belief says fails at its level.

Before it, the search's values (carried by the few optimistic particles that reach the goal) moved a student who
failed every trial up: ``pomcp`` on 5 levels in blocks of 8 (seed 1) to level 5 within 40 blocks,
``pomcp-robust`` on 2 levels in blocks of 1 (seed 0) to level 2 and back, again and again. A config stored
before the parameter reads it back null (ADDED_LATER) and decides, and replays, as it did.
"""

from __future__ import annotations

import hashlib
import json

import pytest

from server.teaching.config import StudentConfig, build_teacher, resolve_config, stored_config
from server.teaching.teachers import make_teacher
from sim.oracle import OracleConfig, OracleTeacher

_POMCP_PARAMS = {"graduate_tau": 0.95, "simulations": 5000, "time_budget_ms": None, "gamma": 0.95, "explore": 1.0,
                 "horizon_threshold": 0.01, "particles": 1000, "eps_jitter": 0.5, "observation": "transcript",
                 "bins": 10, "eps_prior": [-5.0, 5.0], "lr_prior": [0.0, 1.0], "episodes": 3, "reward": 10.0,
                 "log_threshold": -0.05}
# Configs as teachd resolved and stored them before increment_min_success (commit ead071f), what that version
# decided for a student who failed every trial (40 blocks), and the sha256 of the state after them.
STORED = {
    "pomcp": {
        "curriculum": {"kind": "discrete", "levels": 5}, "teacher": {"name": "pomcp", "params": _POMCP_PARAMS},
        "estimator": None, "decide_every": 8, "count_omission": False, "count_abort": False, "seed": 1},
    "pomcp-robust": {
        "curriculum": {"kind": "discrete", "levels": 2}, "teacher": {"name": "pomcp-robust", "params": {
            **_POMCP_PARAMS, "simulations": 1500, "observation": "count", "lr_prior": [0.01, 1.0], "shrink_h": 0.15,
            "eps_jitter_floor": 0.05, "lr_jitter": 0.05, "lr_prior_scale": "log", "lapse_prior": [0.0, 0.3],
            "lapse_zero": 0.0, "forget_rate": 0.02, "level_eps_sd": 0.5, "relearn_below": 0.5,
            "planner": "lookahead", "lookahead_samples": 400, "lookahead_min_samples": 100, "lookahead_back": 0.8,
            "lookahead_stay_success": 0.7, "lookahead_vote_stop": True, "lookahead_z": 2.0,
            "lookahead_min_reach": 0.2, "min_simulations": 500, "stop_early": True, "check_every": 50}},
        "estimator": None, "decide_every": 1, "count_omission": False, "count_abort": False, "seed": 0},
}
LEVELS = {
    "pomcp": [1, 1, 1, 2, 2, 2, 2, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 2, 3, 4, 5, 5, 4, 4, 3, 2, 1, 1, 2, 2, 3, 3, 2,
              1, 2, 1, 1, 2],
    "pomcp-robust": [1, 1, 2, 1, 2, 2, 1, 2, 1, 2, 1, 1, 1, 1, 1, 1, 1, 2, 2, 1, 1, 2, 2, 2, 1, 1, 2, 1, 1, 2, 1, 1,
                     2, 1, 1, 1, 1, 1, 1, 1],
}
STATE = {"pomcp": "46a4c23d90837a45b2669ba1742d9c8ef97792c9916e4e6779c78257724c6c24",
         "pomcp-robust": "433c4e22b55e5772836491fa4463cc4e78fdf7cc7c2c412f18f32748ab7891df"}


def _failing(config: StudentConfig, n_blocks: int = 40):
    t = build_teacher(config)
    state, decided = t.init(config.curriculum, config.seed), []
    for _ in range(n_blocks):
        d, state = t.step(state, [0] * config.decide_every)
        decided.append(d)
    return decided, hashlib.sha256(json.dumps(state, sort_keys=True).encode()).hexdigest()


@pytest.mark.parametrize("name", sorted(STORED))
def test_a_planner_stored_before_increment_min_success_decides_as_it_did(name):
    stored = stored_config(STORED[name])
    assert build_teacher(stored).config.increment_min_success is None  # type: ignore[attr-defined]
    decided, state = _failing(stored)
    assert ([d.level for d in decided], state) == (LEVELS[name], STATE[name])
    assert all("increment_held" not in d.estimate for d in decided)  # its estimates are as they were too


@pytest.mark.parametrize("name", sorted(STORED))
def test_a_student_the_belief_says_fails_at_its_level_is_not_moved_up(name):
    """The same student resolved today: held on level 1 for all 40 blocks. Each decision the rule changed is an
    increment of the search's (the values as before) at a belief success below 0.5, and says so."""
    config = resolve_config(StudentConfig.model_validate({**STORED[name], "teacher": {"name": name}}))
    assert config.teacher.params["increment_min_success"] == 0.5  # resolved explicitly: a new student stores it
    decided, _ = _failing(config)
    assert [d.level for d in decided] == [1] * 40
    held = [d for d in decided if d.estimate["increment_held"]]
    assert held and all(d.estimate["success"] < 0.5 and d.action == "stay" for d in held)
    first = LEVELS[name].index(2)  # where the stored config's student first went up, on the same transcript
    assert decided[first].estimate["increment_held"]
    assert max(decided[first].estimate["values"].items(), key=lambda kv: kv[1])[0] == "increment"


@pytest.mark.parametrize("name", ["pomcp", "pomcp-robust"])
def test_the_rule_leaves_a_student_that_succeeds_alone(name):
    """A student who always succeeds: the belief's success at its level is above 0.5 at every increment, so the
    rule never acts, and the decisions are those of the teacher without it."""
    params = {"simulations": 500, "particles": 300}
    with_rule, without = make_teacher(name, params), make_teacher(name, {**params, "increment_min_success": None})
    runs = []
    for t in (with_rule, without):
        state, levels = t.init(5, 3), []
        for _ in range(12):
            d, state = t.step(state, [1, 1, 1])
            levels.append(d.level)
            assert not d.estimate.get("increment_held", False)
        runs.append(levels)
    assert runs[0] == runs[1] and runs[0][-1] == 5


def test_the_oracle_keeps_the_thesis_search():
    """The benchmarks' oracle plans with POMCP's search on the true state, exactly as the thesis's: its config has
    no such rule."""
    assert "increment_min_success" not in OracleConfig.model_fields
    assert OracleTeacher()._increment_floor() is None
    assert "increment_min_success" in type(make_teacher("pomcp").config).model_fields
