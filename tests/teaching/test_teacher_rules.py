"""Each teacher's own rule, checked on hand-made transcripts."""

import numpy as np
import pytest

from server.teaching.curriculum import DiscreteCurriculum
from server.teaching.teachers import make_teacher


def run(t, blocks, levels=5, seed=0, start=None):
    state = t.init(DiscreteCurriculum(levels=levels), seed)
    if start is not None:
        state = t.override(state, start)
    decisions = []
    for b in blocks:
        d, state = t.step(state, b)
        decisions.append(d)
    return decisions, state


def test_incremental_advances_once_the_ema_passes_tau():
    # EMA of k straight successes from 0 is 1 - 0.8^k: 0.931 after 12, 0.965 after 15.
    decisions, _ = run(make_teacher("incremental"), [[1, 1, 1]] * 5)
    assert [d.level for d in decisions] == [1, 1, 1, 1, 2]
    assert decisions[-1].action == "increment"
    assert decisions[-1].estimate["success"] == pytest.approx(1 - 0.8**15)


def test_incremental_never_goes_back():
    decisions, _ = run(make_teacher("incremental"), [[1, 1, 1]] * 5 + [[0, 0, 0]] * 5)
    assert [d.level for d in decisions][4:] == [2] * 6


def test_incremental_graduates_on_the_final_level():
    decisions, _ = run(make_teacher("incremental"), [[1, 1, 1]] * 6, levels=1)
    assert [d.action for d in decisions] == ["stay"] * 4 + ["graduate", "stay"]
    assert decisions[-1].graduated and decisions[-1].level == 1


def test_adaptive_follows_the_reference_tree():
    t = make_teacher("adaptive")
    d, _ = run(t, [[1, 1, 1]], start=3)
    assert (d[0].action, d[0].level) == ("stay", 3)  # s = 0.488 <= 0.8, ds > 0
    assert d[0].estimate["branch"] == "s <= 0.8, ds > 0"
    d, _ = run(t, [[1, 1, 1], [0, 0, 0]], start=3)
    assert (d[1].action, d[1].level) == ("decrement", 2)  # ds < 0
    # Climb above 0.8 while improving: increment.
    d, _ = run(t, [[1, 1, 1]] * 3, start=3)
    assert d[2].estimate["success"] == pytest.approx(1 - 0.8**9)
    assert (d[2].action, d[2].level) == ("increment", 4)
    assert d[2].estimate["branch"] == "s > 0.8, ds > 0"


def test_adaptive_counts_no_change_as_worsening():
    # Saturated EMA: two blocks of failures from 0 leave s = 0 and ds = 0 -> decrement leaf.
    d, _ = run(make_teacher("adaptive"), [[0, 0, 0]], start=2)
    assert (d[0].action, d[0].level) == ("decrement", 1)


def test_adaptive_tree_is_configurable_and_validated():
    t = make_teacher("adaptive", {"splits": [0.5, 0.0], "leaves": ["stay", "stay", "stay", "increment"]})
    d, _ = run(t, [[1, 1, 1]] * 2, start=1)
    assert d[1].action == "increment"  # s = 0.738 > 0.5 and improving
    with pytest.raises(ValueError, match="leaves"):
        make_teacher("adaptive", {"leaves": ["jump", "stay", "stay", "stay"]})


DEEP_RL = {"splits": [0.675, 0.0], "leaves": ["decrement", "stay", "stay", "increment"], "band": [0.65, 0.70]}


def _reference_deep_rl_move(s: float, last: float) -> int:
    """Spec 5.3, the reference's deep-RL AdaptiveTeacher, as written there."""
    if s > 0.70 and s >= last:
        return 1
    if s > 0.70 and s < last:
        return 0
    if s < 0.65 and s < last:
        return -1
    return 0


def test_adaptive_with_a_dead_band_is_the_reference_deep_rl_tree():
    """Seeded random blocks around s ~ 0.68: every decision equals the spec's rule (ties ds == 0 aside)."""
    rng = np.random.default_rng(7)
    t = make_teacher("adaptive", DEEP_RL)
    levels = 1000  # far from both ends: 400 decisions never reach them
    state = t.override(t.init(DiscreteCurriculum(levels=levels), 0), 500)
    last, level, checked, in_band = 0.0, 500, 0, 0
    for _ in range(400):
        block = (rng.random(3) < 0.68).astype(int).tolist()
        d, state = t.step(state, block)
        s, ds = d.estimate["success"], d.estimate["delta"]
        assert s - last == pytest.approx(ds)
        if ds != 0:
            assert d.level == level + _reference_deep_rl_move(s, last), (s, last)
            checked += 1
            in_band += 0.65 <= s <= 0.70
        last, level = s, d.level
    assert checked > 350 and in_band > 40  # the band was really crossed, many times


def test_adaptive_band_says_so_and_is_validated():
    t = make_teacher("adaptive", {**DEEP_RL, "band": [0.0, 0.70]})
    d, _ = run(t, [[1, 1, 1]] * 2, start=2)  # s = 0.738 > 0.70, improving: increment
    assert (d[0].action, d[0].estimate["branch"]) == ("stay", "0 <= s <= 0.7: dead band")  # s = 0.488
    assert (d[1].action, d[1].level) == ("increment", 3)
    with pytest.raises(ValueError, match="band"):
        make_teacher("adaptive", {"splits": [0.8, 0.0], "band": [0.65, 0.70]})  # the split outside its band


def test_matiisen_online_stores_the_score_not_the_reward():
    t = make_teacher("matiisen-online")
    state = t.init(DiscreteCurriculum(levels=3), 0)
    level = t.level(state)
    _, state = t.step(state, [1, 1, 0])
    prev = state["fields"]["prev"]["data"]
    assert prev[level - 1] == pytest.approx(2 / 3)
    q = state["fields"]["q"]["data"]
    assert q[level - 1] == pytest.approx(0.05 * (2 / 3))


def test_matiisen_sampling_tries_every_untried_level_first():
    t = make_teacher("matiisen-sampling")
    decisions, _ = run(t, [[1, 0, 0]] * 3, levels=4)
    # Empty buffers sample 1, more than a reward of 1/3: levels 1, 2, 3, 4 in order.
    assert t.init(DiscreteCurriculum(levels=4), 0)["fields"]["level"] == 1
    assert [d.level for d in decisions] == [2, 3, 4]


def test_random_teacher_is_uniform():
    t = make_teacher("random")
    decisions, _ = run(t, [[1, 0, 1]] * 2000, levels=4)
    counts = np.bincount([d.level for d in decisions], minlength=5)[1:]
    # 2000 draws over 4 levels: 500 each, sd 19.4; allow 5 sd.
    assert np.all(np.abs(counts - 500) < 97), counts


def test_final_teacher_stays_on_the_final_level():
    decisions, _ = run(make_teacher("final"), [[0, 0, 0]] * 3 + [[1, 1, 1]] * 10, levels=7)
    assert all(d.level == 7 for d in decisions)
    assert any(d.action == "graduate" for d in decisions)


def test_a_graduated_student_is_held_on_the_final_level_until_an_override():
    t = make_teacher("adaptive")
    state = t.override(t.init(DiscreteCurriculum(levels=3), 0), 3)
    decisions = []
    for _ in range(80):  # the EMA saturates at exactly 1.0: ds == 0 would read as "worsening"
        d, state = t.step(state, [1, 1, 1])
        decisions.append(d)
    assert [d.action for d in decisions].count("graduate") == 1
    assert all(d.level == 3 for d in decisions) and decisions[-1].graduated
    state = t.override(state, 1)
    d, state = t.step(state, [1, 1, 1])
    assert not d.graduated and d.level in (1, 2)
