"""Learned priors (issue 16): the fit recovers a population from students' posteriors; draws; refusals.

The synthetic students: parameters theta_i ~ N(mu, sigma) per coordinate (free
coordinates), a Gaussian likelihood of sd tau around a noisy measurement, and
posterior particles drawn by importance resampling from the prior each student
started from (with replacement, so particles repeat as a filter's do). With
n = 40 students the fitted mean has a standard error of sqrt((sigma^2 + tau^2)
/ n) ~ 0.1 and the fitted sd one of about 0.1; the tolerances are 3 of them.
Seeds are fixed.
"""

import hashlib
import json
import math

import numpy as np
import pytest
from pydantic import ValidationError

from server.teaching import priors, rng
from server.teaching.config import StudentConfig, TeacherSpec, resolve_config
from server.teaching.curriculum import DiscreteCurriculum
from server.teaching.priors import Prior, PriorComponent, fit_prior
from server.teaching.teachers import make_teacher

BOUNDS = {"eps": (-5.0, 5.0), "lr": (0.0, 1.0), "lapse": (0.0, 0.3)}
PARAMS = ("eps", "lr")
MU = np.array([-1.5, math.log(0.08 / 0.92)])
SIGMA = np.array([0.4, 0.3])
TAU = np.array([0.5, 0.3])


def _students(n, seed, started_from=None, mu=MU, m=500):
    """Posterior particles of n students of the population N(mu, SIGMA), each started from ``started_from``."""
    r = np.random.default_rng(seed)
    out = []
    for i in range(n):
        y = mu + SIGMA * r.standard_normal(2) + TAU * r.standard_normal(2)
        if started_from is None:
            x = np.column_stack([r.uniform(-5, 5, 20000), priors.to_free("lr", r.uniform(0, 1, 20000))])
        else:
            d = priors.draw(started_from, BOUNDS, np.array([seed * 1000 + i], dtype=np.uint64), 20000)
            x = np.column_stack([d["eps"][0], priors.to_free("lr", d["lr"][0])])
        lw = -0.5 * (((x - y) / TAU) ** 2).sum(axis=1)
        w = np.exp(lw - lw.max())
        out.append(x[r.choice(len(x), m, p=w / w.sum())])
    return out


def _one(prior):
    (c,) = prior.components
    return np.array(c.mean), np.array(c.sd)


def test_the_fit_recovers_the_population_from_flat_prior_posteriors():
    mean, sd = _one(fit_prior(_students(40, 1), [None] * 40, BOUNDS, PARAMS))
    np.testing.assert_allclose(mean, MU, atol=0.3)
    np.testing.assert_allclose(sd, SIGMA, atol=0.3)
    assert np.all(sd > 0.2)  # the population's spread, not collapsed onto the floor (the particle EM's failure)


def test_the_fit_divides_out_a_learned_prior_the_students_started_from():
    # A prior off the population (mean 1 sd high in eps, half the sd): posteriors under it lean toward it; the
    # fit, dividing it out, still finds the population.
    started = Prior(params=PARAMS, components=(PriorComponent(weight=1.0, mean=tuple(MU + np.array([0.4, 0.0])),
                                                              sd=(0.25, 0.2)),), broad=0.2)
    mean, sd = _one(fit_prior(_students(40, 2, started), [started] * 40, BOUNDS, PARAMS))
    np.testing.assert_allclose(mean, MU, atol=0.3)
    np.testing.assert_allclose(sd, SIGMA, atol=0.3)


def test_one_outlier_student_moves_the_fit_little_and_keeps_particles_near_itself():
    samples = _students(40, 1)
    base_mean, _ = _one(fit_prior(samples, [None] * 40, BOUNDS, PARAMS))
    outlier = _students(1, 3, mu=MU + 5 * SIGMA)
    prior = fit_prior(samples + outlier, [None] * 41, BOUNDS, PARAMS)
    mean, _ = _one(prior)
    assert np.all(np.abs(mean - base_mean) < 0.15)  # 5 sigma / 41 students = 0.05 and 0.04
    # The broad share puts particles near an animal far out: at the outlier's own values, the prior's density
    # is at least ``broad`` times the flat prior's.
    far = outlier[0].mean(axis=0, keepdims=True)
    assert priors.log_density(prior, BOUNDS, PARAMS, far)[0] >= (math.log(prior.broad)
                                                                 + priors.log_density(None, BOUNDS, PARAMS, far)[0])


def test_the_fit_is_deterministic_and_two_components_find_two_lines():
    samples = _students(30, 4) + _students(30, 5, mu=MU + np.array([2.0, 1.0]))
    a = fit_prior(samples, [None] * 60, BOUNDS, PARAMS, components=2)
    assert a == fit_prior(samples, [None] * 60, BOUNDS, PARAMS, components=2)
    means = sorted(c.mean[0] for c in a.components)
    assert means == pytest.approx([MU[0], MU[0] + 2.0], abs=0.35)
    assert sorted(c.weight for c in a.components) == pytest.approx([0.5, 0.5], abs=0.1)  # sd of a share 0.065


def test_a_draw_takes_the_broad_share_from_the_flat_prior():
    prior = Prior(params=("eps", "lr", "lapse"), broad=0.25,
                  components=(PriorComponent(weight=1.0, mean=(-1.5, -2.4, -3.0), sd=(0.01, 0.01, 0.01)),))
    d = priors.draw(prior, BOUNDS, rng.key(np.array([7], dtype=np.uint64), 1), 20000)
    assert {k: v.shape for k, v in d.items()} == {"eps": (1, 20000), "lr": (1, 20000), "lapse": (1, 20000)}
    off = np.abs(d["eps"][0] + 1.5) > 0.1
    # flat draws within 0.1 of -1.5: 2% of them; the share's sd over 20000 draws is 0.003
    assert off.mean() == pytest.approx(0.25 * 0.98, abs=0.015)
    assert np.all((d["lapse"] >= 0.0) & (d["lapse"] <= 0.3))  # clipped into the teacher's flat range
    np.testing.assert_array_equal(d["eps"], priors.draw(prior, BOUNDS, rng.key(np.array([7], dtype=np.uint64),
                                                                                1), 20000)["eps"])


@pytest.mark.parametrize("bad, message", [
    ({"params": ["lr", "eps"]}, "in that order"),
    ({"components": [{"weight": 0.5, "mean": [0, 0], "sd": [1, 1]}]}, "sum to 1"),
    ({"components": [{"weight": 1.0, "mean": [0], "sd": [1, 1]}]}, "one per parameter"),
    ({"components": [{"weight": 1.0, "mean": [0, 0], "sd": [1, 0]}]}, "sds positive"),
    ({"broad": 1.0}, "broad"),
])
def test_a_bad_prior_is_refused_with_what_is_wrong(bad, message):
    good = {"params": ["eps", "lr"], "components": [{"weight": 1.0, "mean": [0, 0], "sd": [1, 1]}]}
    with pytest.raises(ValidationError, match=message):
        Prior.model_validate({**good, **bad})


def test_a_prior_over_a_parameter_the_teacher_does_not_have_is_refused():
    lapse = {"params": ["lapse"], "components": [{"weight": 1.0, "mean": [-3.0], "sd": [0.5]}]}
    with pytest.raises(ValueError, match=r"this teacher's belief covers \['eps', 'lr'\]"):
        make_teacher("pomcp", {"prior": lapse})
    assert make_teacher("pomcp-robust", {"prior": lapse}).config.prior.params == ("lapse",)


@pytest.mark.parametrize("args, message", [
    (([], []), "no students"),
    (([np.zeros((3, 2))], []), "one prior"),
])
def test_fit_prior_refuses_what_it_cannot_fit(args, message):
    with pytest.raises(ValueError, match=message):
        fit_prior(*args, BOUNDS, PARAMS)
    with pytest.raises(ValueError, match="components"):
        fit_prior([np.zeros((3, 2))], [None], BOUNDS, PARAMS, components=0)


@pytest.mark.parametrize("teacher", ["pomcp", "pomcp-robust"])
def test_a_config_without_a_prior_dumps_and_hashes_as_before_and_one_with_a_prior_differs(teacher):
    def digest(params):
        config = resolve_config(StudentConfig(curriculum=DiscreteCurriculum(levels=5), seed=3,
                                              teacher=TeacherSpec(name=teacher, params=params)))
        dump = config.model_dump(mode="json")
        return dump, hashlib.sha256(json.dumps(dump, sort_keys=True).encode()).hexdigest()

    dump, plain = digest({})
    assert "prior" not in dump["teacher"]["params"]
    assert digest({"prior": None})[1] == plain
    prior = {"params": ["eps", "lr"], "components": [{"weight": 1.0, "mean": [-1.5, -2.4], "sd": [0.4, 0.3]}]}
    with_prior, other = digest({"prior": prior})
    assert other != plain and with_prior["teacher"]["params"]["prior"]["broad"] == 0.2


def test_a_teacher_with_a_prior_starts_from_it_and_without_one_from_the_flat_prior():
    prior = {"params": ["eps", "lr"], "broad": 0.0,
             "components": [{"weight": 1.0, "mean": [-1.5, math.log(0.08 / 0.92)], "sd": [0.1, 0.1]}]}
    flat = make_teacher("pomcp", {"particles": 2000}).init(DiscreteCurriculum(levels=5), 11)
    learned = make_teacher("pomcp", {"particles": 2000, "prior": prior}).init(DiscreteCurriculum(levels=5), 11)
    e_flat, e_learned = (priors.posterior_samples(s, ("eps",))[:, 0] for s in (flat, learned))
    assert e_flat.std() > 2.5  # U(-5, 5): sd 2.89
    assert e_learned.mean() == pytest.approx(-1.5, abs=0.02) and e_learned.std() == pytest.approx(0.1, abs=0.01)


@pytest.mark.parametrize("bounds", [{"lr": (0.0, 1.0)}, {"lr": (0.01, 1.0, "log")}, {"lr": (0.05, 0.5)}])
def test_the_flat_prior_is_a_density_in_free_coordinates_and_draws_as_it_says(bounds):
    """The flat prior (uniform, or uniform in log: pomcp-robust's learning rate) integrates to 1 over the logit
    (so the fit divides it out correctly), and a prior's broad share is drawn from it."""
    z = np.linspace(-12, 12, 200_001)
    density = np.exp(priors.log_density(None, bounds, ["lr"], z[:, None]))
    lo, hi, log = priors.flat_range(bounds, "lr")
    inside = (priors.from_free("lr", z) >= lo) & (priors.from_free("lr", z) <= hi)
    assert abs(float(np.sum(density * inside) * (z[1] - z[0])) - 1.0) < 2e-3
    prior = priors.Prior(params=("lr",), components=(priors.PriorComponent(weight=1.0, mean=(-2.0,), sd=(0.3,)),),
                         broad=0.99)
    lr = priors.draw(prior, bounds, rng.key(np.array([5], dtype=np.uint64)), 20_000)["lr"][0]
    median = np.sqrt(lo * hi) if log else (lo + hi) / 2
    assert abs(float(np.median(lr)) - median) < 0.03 * (hi - lo) + 0.01


def _covers(prior: Prior, samples) -> bool:
    """Every student's posterior mean within the 5-95% range of the fitted component, per parameter."""
    (c,) = prior.components
    mean, sd = np.array(c.mean), np.array(c.sd)
    return all(np.all(np.abs(s.mean(axis=0) - mean) <= priors.COVER_Z * sd + 1e-9) for s in samples)


def _broad_students(means, sds, seed):
    """Students whose beliefs are broad (a few trials each), as the two graduated mice of a small lab."""
    r = np.random.default_rng(seed)
    return [np.column_stack([np.clip(m + s * r.standard_normal(400), -5, 5),
                             priors.to_free("lr", np.clip(0.08 + 0.02 * r.standard_normal(400), 1e-3, 1))])
            for m, s in zip(means, sds, strict=True)]


@pytest.mark.parametrize("n", [2, 3, 5])
def test_a_fit_on_a_few_students_never_puts_one_of_them_outside_its_range(n):
    # The reported case: two mice with posterior eps means 0.31 (sd 2.12) and 2.15 (sd 1.62); then more.
    means, sds = [0.31, 2.15, -1.0, 1.2, 0.6][:n], [2.12, 1.62, 1.0, 1.8, 0.7][:n]
    for started in (None, Prior(params=PARAMS, components=(PriorComponent(weight=1.0, mean=(3.5, -2.4),
                                                                           sd=(0.3, 0.3)),), broad=0.2)):
        samples = _broad_students(means, sds, seed=n)
        prior = fit_prior(samples, [started] * n, BOUNDS, PARAMS)
        assert _covers(prior, samples), prior
