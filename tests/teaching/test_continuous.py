"""The continuous (K-step) learner and the continuous teachers (thesis chapter 5, B.4; reference 2.2, 3.3)."""

import numpy as np
import pytest

from server.teaching import learner_model as lm
from server.teaching.curriculum import ContinuousCurriculum
from server.teaching.teachers import make_teacher
from sim.sequence import SequenceStudents


def buffered_episode(q_r, eps, level, u, k, lr=0.1, reward=10.0):
    """The reference's K-step episode, written the slow, obvious way with an explicit buffer."""
    q = list(q_r)
    def sig(x):
        return 1 / (1 + np.exp(-x))
    old = list(q_r)  # values are read before this episode's updates, as in the buffered code
    buffer, s = [], 0
    while True:
        buffer.append(s)
        if u[s] >= sig(old[s] + eps[s]):  # halt: failure
            if len(buffer) >= k:
                buffer.pop(0)
            for b in buffer:
                q[b] += lr * (0.0 - q[b])
            return False, np.array(q)
        s += 1
        if s == level:  # reached the end: success
            for b in buffer:
                q[b] += lr * (reward - q[b])
            return True, np.array(q)
        if len(buffer) >= k:
            b = buffer.pop(0)
            q[b] += lr * (sig(old[s] + eps[s]) * old[s] - q[b])


@pytest.mark.parametrize("k", [1, 2, 3, 5, 12])
def test_vectorised_k_step_episode_equals_the_buffered_reference(k):
    gen = np.random.default_rng(k)
    for _ in range(200):
        n_max = 12
        level = int(gen.integers(1, n_max + 1))
        q = gen.normal(2.0, 2.0, n_max)
        eps = gen.normal(1.0, 1.0, n_max)
        u = gen.random(n_max)
        ok_ref, q_ref = buffered_episode(q, eps, level, u, k)
        ok, q_new = lm.run_episode(q[None], eps[None], np.array([level]), u[None], k_step=k)
        assert ok[0] == ok_ref
        np.testing.assert_allclose(q_new[0], q_ref, rtol=1e-12, atol=1e-12)


def test_a_failure_depresses_the_last_k_minus_one_values():
    """The secondary extinction wave (thesis 5.1.1): halting at step 6 with K = 4 lowers steps 4..6."""
    q = np.full((1, 10), 5.0)
    eps = np.full((1, 10), 3.0)
    u = np.zeros((1, 10))
    u[0, 6] = 1.0 - 1e-12  # halts at step 6
    ok, q_new = lm.run_episode(q, eps, np.array([10]), u, k_step=4)
    assert not ok[0]
    # Steps 4..6 move a tenth of the way to 0; the bootstrapped ones barely move (targets ~ 5).
    changed = np.flatnonzero(q_new[0] < q[0] - 0.1)
    assert changed.tolist() == [4, 5, 6]
    np.testing.assert_allclose(q_new[0, 4:7], 4.5)
    # The discrete learner never updates toward 0 on failure: the halting step stays, nothing drops.
    ok, q_discrete = lm.run_episode(q, eps, np.array([10]), u, k_step=1)
    assert q_discrete[0, 6] == q[0, 6]
    assert np.all(q_discrete[0] > q[0] - 0.01)


def test_continuous_bias_matches_the_reference_values():
    np.testing.assert_allclose(lm.continuous_eps([0.0, -2.0]), [4.969, 3.840], atol=1e-3)


def test_a_continuous_student_learns_like_a_discrete_one_at_high_eps():
    """Thesis 5.1: at high eps the K-step student on (N / dx, eps_dx) learns at the discrete pace."""
    disc = SequenceStudents(np.full(50, 2.0), 3, np.arange(50))
    cont = SequenceStudents.continuous(np.full(50, 2.0), 3, np.arange(50), resolution=0.01)
    blocks_d, blocks_c = np.zeros(50), np.zeros(50)
    for t in range(1, 60):
        disc.train(np.full(50, 3))
        cont.train(np.full(50, 300))
        blocks_d[(blocks_d == 0) & disc.trained(np.full(50, 3))] = t
        blocks_c[(blocks_c == 0) & cont.trained(np.full(50, 300))] = t
    assert np.all(blocks_d > 0) and np.all(blocks_c > 0)
    # Means of 50 students; the two agree within 30%.
    assert abs(blocks_c.mean() - blocks_d.mean()) < 0.3 * blocks_d.mean()


CURRICULUM = ContinuousCurriculum(high=10, resolution=0.01, increment=1.0)


def test_reference_tree_shrinks_then_decrements_when_worse_and_low():
    t = make_teacher("adaptive-cont")
    state = t.override(t.init(CURRICULUM, 0), 300)
    d, state = t.step(state, [0, 0, 0])  # s = 0, ds = 0: leaf (s <= 0.7, ds <= 0)
    assert d.increment == pytest.approx(0.65)
    assert (d.action, d.level, d.difficulty) == ("decrement", 235, pytest.approx(2.35))
    d, state = t.step(state, [1, 1, 1])  # s = 0.488, ds > 0: grow x 1.5 and stay
    assert d.increment == pytest.approx(0.975) and d.level == 235 and d.action == "stay"


def test_reference_tree_increments_when_high_and_improving():
    t = make_teacher("adaptive-cont")
    state = t.init(CURRICULUM, 0)
    assert t.level(state) == 100  # start = one increment, as the reference's prop_inc
    decisions = []
    for _ in range(3):
        d, state = t.step(state, [1, 1, 1])
        decisions.append(d)
    # s: 0.488 (stay, grow), 0.738 (> 0.7 and improving: increment by the grown step).
    assert [d.action for d in decisions[:2]] == ["stay", "increment"]
    assert decisions[1].increment == pytest.approx(1.5)
    assert decisions[1].difficulty == pytest.approx(2.5)


def test_thesis_tree_grows_on_increment_and_shrinks_on_decrement():
    t = make_teacher("adaptive-cont-thesis")
    state = t.init(CURRICULUM, 0)
    decisions = []
    for _ in range(3):  # s = 0.488 (stay), 0.738 and 0.866 (high, improving: grow by 50%, increment)
        d, state = t.step(state, [1, 1, 1])
        decisions.append(d)
    assert [d.action for d in decisions] == ["stay", "increment", "increment"]
    assert (decisions[2].increment, decisions[2].difficulty) == (pytest.approx(2.25), pytest.approx(4.75))
    d, state = t.step(state, [1, 0, 1])  # s = 0.771 > 0.7 but falling: shrink to 60%, decrement
    assert (d.action, d.increment, d.difficulty) == ("decrement", pytest.approx(1.35), pytest.approx(3.4))


def test_incremental_continuous_moves_by_the_fixed_increment():
    t = make_teacher("incremental-cont")
    state = t.init(ContinuousCurriculum(high=5, resolution=0.5, increment=1.0), 0)
    levels = []
    for _ in range(6):
        d, state = t.step(state, [1, 1, 1])
        levels.append(d.level)
    assert levels == [2, 2, 2, 2, 4, 6]
    assert d.difficulty == pytest.approx(3.0) and d.increment == pytest.approx(1.0)


def test_continuous_curriculum_is_validated():
    with pytest.raises(ValueError, match="high must exceed low"):
        ContinuousCurriculum(low=5, high=5)
    with pytest.raises(ValueError, match="start"):
        ContinuousCurriculum(high=5, start=6)
    with pytest.raises(ValueError, match="grid steps"):
        ContinuousCurriculum(high=5, resolution=1e-6)
