"""Counter-based random numbers: pure, shape-stable, and uniform enough."""

import numpy as np
import pytest

from server.teaching import rng


def test_draws_are_a_pure_function_of_key_and_position():
    k = rng.key(np.arange(5), 3, 9)
    np.testing.assert_array_equal(rng.uniform(k, (2, 7)), rng.uniform(k, (2, 7)))
    assert not np.array_equal(rng.uniform(rng.key(np.arange(5), 3, 10), (2, 7)), rng.uniform(k, (2, 7)))


def test_a_prefix_of_a_larger_draw_equals_the_smaller_draw():
    k = rng.key(np.array([1, 2]), 4)
    big = rng.uniform(k, (3, 4, 1000))
    np.testing.assert_array_equal(big[:, :2, :3, :10], rng.uniform(k, (2, 3, 10)))
    np.testing.assert_array_equal(rng.normal(k, (4, 50))[:, :3, :7], rng.normal(k, (3, 7)))


def test_one_key_per_student_gives_the_same_numbers_in_any_batch():
    alone = rng.uniform(rng.key(np.array([42]), 1, 5), (10,))
    batch = rng.uniform(rng.key(np.array([7, 42, 9]), 1, np.array([5, 5, 5])), (10,))
    np.testing.assert_array_equal(alone[0], batch[1])


def test_uniform_and_normal_moments():
    u = rng.uniform(rng.key(np.arange(100)), (1000,))
    assert u.min() >= 0.0 and u.max() < 1.0
    # 100 000 uniforms: mean within 5 standard errors (0.0009 each) of 1/2, variance of 1/12 within 2%.
    assert abs(u.mean() - 0.5) < 0.0046
    assert abs(u.var() - 1 / 12) < 0.02 / 12
    z = rng.normal(rng.key(np.arange(100)), (1000,))
    assert abs(z.mean()) < 0.016 and abs(z.std() - 1) < 0.01


def test_shapes_beyond_the_index_layout_are_refused():
    with pytest.raises(ValueError, match="axes"):
        rng.uniform(rng.key(1), (2, 2, 2, 2))
