"""Each estimator against hand-computed values; the particle filter's no-match fallback."""

import json
import math

import numpy as np
import pytest

from server.teaching import state as codec
from server.teaching.estimators import (
    BetaWindowEstimator,
    EMAEstimator,
    ParticleFilterEstimator,
    make_estimator,
)

ONE = np.array([1])


def _update(est, state, level, outcomes, step=0):
    return est.update_batch(state, np.array([level]), np.array([outcomes]), np.array([step]))


def test_ema_weights_the_past_by_the_discount():
    est = EMAEstimator()
    s = _update(est, est.init_batch(ONE, ONE), 1, [1, 0, 1])
    # 0 -> 0.2 -> 0.16 -> 0.2 + 0.8 * 0.16
    assert est.success(s)[0] == pytest.approx(0.2 + 0.8 * 0.16)
    s = _update(est, s, 2, [1])  # not reset when the level changes
    assert est.success(s)[0] == pytest.approx(0.2 + 0.8 * (0.2 + 0.8 * 0.16))


def test_beta_window_bounds_from_tau_and_conf():
    est = BetaWindowEstimator()
    assert (est.k_low, est.k_high) == (12, 36)


def test_beta_window_needs_thirteen_straight_successes():
    """P(s > 0.95 | k ones) = 1 - 0.95^(k+1): 0.487 at k = 12, 0.512 at k = 13."""
    est = BetaWindowEstimator()
    s = _update(est, est.init_batch(ONE, ONE), 1, [1] * 12)
    assert not est.mastered(s)[0]
    assert est.summary(s)["p_above_tau"][0] == pytest.approx(1 - 0.95**13)
    assert est.success(s)[0] == pytest.approx(13 / 14)
    s = _update(est, s, 1, [1])
    assert est.mastered(s)[0]
    assert est.summary(s)["p_above_tau"][0] == pytest.approx(1 - 0.95**14)


def test_beta_window_forgets_when_the_level_changes():
    est = BetaWindowEstimator()
    s = _update(est, est.init_batch(ONE, ONE), 1, [1] * 20)
    assert est.mastered(s)[0]
    s = _update(est, s, 2, [1, 1, 1])
    assert s["count"][0] == 3 and not est.mastered(s)[0]


def test_beta_window_with_a_failure_among_many_successes():
    """One failure in the last 36: some window k in [12, 36] still decides; check one by hand."""
    est = BetaWindowEstimator()
    s = _update(est, est.init_batch(ONE, ONE), 1, [0] + [1] * 12)
    # Windows: k = 12 -> 12 ones (0.487); k = 13 -> 12 ones and a zero.
    from scipy.special import betainc
    p13 = 1 - betainc(13, 2, 0.95)
    assert est.summary(s)["p_above_tau"][0] == pytest.approx(max(1 - 0.95**13, p13))
    assert not est.mastered(s)[0]


def _two_kinds_of_particles(est, n_levels=1):
    s = est.init_batch(np.array([n_levels]), ONE)
    m = s["eps"].shape[1]
    s["eps"] = np.where(np.arange(m) % 2 == 0, 20.0, -20.0).astype(np.float32)[None, :]
    return s


def test_particle_filter_keeps_only_particles_that_reproduce_the_transcript():
    est = ParticleFilterEstimator({"n_particles": 100, "jitter_sd": 0.0})
    s = _update(est, _two_kinds_of_particles(est), 1, [1, 1, 1])
    assert np.all(s["eps"] == 20.0)  # the always-failing half cannot produce three successes
    assert s["fallbacks"][0] == 0
    assert est.mastered(s, 0.95)[0]
    s = _update(est, _two_kinds_of_particles(est), 1, [0, 0, 0])
    assert np.all(s["eps"] == -20.0)
    assert not est.mastered(s, 0.95)[0]


def test_particle_filter_falls_back_to_likelihood_weighting_when_nothing_matches():
    est = ParticleFilterEstimator({"n_particles": 100, "jitter_sd": 0.0})
    s = est.init_batch(ONE, ONE)
    # Every particle always succeeds; a mixed transcript is impossible under all of them.
    s["eps"] = np.linspace(15, 25, 100, dtype=np.float32)[None, :]
    s = _update(est, s, 1, [1, 0, 1])
    assert s["fallbacks"][0] == 1
    assert np.all(np.isfinite(s["eps"])) and s["eps"].shape == (1, 100)
    # The least confident particles are the most likely to fail once: resampling favours them.
    assert s["eps"].mean() < 20.0


def test_particle_filter_prior_and_serialisation():
    est = ParticleFilterEstimator()
    s = est.init_batch(np.array([10]), np.array([5]))
    assert s["q"].shape == (1, 1000, 10) and s["q"].dtype == np.float32
    assert s["eps"].min() >= -5.0 and s["eps"].max() < 5.0
    assert abs(float(s["eps"].mean())) < 0.3  # U(-5, 5): sd of the mean of 1000 is 0.09
    s = _update(est, s, 1, [1, 0, 1])
    doc = json.loads(json.dumps(codec.to_json(s)))
    back = codec.from_json(doc)
    for k in s:
        np.testing.assert_array_equal(back[k], s[k])
        assert back[k].dtype == s[k].dtype


def test_unknown_estimator_and_bad_parameter_are_refused():
    with pytest.raises(ValueError, match="no-such"):
        make_estimator("no-such")
    with pytest.raises(ValueError, match="n_particles"):
        make_estimator("particle", {"n_particles": 1})
    with pytest.raises(ValueError, match="discount"):
        make_estimator("ema", {"discount": 1.5})
    assert math.isclose(make_estimator("ema", {"discount": 0.5}).config.discount, 0.5)
