"""Priors over the student model's static parameters, learned from the students taught before (issue 16).

A planner (``pomcp``, ``pomcp-robust``) meets a new student with a belief drawn
from its prior. By default that is the thesis's flat prior (``eps ~
U(eps_prior)``, ``lr ~ U(lr_prior)``, and for ``pomcp-robust`` ``lapse ~
U(lapse_prior)``). A cohort of students of one line is better served by the
distribution of those parameters over the students already taught: ``Prior``.

* ``Prior``: a mixture of diagonal Gaussians over the parameters in
  unconstrained coordinates (``eps`` as is; ``lr`` and ``lapse`` by their
  logit), plus a ``broad`` share drawn from the teacher's own flat prior, so a
  student unlike the cohort (an outlier) still has particles near its truth.
  It is a teacher parameter (``teacher.params.prior``), so a student's
  decisions stay a pure function of its config and transcript.
* ``draw``: the particles a belief starts from.
* ``posterior_samples``: a finished student's belief particles, the data a
  prior is fit on.
* ``fit_prior``: empirical Bayes over the students' posteriors. Each student's
  particles are samples from its posterior under the prior it started from;
  weighted by ``1 / prior_i`` they sample its likelihood, summarised by a mean
  and a variance per parameter; extreme deconvolution (EM with each student's
  measurement variance added to the component's) fits the mixture's weights,
  means and sds (each sd at least ``min_sd``; on fewer than ``COVER_BELOW``
  students, wide enough that each of them lies within its 5-95% range).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from . import rng
from .state import from_json

#: The static parameters a prior may cover, in their order.
PARAMS = ("eps", "lr", "lapse")
_LOGIT = {"lr", "lapse"}
_EDGE = 1e-4  # logits are taken of values clipped to [_EDGE, 1 - _EDGE]
MAX_COMPONENTS = 8

#: The teacher's flat prior per parameter: ``(low, high)``, uniform, or ``(low, high, "log")``, uniform in the
#: parameter's log (``pomcp-robust``'s learning rate).
Bounds = Mapping[str, tuple[float, float] | tuple[float, float, str]]


def flat_range(bounds: Bounds, name: str) -> tuple[float, float, bool]:
    """(low, high, uniform in log) of parameter ``name``'s flat prior (in log: a rate, ``lr`` or ``lapse``)."""
    b = bounds[name]
    log = len(b) > 2 and b[2] == "log"
    if log and (name not in _LOGIT or b[0] <= 0.0):
        raise ValueError(f"{name}: a log-uniform flat prior is for a rate with a low above 0, got {tuple(b)}")
    return float(b[0]), float(b[1]), log


def flat_draw(bounds: Bounds, name: str, u: np.ndarray) -> np.ndarray:
    """Parameter ``name`` drawn from its flat prior, given uniform numbers ``u`` in [0, 1)."""
    lo, hi, log = flat_range(bounds, name)
    if log:
        return np.exp(math.log(lo) + (math.log(hi) - math.log(lo)) * u)
    return lo + (hi - lo) * u


class PriorComponent(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    weight: float = Field(..., gt=0.0, le=1.0, description="share of the mixture (the weights sum to 1)")
    mean: tuple[float, ...] = Field(..., description="mean per parameter, in unconstrained coordinates (eps; "
                                                     "logit of lr and lapse)")
    sd: tuple[float, ...] = Field(..., description="sd per parameter, in the same coordinates")


class Prior(BaseModel):
    """A mixture of diagonal Gaussians over ``params``, and a ``broad`` share of the teacher's flat prior."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    params: tuple[str, ...] = Field(..., min_length=1, max_length=len(PARAMS),
                                    description=f"the parameters covered, a subset of {list(PARAMS)} in that order")
    components: tuple[PriorComponent, ...] = Field(..., min_length=1, max_length=MAX_COMPONENTS)
    broad: float = Field(0.2, ge=0.0, lt=1.0, description="share of the belief's particles drawn from the "
                                                          "teacher's flat prior instead (robustness to outliers)")

    @model_validator(mode="after")
    def _check(self):
        if list(self.params) != [p for p in PARAMS if p in self.params]:
            raise ValueError(f"params: a subset of {list(PARAMS)} in that order, got {list(self.params)}")
        d = len(self.params)
        for c in self.components:
            if len(c.mean) != d or len(c.sd) != d:
                raise ValueError(f"components: each mean and sd has {d} values, one per parameter")
            if not all(math.isfinite(x) for x in (*c.mean, *c.sd)) or min(c.sd) <= 0.0:
                raise ValueError("components: means finite and sds positive")
        if abs(sum(c.weight for c in self.components) - 1.0) > 1e-6:
            raise ValueError("components: the weights must sum to 1")
        return self


def to_free(name: str, x: np.ndarray) -> np.ndarray:
    """Values of parameter ``name`` in unconstrained coordinates."""
    if name not in _LOGIT:
        return np.asarray(x, dtype=np.float64)
    p = np.clip(np.asarray(x, dtype=np.float64), _EDGE, 1.0 - _EDGE)
    return np.log(p) - np.log1p(-p)


def from_free(name: str, z: np.ndarray) -> np.ndarray:
    return z if name not in _LOGIT else 1.0 / (1.0 + np.exp(-z))


def draw(prior: Prior, bounds: Bounds, keys: np.ndarray, m: int) -> dict[str, np.ndarray]:
    """``m`` particles per key (shape ``keys.shape + (m,)``) of each parameter of ``prior``: a ``broad`` share
    from the teacher's flat prior (``bounds``), the rest from the mixture, clipped into ``bounds``."""
    d = len(prior.params)
    pick = rng.uniform(rng.key(keys, 0), (m,))
    z = rng.normal(rng.key(keys, 1), (m, d))
    flat = rng.uniform(rng.key(keys, 2), (m, d))
    cum = np.cumsum([c.weight for c in prior.components])
    comp = np.minimum(np.searchsorted(cum, (pick - prior.broad) / (1.0 - prior.broad), side="right"),
                      len(cum) - 1)
    mean = np.array([c.mean for c in prior.components])[comp]
    sd = np.array([c.sd for c in prior.components])[comp]
    out = {}
    for j, name in enumerate(prior.params):
        lo, hi, _ = flat_range(bounds, name)
        x = np.clip(from_free(name, mean[..., j] + sd[..., j] * z[..., j]), lo, hi)
        out[name] = np.where(pick < prior.broad, flat_draw(bounds, name, flat[..., j]), x)
    return out


def log_density(prior: Prior | None, bounds: Bounds, params: Sequence[str], free: np.ndarray) -> np.ndarray:
    """Log density, in unconstrained coordinates, of points ``free`` (shape (n, len(params))) under ``prior``
    (None: the flat prior within ``bounds``); ``params`` names the columns."""
    log_flat = np.zeros(len(free))
    for j, name in enumerate(params):
        lo, hi, log = flat_range(bounds, name)
        if log:  # density 1 / (x (ln hi - ln lo)) in x
            log_flat -= math.log(math.log(hi) - math.log(lo))
        else:
            log_flat -= math.log(hi - lo)
        if name in _LOGIT:  # the Jacobian of the logit: dp/dz = p (1 - p); with the log density's 1 / p
            p = from_free(name, free[:, j])
            log_flat += np.log1p(-p) + (0.0 if log else np.log(p))
    if prior is None:
        return log_flat
    cols = [list(params).index(p) for p in prior.params]
    g = _log_mixture(prior.components, free[:, cols])
    return np.logaddexp(math.log(prior.broad) + log_flat if prior.broad > 0 else -np.inf,
                        math.log1p(-prior.broad) + g)


def _log_mixture(components: Sequence[PriorComponent], x: np.ndarray) -> np.ndarray:
    parts = [math.log(c.weight) + _log_normal(x, np.array(c.mean), np.array(c.sd)) for c in components]
    return np.logaddexp.reduce(np.stack(parts), axis=0)


def _log_normal(x: np.ndarray, mean: np.ndarray, sd: np.ndarray) -> np.ndarray:
    return -0.5 * (((x - mean) / sd) ** 2).sum(axis=1) - np.log(sd).sum() - 0.5 * len(sd) * math.log(2 * math.pi)


def posterior_samples(state: Mapping[str, Any], params: Sequence[str]) -> np.ndarray:
    """A stored planner state's belief particles, shape (particles, len(params)), in unconstrained
    coordinates. KeyError when the state has no belief over one of ``params``."""
    batch = from_json(dict(state))
    return np.stack([to_free(p, batch[p][0]) for p in params], axis=1)


def fit_prior(samples: Sequence[np.ndarray], started_from: Sequence[Prior | None], bounds: Bounds,
              params: Sequence[str], *, components: int = 1, broad: float = 0.2, min_sd: float = 0.1,
              iterations: int = 200) -> Prior:
    """Empirical Bayes: the mixture of ``components`` Gaussians from which the students' parameters were drawn.

    ``samples[i]``: student i's posterior particles (``posterior_samples``), drawn under the prior
    ``started_from[i]`` (None: the flat prior within ``bounds``). Each student's likelihood is recovered from
    its particles by importance weights ``1 / started_from[i]`` and summarised by its mean and variance per
    parameter (``likelihood_summary``); the mixture is then fit to those noisy measurements by extreme
    deconvolution (Bovy, Hogg & Roweis 2011: EM in which each student's measurement variance is added to the
    component's), so the fitted sds are the spread of the students' parameters, not of their posteriors.

    Why not EM on the particles themselves: a mixture of point masses makes the Monte-Carlo likelihood
    unbounded as a component narrows onto nearby particles of several students (the NPMLE's collapse), and
    filter particles are resampled duplicates. One component (the default) with ``min_sd`` as the floor of
    every sd and ``broad`` of the flat prior beside it is the robust choice for one line; ``components`` = 2
    for a cohort of two lines. Deterministic: components start at quantiles of the students' first
    parameter, no random restarts."""
    if not samples:
        raise ValueError("fit_prior: no students to fit on")
    if len(samples) != len(started_from):
        raise ValueError(f"fit_prior: {len(samples)} students' samples but {len(started_from)} priors they "
                         "started from; give one prior (or None) per student")
    if not 1 <= components <= MAX_COMPONENTS:
        raise ValueError(f"fit_prior: components must be 1..{MAX_COMPONENTS}, not {components}")
    params = tuple(params)
    y, v = np.array([likelihood_summary(s, p, bounds, params) for s, p in zip(samples, started_from,
                                                                               strict=True)]).transpose(1, 0, 2)
    n, k = len(y), max(1, min(components, len(samples)))
    order = np.argsort(y[:, 0])
    mu = np.array([y[order[int((c + 0.5) * n / k)]] for c in range(k)])
    var = np.tile(np.maximum(y.var(axis=0), min_sd**2), (k, 1))
    w = np.full(k, 1.0 / k)
    for _ in range(iterations):
        t = var[None, :, :] + v[:, None, :]  # (student, component, param): the measurement's total variance
        log_r = np.log(w)[None, :] - 0.5 * (((y[:, None, :] - mu[None]) ** 2) / t + np.log(t)).sum(axis=2)
        r = np.exp(log_r - log_r.max(axis=1, keepdims=True))
        r /= r.sum(axis=1, keepdims=True)
        gain = var[None] / t
        b = mu[None] + gain * (y[:, None, :] - mu[None])  # each student's parameter given its component
        cov = var[None] * (1.0 - gain)
        mass = np.maximum(r.sum(axis=0), 1e-12)
        mu_new = (r[:, :, None] * b).sum(axis=0) / mass[:, None]
        var_new = np.maximum((r[:, :, None] * ((b - mu_new[None]) ** 2 + cov)).sum(axis=0) / mass[:, None],
                             min_sd**2)
        done = np.allclose(mu_new, mu, atol=1e-7) and np.allclose(var_new, var, atol=1e-7)
        w, mu, var = mass / mass.sum(), mu_new, var_new
        if done:
            break
    w = np.maximum(w, 1e-9)
    w /= w.sum()
    sd = np.sqrt(var)
    if n < COVER_BELOW:
        sd = _covering(sd, mu, r, np.array([s.mean(axis=0) for s in samples]))
    comps = tuple(PriorComponent(weight=float(w[c]), mean=tuple(map(float, mu[c])),
                                 sd=tuple(map(float, sd[c]))) for c in range(k))
    return Prior(params=params, components=comps, broad=broad)


#: A fit on fewer students than this holds every one of them within its 5-95% range (``COVER_Z`` sds).
#: From this many on, the deconvolution is left as it is: a student's posterior mean carries its measurement
#: noise as well as the population's spread, so of n students about n / 10 lie outside the population's own
#: 5-95% range, and widening the prior to hold them all would fit the noise, not the line.
COVER_BELOW, COVER_Z = 10, 1.6449


def _covering(sd: np.ndarray, mu: np.ndarray, r: np.ndarray, posterior_means: np.ndarray) -> np.ndarray:
    """The components' sds, widened where needed so that each student's posterior mean lies within the 5-95%
    range of the component that claims it most (``r``: the students' responsibilities).

    Why: with few students, or students whose beliefs are broad, the deconvolution can fit a component
    narrower than the spread of the very students it was fit on (their measurement variances explain the
    spread away), and a prior that puts a student it learned from in its far tail would start the next
    student of that line with no particles near it. Widening is a shrinkage toward the flat prior, which
    covers everything; with many students it changes nothing."""
    sd = sd.copy()
    owner = r.argmax(axis=1)
    for c in range(len(sd)):
        mine = posterior_means[owner == c]
        if len(mine):
            sd[c] = np.maximum(sd[c], np.abs(mine - mu[c]).max(axis=0) / COVER_Z)
    return sd


def likelihood_summary(samples: np.ndarray, started_from: Prior | None, bounds: Bounds, params: Sequence[str]
                       ) -> tuple[np.ndarray, np.ndarray]:
    """(mean, variance) per parameter of one student's likelihood: its posterior particles importance-weighted
    by ``1 / started_from`` (the prior divided out). The variance is floored at 1e-4 (a belief that collapsed
    onto one particle is a measurement of finite precision, not an exact one)."""
    lw = -log_density(started_from, bounds, params, samples)
    wt = np.exp(lw - lw.max())
    wt /= wt.sum()
    mean = wt @ samples
    return mean, np.maximum(wt @ (samples - mean) ** 2, 1e-4)
