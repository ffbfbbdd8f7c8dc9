"""Teachers that hold up on obvious students: properties over every registered teacher and preset (issue 28).

Two students no teacher should get wrong, driven through the single-student API (``Teacher.init`` /
``Teacher.step``), with hypothesis drawing the curriculum (2..10 levels; for a continuous one, an effective
length of 2..10 with its resolution and increment), the seed and the block size (1..8 outcomes a step):

* **Always succeeds**: reaches the final level (continuous: the top of the range, within one grid step) and
  graduates, within a bound derived from the teacher's own rules (``BOUNDS``, each with its reason), and stays
  there, graduated.
* **Always fails**: never rises above the level (or difficulty) it started at, and never graduates.

Not every teacher is meant to do both; the tables below (``BOUNDS``, ``RISE_NEVER``, ``MOVE_ANYWAY``,
``NO_SUCCESS_BOUND``) say which property each is held to and why, and
``test_every_registered_teacher_is_classified`` makes a new teacher take a place in them:

* ``random`` and the Matiisen teachers (thesis 3.6: levels are unordered tasks, chosen by sampling) move among
  the levels whatever the outcomes, so a failing student is moved above its start by design; what holds instead
  is that it never graduates. A perfect student under ``random``, ``matiisen-online``, ``-naive`` and
  ``-window`` lands on the final level at (nearly) uniform random and graduates within a probabilistic bound.
  ``matiisen-sampling`` is held to neither: a perfect student shows no learning progress, every reward in
  every level's window goes to 0, and the tie goes to level 1 (the reference's argmax) for good; with blocks of
  fewer than 4 outcomes it never graduates. That is the algorithm, not a defect of this port.
* ``fixed`` never adapts: its property is that it follows its schedule to the block, the same for a student
  who always succeeds as for one who always fails, and never graduates (``test_fixed_follows_its_schedule_...``).
* ``final`` starts on the final level: the success property holds as stated (graduation within the EMA's
  outcomes to 0.95), the failure property trivially.
* The planners (``pomcp``, ``pomcp-robust``) are held to both properties, at their default budgets (a
  decision on these students costs them 1-15 ms). The failing student holds by ``increment_min_success``: no
  move up where the belief's success at the current level is below 0.5 (before it, the search's values,
  carried by the belief's optimistic particles, moved such a student up: ``test_increment_floor``).
* The oracle (``sim.oracle``) plans over the simulated student's hidden state, which a transcript of outcomes
  does not give (``simulation_only``: the daemon refuses it), so it is not driven here.

Both Adaptive trees read a saturated EMA (``ds == 0`` above ``saturated_above``) as improving; before that
parameter the reference's strict ``ds > 0`` read it as worsening. On 2..10 levels a perfect student graduates
before its EMA saturates (about 165 outcomes); on longer curricula (beyond about 22 levels in blocks of 8, 55
in blocks of 3, 160 in blocks of 1) the discrete tree walked it back to level 1, and a config stored before
the parameter still does (the two tests at the end).

Hypothesis runs derandomized, without its example database, so CI draws the same examples on every run.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Callable

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

import sim.oracle  # noqa: F401  (registers the oracle, so TEACHERS holds every teacher the repository has)
from server.teaching.config import StudentConfig, build_teacher, resolve_config, stored_config
from server.teaching.curriculum import ContinuousCurriculum, DiscreteCurriculum
from server.teaching.teachers import PRESETS, TEACHERS, Teacher, make_teacher

Curriculum = DiscreteCurriculum | ContinuousCurriculum

#: Decisions on a student who always fails, per example.
FAILING_BLOCKS = 40
#: Blocks a graduated student is kept for, to see it held on the top.
HELD_BLOCKS = 3
PLANNERS = ("pomcp", "pomcp-robust")


def _base(name: str) -> type[Teacher]:
    return TEACHERS[PRESETS.get(name, {}).get("teacher", name)]


def ema_outcomes(threshold: float, discount: float = 0.8) -> int:
    """Successes in a row that take an EMA (weight ``discount`` on the past, starting at 0) above ``threshold``:
    the smallest k with ``1 - discount**k > threshold`` (0.95: 14, 0.8: 8, 0.7: 6 at 0.8)."""
    k = 1
    while 1.0 - discount**k <= threshold:
        k += 1
    return k


def blocks(outcomes: int, block: int) -> int:
    return math.ceil(outcomes / block)


def moves(cur: Curriculum, t: Teacher) -> int:
    """Moves of the initial increment from the start to the top of a continuous range."""
    assert isinstance(cur, ContinuousCurriculum)
    return math.ceil((cur.steps - cur.start_steps) / cur.increment_steps - 1e-9)


def _grad(t: Teacher, block: int) -> int:
    """Blocks on the final level before the graduation check passes: by the EMA estimator at ``graduate_tau``, or
    the base's EMA of outcomes on the final level (discount ``final_discount``)."""
    discount = getattr(getattr(t.estimator, "config", None), "discount", t.final_discount)
    return blocks(ema_outcomes(t.config.graduate_tau, discount), block)


def _incremental(cur: Curriculum, t: Teacher, block: int) -> int:
    # EMA: the first advance once the EMA of successes exceeds tau (14 at 0.95), then one level a block (the EMA
    # stays above), then graduation on the final level.
    cfg = t.config
    return blocks(ema_outcomes(cfg.tau), block) + (cur.levels - 1) + _grad(t, block)  # type: ignore[attr-defined]


def _incremental_beta(cur: Curriculum, t: Teacher, block: int) -> int:
    # The Beta window restarts at every level: a level is mastered after the fewest successes k >= k_low with
    # P(s > tau | k successes) = 1 - tau**(k + 1) >= conf (13 at the defaults), the final level (graduation) too.
    est = t.estimator.config  # type: ignore[union-attr]
    k = t.estimator.k_low  # type: ignore[union-attr]
    while 1.0 - est.tau ** (k + 1) < est.conf:
        k += 1
    return cur.levels * blocks(k, block)  # type: ignore[union-attr]


def _per_level(cur: Curriculum, t: Teacher, block: int) -> int:
    # A model of the learner (a particle filter, a planner's belief) has no closed form to derive a count from:
    # a generous 50 blocks a level (they take about 1-4 on these students).
    return 50 * cur.levels  # type: ignore[union-attr]


def _adaptive(cur: Curriculum, t: Teacher, block: int) -> int:
    # The tree: while the EMA is at most the split (0.8: 8 successes) and rising, stay; then, rising above it,
    # one level up a block, also once the EMA saturates (saturated_above); then graduation on the final level.
    return blocks(ema_outcomes(t.config.splits[0]), block) + (cur.levels - 1) + _grad(t, block)  # type: ignore


def _final(cur: Curriculum, t: Teacher, block: int) -> int:
    # Starts on the final level: graduation once the EMA of outcomes there exceeds graduate_tau.
    return _grad(t, block)


def _uniform(cur: Curriculum, t: Teacher, block: int) -> int:
    # Graduation needs m blocks on the final level (its EMA of outcomes is updated there only, and kept between
    # visits). For a perfect student these teachers pick a level (nearly) uniformly every block (Matiisen: every
    # reward is 0 or one first-visit 1, so |Q| stays near 0; naive keeps its pick 3 blocks), so the visits to the
    # final level in B blocks are about Binomial(B, 1 / N). B = N (4m + 20) expects 4m + 20 visits: falling short
    # of m is astronomically unlikely, and the draws are a fixed function of the seed besides.
    return cur.levels * (4 * _grad(t, block) + 20)  # type: ignore[union-attr]


def _incremental_cont(cur: Curriculum, t: Teacher, block: int) -> int:
    # As Incremental: the first advance once the EMA exceeds tau, then one (fixed) increment a block to the top,
    # then graduation there.
    return blocks(ema_outcomes(t.config.tau), block) + moves(cur, t) + _grad(t, block)  # type: ignore


def _adaptive_cont(cur: Curriculum, t: Teacher, block: int) -> int:
    # Both trees (reference and thesis B.4): while the EMA is at most the split (0.7: 6 successes) and rising,
    # stay (the increment grows or keeps); then every block is the (s > 0.7, ds > 0) leaf, which moves up by an
    # increment never below the initial one, also once the EMA saturates (saturated_above: before it, the
    # saturated EMA's ds == 0 read as worsening and walked the student down); then graduation at the top.
    return blocks(ema_outcomes(t.config.splits[0]), block) + moves(cur, t) + _grad(t, block)  # type: ignore


#: Teacher -> the bound on blocks to graduation for a student who always succeeds (the success property).
BOUNDS: dict[str, Callable[[Curriculum, Teacher, int], int]] = {
    "incremental": _incremental, "incremental-beta": _incremental_beta, "incremental-particle": _per_level,
    "adaptive": _adaptive, "final": _final, "pomcp": _per_level, "pomcp-robust": _per_level,
    "random": _uniform, "matiisen-online": _uniform, "matiisen-naive": _uniform, "matiisen-window": _uniform,
    "incremental-cont": _incremental_cont, "adaptive-cont": _adaptive_cont, "adaptive-cont-thesis": _adaptive_cont,
}
#: Teachers held to the success property.
SUCCEEDS = sorted(BOUNDS)
#: Teachers held to "a failing student never rises above its start" (all of them: never graduates).
RISE_NEVER = ["incremental", "incremental-beta", "incremental-particle", "adaptive", "final", "pomcp",
              "pomcp-robust", "incremental-cont", "adaptive-cont", "adaptive-cont-thesis"]
#: Teachers that move among the levels whatever the outcomes (by design): a failing student only never graduates.
MOVE_ANYWAY = ["random", "matiisen-online", "matiisen-naive", "matiisen-window", "matiisen-sampling"]
#: Why a teacher is held to no success bound.
NO_SUCCESS_BOUND = {
    "matiisen-sampling": "a perfect student shows no learning progress: every reward goes to 0 and the tie goes "
                         "to level 1 for good (it never graduates with blocks under 4 outcomes)",
    "fixed": "follows its schedule, never graduates: test_fixed_follows_its_schedule_whatever_the_outcomes",
}
EXCLUDED = {"oracle": "plans over the simulated student's hidden state (simulation_only: the daemon refuses it)"}
NAMES = sorted(n for n in [*TEACHERS, *PRESETS] if n not in EXCLUDED)


def test_every_registered_teacher_is_classified():
    """Every teacher and preset is held to the properties, or to what holds instead, with a stated reason."""
    assert {n for n in TEACHERS if getattr(TEACHERS[n], "simulation_only", False)} == set(EXCLUDED)
    for name in NAMES:
        assert name in BOUNDS or name in NO_SUCCESS_BOUND, f"{name}: no success bound and no reason"
        assert (name in RISE_NEVER) + (name in MOVE_ANYWAY) + (name == "fixed") == 1, name


# -- drawing students ----------------------------------------------------------------------------------------------

levels_st = st.integers(2, 10)
seed_st = st.integers(0, 2**31 - 1)
block_st = st.integers(1, 8)
#: A continuous range: an effective length of 2..10 above ``low`` on a grid of ``resolution``, and an
#: initial increment (also the start, above ``low``) of a whole number of grid steps, small ones first.
resolution_st = st.sampled_from([0.01, 0.02, 0.05, 0.1, 0.25])
increment_steps_st = st.one_of(st.integers(1, 4), st.integers(1, 100))
low_st = st.sampled_from([0.0, -1.0, 2.5])


def curriculum_for(t: Teacher, levels: int, resolution: float, increment_steps: int, low: float) -> Curriculum:
    if t.curriculum_kind == "discrete":
        return DiscreteCurriculum(levels=levels)
    steps = round(levels / resolution)
    return ContinuousCurriculum(low=low, high=low + levels, resolution=resolution,
                                increment=min(increment_steps, steps) * resolution)


def _settings(name: str):
    """Few examples for the planners (each example is tens of their decisions), 30 for the rest."""
    return settings(max_examples=6 if _base(name).name in PLANNERS else 30, deadline=None, derandomize=True,
                    database=None, suppress_health_check=[HealthCheck.too_slow])


def _top(d, cur: Curriculum) -> bool:
    if isinstance(cur, ContinuousCurriculum):
        return d.difficulty is not None and d.difficulty >= cur.high - cur.resolution - 1e-9
    return d.level == cur.levels


# -- a student who always succeeds ---------------------------------------------------------------------------------

@pytest.mark.parametrize("name", SUCCEEDS)
def test_an_always_succeeding_student_reaches_the_top_and_graduates_within_the_bound(name):
    @_settings(name)
    @given(levels=levels_st, seed=seed_st, block=block_st, resolution=resolution_st,
           increment_steps=increment_steps_st, low=low_st)
    # Issue 28's input: 100 grid steps of one increment, blocks of 3 (adaptive-cont walked it down to 0.01).
    @example(levels=2, seed=3, block=3, resolution=0.01, increment_steps=1, low=0.0)
    @example(levels=10, seed=0, block=8, resolution=0.01, increment_steps=1, low=0.0)
    def check(levels, seed, block, resolution, increment_steps, low):
        t = make_teacher(name)
        cur = curriculum_for(t, levels, resolution, increment_steps, low)
        bound = BOUNDS[name](cur, t, block)
        state = t.init(cur, seed)
        for _ in range(bound):
            d, state = t.step(state, [1] * block)
            if d.graduated:
                break
        else:
            raise AssertionError(f"not graduated within {bound} blocks: at level {d.level} ({d.action}, "
                                 f"{d.estimate})")
        assert _top(d, cur), d
        for _ in range(HELD_BLOCKS):  # held there
            d, state = t.step(state, [1] * block)
            assert d.graduated and _top(d, cur), d

    check()


# -- a student who always fails ------------------------------------------------------------------------------------

def _failing(name: str, levels: int, seed: int, block: int, resolution: float, increment_steps: int,
             low: float, rise: bool) -> None:
    t = make_teacher(name)
    cur = curriculum_for(t, levels, resolution, increment_steps, low)
    state = t.init(cur, seed)
    start = Teacher.level(state)
    for step in range(1, FAILING_BLOCKS + 1):
        d, state = t.step(state, [0] * block)
        assert not d.graduated, (step, d)
        assert 1 <= d.level <= cur.size
        if rise:
            assert d.level <= start, f"block {step}: level {d.level} above the start {start} ({d.estimate})"


@pytest.mark.parametrize("name", RISE_NEVER)
def test_an_always_failing_student_never_rises_above_its_start(name):
    @_settings(name)
    @given(levels=levels_st, seed=seed_st, block=block_st, resolution=resolution_st,
           increment_steps=increment_steps_st, low=low_st)
    # Where the planners rose before increment_min_success: pomcp to level 5 within 40 blocks; pomcp-robust to
    # level 2 and back again and again, and to level 2 after the first block.
    @example(levels=5, seed=1, block=8, resolution=0.01, increment_steps=100, low=0.0)
    @example(levels=2, seed=0, block=1, resolution=0.01, increment_steps=100, low=0.0)
    @example(levels=5, seed=0, block=3, resolution=0.01, increment_steps=100, low=0.0)
    def check(levels, seed, block, resolution, increment_steps, low):
        _failing(name, levels, seed, block, resolution, increment_steps, low, rise=True)

    check()


@pytest.mark.parametrize("name", MOVE_ANYWAY)
def test_an_always_failing_student_never_graduates(name):
    """What holds where a failing student is moved above its start by design."""
    @_settings(name)
    @given(levels=levels_st, seed=seed_st, block=block_st)
    def check(levels, seed, block):
        _failing(name, levels, seed, block, 0.01, 100, 0.0, rise=False)

    check()


# -- the fixed teacher ---------------------------------------------------------------------------------------------

@st.composite
def schedules(draw):
    """(levels, block, schedule in blocks): steps [level, blocks] and a last [level, None]."""
    levels = draw(levels_st)
    level = st.integers(1, levels)
    steps = draw(st.lists(st.tuples(level, st.integers(1, 4)), max_size=4))
    return levels, draw(block_st), [*steps, (draw(level), None)]


@settings(max_examples=40, deadline=None, derandomize=True, database=None)
@given(drawn=schedules(), seed=seed_st)
def test_fixed_follows_its_schedule_whatever_the_outcomes(drawn, seed):
    """The same levels, the schedule's to the block, for a student who always succeeds and one who always
    fails; never graduated (the schedule, not the student, ends training)."""
    levels, block, steps = drawn
    schedule = [[lv, None if n is None else n * block] for lv, n in steps]
    t = make_teacher("fixed", {"schedule": schedule})
    cur = DiscreteCurriculum(levels=levels)
    t.check(cur, block)
    ends, total = [], 0  # the block count at which each counted step ends
    for _, n in steps[:-1]:
        total += n
        ends.append(total)
    n_blocks = total + 5
    expected = [steps[sum(e <= j for e in ends)][0] for j in range(n_blocks + 1)]
    for outcome in (1, 0):
        state = t.init(cur, seed)
        got = [Teacher.level(state)]
        for _ in range(n_blocks):
            d, state = t.step(state, [outcome] * block)
            assert not d.graduated
            got.append(d.level)
        assert got == expected


# -- the saturated estimate (adaptive-cont's saturated_above) ------------------------------------------------------

ISSUE_CURRICULUM = {"kind": "continuous", "high": 1, "resolution": 0.01, "increment": 0.01}
# An adaptive-cont student's config as teachd resolved and stored it before saturated_above (commit 75f0416), and
# what that version decided for it over 60 blocks of three successes: up to grid step 80, then, its EMA pinned
# at 1 - 2e-16 (ds == 0), walked down from the 55th block; and the sha256 of the state after them.
_STORED_75F0416 = {
    "curriculum": {"kind": "continuous", "low": 0.0, "high": 1.0, "resolution": 0.01, "start": None,
                   "increment": 0.01},
    "teacher": {"name": "adaptive-cont", "params": {
        "graduate_tau": 0.95, "splits": [0.7, 0.0],
        "leaves": [{"move": "decrement", "step": "shrink"}, {"move": "stay", "step": "grow"},
                   {"move": "decrement", "step": "keep"}, {"move": "increment", "step": "keep"}],
        "shrink_factor": 0.65, "grow_factor": 1.5}},
    "estimator": {"name": "ema", "params": {"discount": 0.8}}, "decide_every": 3, "count_omission": False,
    "count_abort": False, "seed": 3}
_LEVELS_75F0416 = [1, 2, 4, 6, 7, 8, 10, 12, 13, 14, 16, 18, 19, 20, 22, 24, 25, 26, 28, 30, 31, 32, 34, 36, 37, 38,
                   40, 42, 43, 44, 46, 48, 49, 50, 52, 54, 55, 56, 58, 60, 61, 62, 64, 66, 67, 68, 70, 72, 73, 74,
                   76, 78, 79, 80, 79, 78, 76, 74, 73, 72]
_STATE_75F0416 = "bc06ab50adfdcbac6c17cec1b5fffdb994dbae17c32d9bcc8045c010ad4f2988"


def _successes(t: Teacher, cur: Curriculum, n_blocks: int, seed: int = 3):
    state, decided = t.init(cur, seed), []
    for _ in range(n_blocks):
        d, state = t.step(state, [1, 1, 1])
        decided.append(d)
    return decided, hashlib.sha256(json.dumps(state, sort_keys=True).encode()).hexdigest()


def test_a_saturated_estimate_reads_as_improving_not_worsening():
    """Issue 28's student: 400 successes in blocks of 3 on 100 grid steps. The EMA saturates at the 55th block
    (ds == 0); it is read as improving (its branch says so), so the student goes on up and graduates at 1.0."""
    cfg = resolve_config(StudentConfig.model_validate({"curriculum": ISSUE_CURRICULUM,
                                                       "teacher": {"name": "adaptive-cont"}, "seed": 3}))
    assert cfg.teacher.params["saturated_above"] == 0.95  # resolved explicitly: a new student stores it
    t = build_teacher(cfg)
    decided, _ = _successes(t, cfg.curriculum, 133)
    assert [d.action for d in decided[:54]] == ["stay"] + ["increment"] * 53
    saturated = decided[54]
    assert saturated.action == "increment" and saturated.estimate["delta"] == 0.0
    assert saturated.estimate["branch"] == "s > 0.7, s > 0.95 and ds >= 0: saturated, read as ds > 0"
    assert all(d.action != "decrement" for d in decided)
    assert decided[-1].graduated and decided[-1].difficulty == pytest.approx(1.0)


def test_an_adaptive_cont_student_stored_before_saturated_above_decides_as_it_did():
    """A config stored before ``saturated_above`` reads it back null (ADDED_LATER), the reference's rule: the same
    decisions and state as at 75f0416, walk-down included. Read with today's defaults it would go on up."""
    stored = build_teacher(stored_config(_STORED_75F0416))
    assert stored.config.saturated_above is None
    decided, state = _successes(stored, stored_config(_STORED_75F0416).curriculum, 60)
    assert ([d.level for d in decided], state) == (_LEVELS_75F0416, _STATE_75F0416)
    today_teacher = build_teacher(StudentConfig.model_validate(_STORED_75F0416))
    assert [d.level for d in _successes(today_teacher, ContinuousCurriculum(**ISSUE_CURRICULUM), 60)[0][54:]] == [
        82, 84, 85, 86, 88, 90]
    # The thesis preset, stored before it, reads it back null too.
    thesis = {**_STORED_75F0416, "teacher": {"name": "adaptive-cont-thesis", "params": {}}}
    assert build_teacher(stored_config(thesis)).config.saturated_above is None


# A discrete adaptive student's config as teachd resolved and stored it before saturated_above (commit ead071f),
# and what that version decided for it over 27 blocks of eight successes on 25 levels: up to level 22, where the
# EMA saturated (ds == 0), then walked down; and the sha256 of the state after them.
_STORED_EAD071F = {
    "curriculum": {"kind": "discrete", "levels": 25},
    "teacher": {"name": "adaptive", "params": {"graduate_tau": 0.95, "splits": [0.8, 0.0],
                                               "leaves": ["decrement", "stay", "decrement", "increment"],
                                               "band": None}},
    "estimator": {"name": "ema", "params": {"discount": 0.8}}, "decide_every": 8, "count_omission": False,
    "count_abort": False, "seed": 0}
_LEVELS_EAD071F = [*range(2, 23), 21, 20, 19, 18, 17, 16]
_STATE_EAD071F = "f5856db365338284253f9d428f63bfb0419a6953b3a75de73e27ff3a410ce78a"


def _blocks_of(t: Teacher, cur: Curriculum, seed: int, outcome: int, block: int, n_blocks: int):
    state, decided = t.init(cur, seed), []
    for _ in range(n_blocks):
        d, state = t.step(state, [outcome] * block)
        decided.append(d)
    return decided, hashlib.sha256(json.dumps(state, sort_keys=True).encode()).hexdigest()


def test_discrete_adaptive_takes_a_saturated_student_to_the_top():
    """25 levels in blocks of 8: the EMA saturates on level 22 (the 22nd block), is read as improving, and the
    student goes on up and graduates on level 25 within the success property's bound (27 blocks: 1 staying, 24
    climbing, 2 on the final level)."""
    cfg = resolve_config(StudentConfig.model_validate({**_STORED_EAD071F, "teacher": {"name": "adaptive"}}))
    assert cfg.teacher.params["saturated_above"] == 0.95  # resolved explicitly: a new student stores it
    t = build_teacher(cfg)
    decided, _ = _blocks_of(t, cfg.curriculum, 0, 1, 8, _adaptive(cfg.curriculum, t, 8))
    assert all(d.action != "decrement" for d in decided)
    assert decided[21].estimate["delta"] == 0.0 and decided[21].action == "increment"
    assert decided[21].estimate["branch"] == "s > 0.8, s > 0.95 and ds >= 0: saturated, read as ds > 0"
    assert decided[-1].graduated and decided[-1].level == 25


def test_a_discrete_adaptive_student_stored_before_saturated_above_decides_as_it_did():
    """A config stored before ``saturated_above`` reads it back null (ADDED_LATER), the reference's rule: the same
    decisions and state as at ead071f, walk-down included."""
    stored = stored_config(_STORED_EAD071F)
    t = build_teacher(stored)
    assert t.config.saturated_above is None
    decided, state = _blocks_of(t, stored.curriculum, 0, 1, 8, 27)
    assert ([d.level for d in decided], state) == (_LEVELS_EAD071F, _STATE_EAD071F)
    assert decided[21].estimate["branch"] == "s > 0.8, ds <= 0"
