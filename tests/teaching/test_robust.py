"""``pomcp-robust``: the departures from POMCP's model each do what the module docstring says."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest
from pydantic import ValidationError

from server.teaching import learner_model as lm
from server.teaching.config import ConfigError, StudentConfig, build_teacher, stored_config
from server.teaching.state import from_json
from server.teaching.teachers import make_teacher

SMALL = {"simulations": 300, "particles": 300}
RECORDED = [2, 1, 2, 3, 3, 3, 3, 3]  # pomcp at 2553b74 (before the extensions), the run below


def _lapsing_blocks(teacher, n_levels: int, lapse: float, blocks: int, seed: int, block: int = 3):
    """Drive ``teacher`` with a student that knows every step (q high) but lapses at ``lapse``."""
    state = teacher.init(n_levels, seed)
    rng = np.random.default_rng(seed)
    decisions = []
    for _ in range(blocks):
        outcomes = [int(rng.random() >= lapse) for _ in range(block)]
        d, state = teacher.step(state, outcomes)
        decisions.append(d)
    return decisions, state


def test_a_lapsing_student_that_knows_the_task_graduates_by_the_belief():
    """Raw success 80%, below graduate_tau (0.95) for good: the belief separates what the student knows from its
    lapses, so it graduates, with the lapse rate found (seed fixed; 60 blocks of 3 on 2 levels)."""
    robust, _ = _lapsing_blocks(make_teacher("pomcp-robust", SMALL), 2, 0.2, 60, seed=4)
    assert any(d.graduated for d in robust)
    lapse = robust[-1].estimate["lapse_mean"]
    assert 0.1 < lapse < 0.3, lapse  # the belief found the lapse rate (true 0.2)


def test_the_learning_rate_keeps_its_diversity():
    """POMCP never jitters the rate, so resampling leaves only copies of a few particles' rates; the robust
    filter rejuvenates it."""
    for name, at_least in (("pomcp", 0), ("pomcp-robust", 250)):
        teacher = make_teacher(name, SMALL)
        state = teacher.init(5, 2)
        rng = np.random.default_rng(2)
        q = np.zeros((1, 5))
        for _ in range(40):
            level = teacher.level(state)
            succ, q = lm.run_block(q, np.full((1, 5), -1.0), np.array([level]), rng.random((1, 3, 5)))
            _, state = teacher.step(state, [int(x) for x in succ[0]])
        distinct = len(np.unique(from_json(state)["lr"]))
        if at_least:
            assert distinct >= at_least, distinct
        else:
            assert distinct < 150, distinct  # collapsed onto the few rates resampling kept


def test_the_search_plans_blocks_as_long_as_the_real_ones():
    teacher = make_teacher("pomcp-robust", SMALL)
    state = teacher.init(4, 1)
    for _ in range(10):
        _, state = teacher.step(state, [1])
    fields = from_json(state)
    assert teacher._episodes(fields, 0, np.ones((1, 1))) == 1  # a decision after every trial
    # Discounting per episode: ten one-trial blocks weigh what ten trials in blocks of three would.
    assert abs(teacher._gamma(1) ** 3 - teacher.config.gamma) < 1e-12


def test_the_thesis_pomcp_is_unchanged_by_the_model_extensions():
    """With no lapse and no rate jitter the kernels draw the same random numbers as before the extensions:
    the decisions of this fixed run were recorded at the commit before them (7 levels, seed 5)."""
    teacher = make_teacher("pomcp", {"simulations": 500, "particles": 200})
    state = teacher.init(7, 5)
    levels = []
    for outcomes in ([1, 1, 1], [1, 1, 0], [1, 1, 1], [0, 0, 1], [1, 1, 1], [1, 1, 1], [0, 1, 1], [1, 1, 1]):
        d, state = teacher.step(state, outcomes)
        levels.append(d.level)
    assert levels == RECORDED


def _run(teacher, n_levels: int, blocks, seed: int):
    state = teacher.init(n_levels, seed)
    decisions = []
    for outcomes in blocks:
        d, state = teacher.step(state, outcomes)
        decisions.append(d)
    return decisions, state


BLOCKS = [[1, 1, 1], [1, 0, 1], [1, 1, 1], [0, 0, 1], [1, 1, 1], [1, 1, 1], [1, 1, 1], [1, 1, 1]]


def test_the_early_stop_is_a_function_of_the_tree_alone():
    """Stopped early, a decision is the one a search of exactly that many simulations makes (the kernel
    continues one stream across chunks), and a replay of the transcript stops at the same count."""
    params = {"planner": "tree", "simulations": 4000, "particles": 300, "min_simulations": 250, "check_every": 250}
    early = make_teacher("pomcp-robust", params)
    first, state = _run(early, 3, BLOCKS, seed=7)
    again, state_again = _run(early, 3, BLOCKS, seed=7)
    assert [d.level for d in first] == [d.level for d in again] and state == state_again
    sims = [d.estimate["simulations"] for d in first]
    assert min(sims) < 4000, sims  # the rule fired: the last blocks of an easy student are clear decisions
    k = sims.index(min(sims))
    fixed = make_teacher("pomcp-robust", {**params, "simulations": sims[k], "stop_early": False})
    ref, _ = _run(fixed, 3, BLOCKS[: k + 1], seed=7)
    assert ref[k].estimate["values"] == first[k].estimate["values"]
    assert ref[k].level == first[k].level


def test_the_settled_rule_and_where_a_stopped_search_ends():
    """``settled``: no reward found yet, or a lead in visits that the simulations left cannot close; the search
    (``search_settled``) then stops only at ``min_simulations`` plus a whole number of ``check_every``."""
    from server.teaching.planning import pomcp_kernels as kernels

    values = np.array([1.0, 2.0, 0.5])
    assert kernels.settled(np.array([5, 1, 0], dtype=np.int32), np.zeros(3), 1000)  # the rollout policy's vote
    assert kernels.settled(np.array([100, 50, 10], dtype=np.int32), values, 49)
    assert not kernels.settled(np.array([100, 50, 10], dtype=np.int32), values, 50)
    assert not kernels.settled(np.array([10, 100, 100], dtype=np.int32), values, 0)  # a tie is never settled
    teacher = make_teacher("pomcp-robust", {"planner": "tree", "simulations": 4000, "particles": 300,
                                            "min_simulations": 250, "check_every": 50})
    decisions, _ = _run(teacher, 3, BLOCKS, seed=7)
    sims = [int(d.estimate["simulations"]) for d in decisions]
    assert min(sims) < 4000, sims
    assert all(s == 4000 or (s >= 250 and (s - 250) % 50 == 0) for s in sims), sims


def test_without_the_early_stop_the_search_runs_its_budget():
    teacher = make_teacher("pomcp-robust", {**SMALL, "planner": "tree", "stop_early": False})
    decisions, _ = _run(teacher, 3, BLOCKS[:3], seed=7)
    assert all(d.estimate["simulations"] == SMALL["simulations"] for d in decisions)


def test_the_learning_rate_prior_is_log_uniform():
    """Half the prior's mass below sqrt(0.01 * 1) = 0.1, where U(0, 1) puts a tenth (2000 particles: the
    median's sd is about 0.03 in log10 units, so 0.08-0.125 is over 3 sd wide)."""
    state = from_json(make_teacher("pomcp-robust", {"particles": 2000}).init(3, 0))
    assert 0.08 < float(np.median(state["lr"])) < 0.125
    assert state["lr"].min() >= 0.01 and state["lr"].max() <= 1.0
    with pytest.raises(ValidationError, match="lr_prior_scale"):
        make_teacher("pomcp-robust", {"lr_prior": [0.0, 1.0]})


# A pomcp-robust student's config as teachd stored it before the early stop and the log-uniform rate prior
# existed (resolved at commit e7719d4), and what that version decided for it over these blocks: (level,
# simulations run, value of staying) per decision, and the sha256 of the final state's JSON.
_STORED_BEFORE = {
    "curriculum": {"kind": "discrete", "levels": 4}, "seed": 11, "decide_every": 3, "count_omission": False,
    "count_abort": False, "estimator": None,
    "teacher": {"name": "pomcp-robust", "params": {
        "graduate_tau": 0.95, "simulations": 1500, "time_budget_ms": None, "gamma": 0.95, "explore": 1.0,
        "horizon_threshold": 0.01, "particles": 200, "eps_jitter": 0.5, "observation": "count", "bins": 10,
        "eps_prior": [-5.0, 5.0], "lr_prior": [0.0, 1.0], "episodes": 3, "reward": 10.0, "log_threshold": -0.05,
        "shrink_h": 0.15, "eps_jitter_floor": 0.05, "lr_jitter": 0.05, "lapse_prior": [0.0, 0.3]}}}
_BLOCKS = [[1, 0, 1], [1, 1, 1], [0, 1, 1], [1, 1, 1], [1, 1, 0], [1, 1, 1], [0, 0, 1], [1, 1, 1]]
_DECIDED_BEFORE = [(2, 1500, 6.688109449), (3, 1500, 8.267748401), (4, 1500, 9.069481312), (4, 1500, 9.795786473),
                   (4, 1500, 9.711516164), (4, 1500, 9.850982335), (4, 1500, 9.723395366), (4, 1500, 9.783388765)]
_STATE_BEFORE = "7d06e9786335791904ffed49bbc45201adfdc5d5be61e2231c8967ee17c84c10"


def _decided_over_blocks(teacher, levels: int = 4, blocks=None) -> tuple[list[tuple[int, int, float]], str]:
    """The stored student (a curriculum of ``levels``, seed 11) taught over ``blocks`` (``_BLOCKS``): (level,
    simulations run, value of staying) per decision, and the sha256 of the final state's JSON."""
    state, decided = teacher.init(levels, 11), []
    for block in _BLOCKS if blocks is None else blocks:
        d, state = teacher.step(state, block)
        decided.append((d.level, d.estimate["simulations"], round(d.estimate["values"]["stay"], 9)))
    return decided, hashlib.sha256(json.dumps(state, sort_keys=True).encode()).hexdigest()


def test_a_student_stored_before_the_new_defaults_decides_as_it_did():
    """Stored configs lack the parameters added since; they take the values in effect before (ADDED_LATER),
    not today's defaults (the early stop on, a log-uniform prior that a low of 0 would fail), so the student's
    decisions and replay are unchanged."""
    teacher = build_teacher(stored_config(_STORED_BEFORE))
    assert teacher.config.stop_early is False and teacher.config.lr_prior_scale == "uniform"
    assert _decided_over_blocks(teacher) == (_DECIDED_BEFORE, _STATE_BEFORE)
    # Read with today's defaults instead, the stored lr_prior (0, 1) is not a log-uniform prior at all.
    with pytest.raises(ConfigError, match="log-uniform"):
        build_teacher(StudentConfig.model_validate(_STORED_BEFORE))


# A pomcp-robust student's config as teachd resolved and stored it at commit dc4fcc6 (the early stop and the
# log-uniform rate prior on; no lapse_zero), and what that version decided for it over _BLOCKS.
_STORED_DC4FCC6 = {
    "curriculum": {"kind": "discrete", "levels": 4}, "seed": 11, "decide_every": 3, "count_omission": False,
    "count_abort": False, "estimator": None,
    "teacher": {"name": "pomcp-robust", "params": {
        "graduate_tau": 0.95, "simulations": 1500, "time_budget_ms": None, "gamma": 0.95, "explore": 1.0,
        "horizon_threshold": 0.01, "particles": 200, "eps_jitter": 0.5, "observation": "count", "bins": 10,
        "eps_prior": [-5.0, 5.0], "lr_prior": [0.01, 1.0], "episodes": 3, "reward": 10.0, "log_threshold": -0.05,
        "shrink_h": 0.15, "eps_jitter_floor": 0.05, "lr_jitter": 0.05, "lr_prior_scale": "log",
        "lapse_prior": [0.0, 0.3], "min_simulations": 500, "stop_early": True, "check_every": 250}}}
_DECIDED_DC4FCC6 = [(1, 1000, 4.872502979), (2, 1500, 6.013495591), (2, 1000, 7.015910965), (3, 1000, 7.061603583),
                    (4, 1000, 6.273164593), (4, 1500, 8.847921535), (4, 1000, 8.081101999), (4, 1000, 8.816844349)]
_STATE_DC4FCC6 = "ceb5b24ec908cfd4399a3a615ff167b10153910ecacce63591d14af539a0daf3"


def test_a_student_stored_before_the_lapse_prior_mass_at_zero_decides_as_it_did():
    """A config stored before ``lapse_zero`` reads it back as it was in effect (no mass at zero, whatever
    today's default): same decisions, same state."""
    teacher = build_teacher(stored_config(_STORED_DC4FCC6))
    assert teacher.config.lapse_zero == 0.0
    assert _decided_over_blocks(teacher) == (_DECIDED_DC4FCC6, _STATE_DC4FCC6)


# A pomcp-robust student's config as teachd resolved and stored it in the ninth session (commit 023badb: the
# lookahead planner, its back step, forgetting, per-level bias; no lookahead_min_reach), 10 levels, and what that
# version decided for it over blocks of a student that fails nearly everything.
_STORED_023BADB = {
    "curriculum": {"kind": "discrete", "levels": 10}, "seed": 11, "decide_every": 3, "count_omission": False,
    "count_abort": False, "estimator": None,
    "teacher": {"name": "pomcp-robust", "params": {
        "graduate_tau": 0.95, "simulations": 1500, "time_budget_ms": None, "gamma": 0.95, "explore": 1.0,
        "horizon_threshold": 0.01, "particles": 200, "eps_jitter": 0.5, "observation": "count", "bins": 10,
        "eps_prior": [-5.0, 5.0], "lr_prior": [0.01, 1.0], "episodes": 3, "reward": 10.0, "log_threshold": -0.05,
        "shrink_h": 0.15, "eps_jitter_floor": 0.05, "lr_jitter": 0.05, "lr_prior_scale": "log",
        "lapse_prior": [0.0, 0.3], "lapse_zero": 0.0, "forget_rate": 0.02, "level_eps_sd": 0.5,
        "relearn_below": 0.5, "planner": "lookahead", "lookahead_samples": 400, "lookahead_min_samples": 100,
        "lookahead_back": 0.8, "lookahead_z": 2.0, "min_simulations": 500, "stop_early": True, "check_every": 50}}}
_FAILING = [[0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 1], [0, 0, 0], [0, 0, 0], [0, 1, 0]]
_DECIDED_023BADB = [(1, 1200, -85.6525), (2, 1200, -89.3825), (1, 1200, -89.53), (2, 1200, -89.34),
                    (2, 1200, -82.335), (1, 1200, -85.0625), (1, 1200, -87.3625), (1, 1200, -87.9825)]
_STATE_023BADB = "91a426fc8dcea6b5890ebe6a6b398a234f0bcf8b392dfe0449b11c7a867dc851"


def test_a_student_stored_before_lookahead_min_reach_decides_as_it_did():
    """A config stored before ``lookahead_min_reach`` reads it back 0 (the returns decide whenever they differ,
    ties by POMCP's rule): the same decisions and state as at 023badb. Today's default decides otherwise on this
    failing student, never moving it up (the optimistic few particles moved it to level 2 three times)."""
    stored = build_teacher(stored_config(_STORED_023BADB))
    assert stored.config.lookahead_min_reach == 0.0
    assert _decided_over_blocks(stored, 10, _FAILING) == (_DECIDED_023BADB, _STATE_023BADB)
    today_teacher = make_teacher("pomcp-robust", _STORED_023BADB["teacher"]["params"])  # no ADDED_LATER: today's
    assert today_teacher.config.lookahead_min_reach == 0.2
    today, _ = _decided_over_blocks(today_teacher, 10, _FAILING)
    assert [level for level, _, _ in today] == [1] * 8


def test_the_lapse_prior_puts_lapse_zero_of_its_mass_at_no_lapse():
    """A share ``lapse_zero`` of the particles never lapses, the rest are U(lapse_prior); the other draws are
    those of a prior without the mass at zero (the share is drawn by a key of its own)."""
    with_zero = from_json(make_teacher("pomcp-robust", {"particles": 2000, "lapse_zero": 0.8}).init(3, 0))
    without = from_json(make_teacher("pomcp-robust", {"particles": 2000, "lapse_zero": 0.0}).init(3, 0))
    zero = with_zero["lapse"] == 0.0
    assert 0.77 < zero.mean() < 0.83  # 2000 draws: sd of the share 0.009
    assert np.array_equal(with_zero["lapse"][~zero], without["lapse"][~zero])
    assert np.array_equal(with_zero["eps"], without["eps"]) and np.array_equal(with_zero["lr"], without["lr"])
    assert (without["lapse"] > 0.0).all() and without["lapse"].max() <= 0.3


def test_the_filter_forgets_when_the_outcomes_say_the_student_has():
    """A student that knew the task (every q 5, eps -1.5) fails five blocks in a row at level 3, as after a long
    break: without forgetting the failures teach the belief nothing about q (a halt updates nothing); with a
    forgetting rate the particles that forgot carry the weight, and the belief's q falls to what the outcomes
    allow."""
    from server.teaching.planning import belief_kernels

    m, n = 400, 3
    means = {}
    for forget in (0.0, 0.05):
        q = np.full((m, n), 5.0, dtype=np.float32)
        eps, lr, lapse = (np.full(m, v, dtype=np.float32) for v in (-1.5, 0.1, 0.0))
        for k in range(5):
            out = (np.empty_like(q), np.empty_like(eps), np.empty_like(lr), np.empty_like(lapse), np.empty_like(q))
            belief_kernels.belief_update(q, eps, lr, lapse, np.zeros((m, n)), n, 3, np.zeros(3, dtype=np.int8), 0.0,
                                         0.0, 0.0, 0.01, 1.0, forget, 10.0, np.array([k + 1], dtype=np.uint64), *out)
            q, eps, lr, lapse, _ = out
        means[forget] = q.mean(axis=0)
    assert np.all(means[0.0] > 4.8), means  # still "knows": only the steps passed before each halt moved
    assert np.all(means[0.05] < 1.5), means  # seeded; 0.4-0.55 at this seed


def test_the_lookahead_planner_takes_the_action_that_reaches_the_goal_soonest():
    """One exact particle that has mastered every level, at level 2 of 3: increment reaches the goal in one
    block, stay and decrement need two and three (the rollout policy climbs one level a block); the values are
    minus the mean blocks to the goal, and common random numbers make them exact here."""
    from server.teaching.planning import lookahead_kernels

    n = 3
    q = np.full((1, n), 9.0)
    totals, pairs, votes, reached = np.zeros(3), np.zeros((3, 2)), np.zeros(3, dtype=np.int64), np.zeros(1, np.int64)
    ran = lookahead_kernels.lookahead(50, 50, 10, 2.0, 2, n, q, np.array([3.0]), np.array([0.1]), np.zeros(1),
                                      np.zeros((1, n)), 0.0, 3, 10.0, np.exp(lm.TRAINED_LOG_SUCCESS), 0.8, 0.8, 0.0,
                                      0.0, 90,
                                      totals, pairs, votes, reached, np.empty(n), np.empty(n),
                                      np.array([3], dtype=np.uint64))
    assert ran == 50 and list(totals / 50) == [-3.0, -2.0, -1.0]
    assert list(votes) == [0, 0, 50]  # the rollout policy would increment too
    assert list(pairs[:, 0] / 50) == [-1.0, -2.0, -1.0]  # paired differences 0-1, 0-2, 1-2
    assert reached[0] == 50


def _lookahead_far_from_the_goal(vote_back: float, stay: float = 0.0, min_reach: float = 0.0, least: int = 400):
    """A belief at level 3 of 10 where 5 particles in 100 know every level (q 9, eps 3) and the rest know only
    levels 1-2 well enough (q 3.2, eps -0.5: success 0.88 on level 2, under 0.951 but over 0.8) and nothing
    beyond, with eps -0.5 so slow that no rollout of theirs reaches level 10 within 90 blocks."""
    from server.teaching.planning import lookahead_kernels

    m, n = 100, 10
    q = np.zeros((m, n))
    q[:, :2] = 3.2
    eps = np.full(m, -0.5)
    q[:5], eps[:5] = 9.0, 3.0
    totals, pairs, votes, reached = np.zeros(3), np.zeros((3, 2)), np.zeros(3, dtype=np.int64), np.zeros(1, np.int64)
    ran = lookahead_kernels.lookahead(400, least, 50, 2.0, 3, n, q, eps, np.full(m, 0.01), np.zeros(m),
                                      np.zeros((m, n)), 0.0, 3, 10.0, np.exp(lm.TRAINED_LOG_SUCCESS), 0.8, vote_back,
                                      stay, min_reach, 90, totals, pairs, votes, reached, np.empty(n), np.empty(n),
                                      np.array([5], dtype=np.uint64))
    return ran, totals / ran, votes, reached[0]


def test_far_from_the_goal_the_rollout_policy_votes_rather_than_the_few_particles_that_reach_it():
    """Only the 5% of the belief that knows everything reaches the goal within the horizon, so the returns
    favour moving up; the samples that reach it are counted (``reached``), and with ``lookahead_min_reach`` above
    their share the teacher takes the rollout policy's vote instead: with its back step (level 2 is short of
    mastered, not lost) that is to stay, where POMCP's rule (no back step) would go back."""
    ran, values, votes, reached = _lookahead_far_from_the_goal(vote_back=0.8)
    assert ran == 400 and 0.02 < reached / ran < 0.09  # 5 particles of 100: a share of 0.05, drawn 400 times
    assert int(np.argmax(values)) == 2  # the returns alone: increment
    assert votes[1] == 400 - votes[2] and votes[1] > 0.9 * ran  # stay, but for the particles that know all
    _, _, plain, _ = _lookahead_far_from_the_goal(vote_back=np.exp(lm.TRAINED_LOG_SUCCESS))
    assert plain[0] > 0.9 * ran  # POMCP's rule: back to level 2, the first under 0.951
    # With lookahead_stay_success: level 3 succeeds with 0.88 x sigmoid(-0.5) = 0.33 for most of the belief, so
    # its failures there would erode level 2: back.
    _, _, eroding, _ = _lookahead_far_from_the_goal(vote_back=0.8, stay=0.7)
    assert eroding[0] > 0.9 * ran


def test_far_from_the_goal_the_lookahead_stops_once_the_vote_is_settled():
    """``lookahead_vote_stop``: with 5% of the belief reaching the goal and a lookahead_min_reach of 0.2 the vote
    decides, and a vote of over 90% for one action is settled at the first check (100 samples), where the
    lookahead without the stop runs all 400 to count them; the vote leads the same way either way. Near the
    boundary share, or with a split vote, it runs on."""
    from server.teaching.planning import lookahead_kernels

    ran, _, votes, reached = _lookahead_far_from_the_goal(vote_back=0.8, min_reach=0.2, least=100)
    _, _, all_votes, _ = _lookahead_far_from_the_goal(vote_back=0.8, least=100)
    assert ran == 100 and reached < 0.12 * ran  # under 0.2 by more than 2 standard errors (0.04 each)
    assert int(np.argmax(votes)) == int(np.argmax(all_votes)) == 1 and votes[1] > 0.9 * ran
    settled = lookahead_kernels.vote_settled
    clear = np.array([0, 95, 5])
    assert settled(clear, 5, 100, 2.0, 0.2)
    assert not settled(clear, 13, 100, 2.0, 0.2)  # 0.13: within 2 standard errors of 0.2 (12 or fewer are not)
    assert not settled(np.array([0, 60, 40]), 5, 100, 2.0, 0.2)  # a lead of 20: not above 2 sqrt(60 + 40)
    assert settled(np.array([0, 61, 39]), 5, 100, 2.0, 0.2)  # a lead of 22 is
    assert not settled(np.array([50, 0, 50]), 0, 100, 2.0, 0.2)  # a tie


def test_the_rollout_rule_goes_back_to_a_slipping_level_only_when_failing_at_its_own():
    """``_policy`` at level 3 of 4 (0 decrement, 1 stay, 2 increment), level 2 short of mastered (0.9 over two
    steps) but above the back step's 0.8: it stays while it succeeds at level 3 with at least ``stay``, and goes
    back when it fails there most of the time; a real loss below (level 2 under 0.8) sends it back whatever."""
    from server.teaching.planning import lookahead_kernels, pomcp_kernels

    threshold = float(np.exp(lm.TRAINED_LOG_SUCCESS))

    def action(p, stay):
        p = np.asarray(p, dtype=np.float64)
        return lookahead_kernels._policy(3, pomcp_kernels._first_unmastered(p, 4, threshold), p, 4, threshold,
                                         0.8, stay)

    slipping = [0.99, 0.91, 0.9, 0.5]  # level 2: 0.90, level 3: 0.81
    assert action(slipping, 0.7) == 1 and action(slipping, 0.0) == 1
    failing = [0.99, 0.91, 0.3, 0.5]  # level 3: 0.27
    assert action(failing, 0.7) == 0 and action(failing, 0.0) == 1
    lost = [0.99, 0.7, 0.99, 0.5]  # level 2: 0.69, under 0.8
    assert action(lost, 0.7) == 0 and action(lost, 0.0) == 0
    assert action([0.999, 0.999, 0.999, 0.5], 0.7) == 2  # levels 1-3 mastered: up, toward level 4


def test_the_lookahead_stops_once_its_decision_is_settled():
    """``settled``: the best action must lead each other by more than z standard errors of the paired
    difference; a clear decision stops at lookahead_min_samples, and a stopped lookahead is exactly the one
    that ran that many samples (the rule reads the returns alone)."""
    from server.teaching.planning import lookahead_kernels

    totals = np.array([-50.0, -30.0, -20.0])  # 10 samples: mean returns -5, -3, -2 (action 2 best)
    pairs = np.array([[-20.0, 40.0], [-30.0, 100.0], [-10.0, 20.0]])  # paired differences: sd 0, 1, 1
    settled = lookahead_kernels.settled
    assert settled(totals, pairs, 10, 2.0)  # 2 leads 0 by 3 and 1 by 1, standard errors 0.32
    noisy = np.array([[-20.0, 40.0], [-30.0, 100.0], [-10.0, 4000.0]])  # 1 against 2: sd 20, standard error 6.3
    assert not settled(totals, noisy, 10, 2.0)  # a lead of 1 is noise
    assert settled(totals, noisy, 10, 0.15)  # ... at 0.15 standard errors it is not
    assert not settled(np.zeros(3), np.zeros((3, 2)), 10, 2.0)  # every return the same: no lead at all
    params = {"particles": 300, "lookahead_samples": 2000, "lookahead_min_samples": 100, "check_every": 50}
    decisions, _ = _run(make_teacher("pomcp-robust", params), 3, BLOCKS, seed=7)
    samples = [int(d.estimate["simulations"]) // 3 for d in decisions]
    assert min(samples) == 100 and all(s == 2000 or (s - 100) % 50 == 0 for s in samples), samples
    k = samples.index(max(s for s in samples if s < 2000)) if any(100 < s < 2000 for s in samples) else 0
    fixed, _ = _run(make_teacher("pomcp-robust", {**params, "lookahead_samples": samples[k], "stop_early": False}),
                    3, BLOCKS[: k + 1], seed=7)
    assert fixed[k].estimate["values"] == decisions[k].estimate["values"] and fixed[k].level == decisions[k].level


def test_the_lookahead_planner_decides_as_a_pure_function_of_the_transcript():
    """The default planner: the same transcript and seed give the same decisions and the same state, and each
    decision reports its rollouts (three per belief sample)."""
    params = {"particles": 300, "lookahead_samples": 100, "stop_early": False}
    teacher = make_teacher("pomcp-robust", params)
    assert teacher.config.planner == "lookahead"
    first, state = _run(teacher, 4, BLOCKS, seed=11)
    again, state_again = _run(make_teacher("pomcp-robust", params), 4, BLOCKS, seed=11)
    assert [d.level for d in first] == [d.level for d in again] and state == state_again
    assert all(d.estimate["simulations"] == 300 for d in first)
    assert all(set(d.estimate["values"]) == {"decrement", "stay", "increment"} for d in first)
    assert first[-1].level > 1  # eight good blocks: it has moved the student up


def test_a_graduated_student_that_has_lost_the_task_is_taught_again():
    """Graduated after two good blocks on 2 levels, the student then fails every trial (it forgot, say over a
    long break): once the belief's success on the final level falls below relearn_below (0.5) the hold ends
    and the teacher moves it down; with relearn_below null it is held on the final level for good (seeded)."""
    runs = {}
    for below in (0.5, None):
        teacher = make_teacher("pomcp-robust", {"particles": 300, "lookahead_samples": 100, "relearn_below": below})
        decisions, _ = _run(teacher, 2, [[1, 1, 1]] * 3 + [[0, 0, 0]] * 30, seed=5)
        assert decisions[1].graduated, [d.action for d in decisions[:3]]
        runs[below] = decisions[3:]
    released = next(i for i, d in enumerate(runs[0.5]) if not d.graduated)
    assert runs[0.5][released].level == 1 and runs[0.5][released].estimate["success"] < 0.5
    assert all(d.level == 2 and d.graduated for d in runs[None])
    stored = build_teacher(stored_config(_STORED_DC4FCC6)).config
    assert stored.relearn_below is None and stored.planner == "tree" and stored.lookahead_back is None


def test_a_time_budget_is_refused_for_the_lookahead_planner():
    """The clock bounds the tree's search only; asked of the lookahead, it is refused with a reason rather than
    ignored."""
    with pytest.raises(ValidationError, match="time_budget_ms bounds the tree"):
        make_teacher("pomcp-robust", {"time_budget_ms": 20})
    assert make_teacher("pomcp-robust", {"time_budget_ms": 20, "planner": "tree"}).config.time_budget_ms == 20


def test_a_student_in_a_batch_padded_to_a_longer_curriculum_decides_as_it_does_alone():
    """The benchmarks step students of several lengths in one batch, as wide as the longest; the daemon steps
    each alone. The per-level offsets' jitter is drawn, and its width measured, over the student's own levels,
    so a 3-level student beside a 10-level one gets the decisions and the belief it gets alone (before, the
    padded levels' draws and spread moved both)."""
    params = {"particles": 200, "lookahead_samples": 100}
    teacher = make_teacher("pomcp-robust", params)
    assert teacher.config.level_eps_sd > 0.0  # the offsets are on
    alone = teacher.init_batch(np.array([3]), np.array([5]))
    batch = teacher.init_batch(np.array([3, 10]), np.array([5, 6]))
    for block in BLOCKS:
        d_alone, alone = teacher.step_batch(alone, np.array([block], dtype=np.int8))
        d_batch, batch = teacher.step_batch(batch, np.array([block, block], dtype=np.int8))
        assert d_batch.level[0] == d_alone.level[0]
        for k in ("q", "eps", "lr", "lapse", "off"):
            np.testing.assert_array_equal(batch[k][0][..., :3], alone[k][0][..., :3], err_msg=k)
    assert d_alone.level[0] > 1  # eight good blocks: it has moved up, so the comparison covered decisions
