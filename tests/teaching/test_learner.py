"""The thesis learner (eq. 3.2): hand-computed updates and the two waves of thesis 3.2."""

import numpy as np
import pytest
from scipy.special import expit

from server.teaching import learner_model as lm
from sim.sequence import SequenceStudents

ALWAYS_MOVE = 0.0  # a uniform of 0 is below any positive probability: the learner moves on
ALWAYS_HALT = 1.0 - 1e-12


def test_three_successful_episodes_match_hand_computation():
    q, eps = np.zeros((1, 5)), np.full((1, 5), 2.0)
    out, q = lm.run_block(q, eps, np.array([3]), np.full((1, 3, 5), ALWAYS_MOVE))
    assert out.tolist() == [[True, True, True]]
    # Episode 1: q2 = 0.1 * 10 = 1. Episode 2: q1 = 0.1 * sigma(1 + 2) * 1; q2 = 1 + 0.1 * 9.
    q1_e2 = 0.1 * expit(3.0) * 1.0
    q2_e2 = 1.9
    q0_e3 = 0.1 * expit(q1_e2 + 2.0) * q1_e2
    q1_e3 = q1_e2 + 0.1 * (expit(q2_e2 + 2.0) * q2_e2 - q1_e2)
    q2_e3 = q2_e2 + 0.1 * (10 - q2_e2)
    np.testing.assert_allclose(q[0], [q0_e3, q1_e3, q2_e3, 0, 0], rtol=1e-12)


def test_failure_updates_the_steps_before_the_halt_and_not_the_halt():
    q = np.array([[1.0, 2.0, 3.0, 4.0]])
    eps = np.zeros((1, 4))
    u = np.array([[ALWAYS_MOVE, ALWAYS_MOVE, ALWAYS_HALT, ALWAYS_MOVE]])  # halts at step 2
    success, new_q = lm.run_episode(q, eps, np.array([4]), u)
    assert not success[0]
    expected = q.copy()
    expected[0, 0] += 0.1 * (expit(2.0) * 2.0 - 1.0)
    expected[0, 1] += 0.1 * (expit(3.0) * 3.0 - 2.0)
    np.testing.assert_allclose(new_q, expected)


def test_success_probability_is_the_product_over_the_level():
    q = np.array([[0.5, -1.0, 2.0]])
    eps = np.array([[0.1, 0.1, 0.1]])
    assert lm.success_prob(q, eps, np.array([2]))[0] == pytest.approx(expit(0.6) * expit(-0.9))


def test_reinforcement_wave_starts_at_the_last_step():
    """Trained on N = 6 from scratch, q_r rises at step N first and then sweeps back (thesis 3.2)."""
    students = SequenceStudents(np.array([1.0]), 6, np.array([3]))
    first_rise = np.full(6, -1)
    for block in range(400):
        students.train(np.array([6]))
        for i in np.flatnonzero((students.q[0] > 1.0) & (first_rise < 0)):
            first_rise[i] = block
    assert np.all(first_rise >= 0), "every step is eventually reinforced"
    assert np.all(np.diff(first_rise) <= 0), f"later steps rise first: {first_rise}"
    assert first_rise[-1] < first_rise[0]


def test_extinction_wave_after_an_increment():
    """After mastering N = 3, moving to N = 4 first lowers q_r of the old last step (thesis 3.2)."""
    students = SequenceStudents(np.array([-1.0]), 4, np.array([11]))
    while not students.trained(np.array([3]))[0]:
        students.train(np.array([3]))
    before = students.q[0].copy()
    dips = []
    for _ in range(5):
        students.train(np.array([4]))
        dips.append(students.q[0, 2])
    assert min(dips) < before[2] - 0.1, "q_r[3] (1-based) dips once step 4 is added"
    assert students.q[0, 3] >= 0.0


def test_a_student_is_the_same_alone_or_in_a_batch():
    eps = np.array([-1.0, 0.5, 2.0])
    batch = SequenceStudents(eps, 5, np.array([7, 8, 9]))
    alone = SequenceStudents(eps[1:2], 5, np.array([8]))
    for level in [1, 2, 2, 3, 5, 5]:
        out_b = batch.train(np.full(3, level))
        out_a = alone.train(np.array([level]))
        np.testing.assert_array_equal(out_b[1:2], out_a)
    np.testing.assert_array_equal(batch.q[1], alone.q[0])


def test_heterogeneous_eps_draws_one_value_per_step():
    s = SequenceStudents.heterogeneous(np.zeros(200), 1.0, 10, np.arange(200))
    assert s.eps.shape == (200, 10)
    # 2000 draws from N(0, 1): mean within 4 standard errors (0.09) and sd within 10%.
    assert abs(s.eps.mean()) < 0.09
    assert 0.9 < s.eps.std() < 1.1
