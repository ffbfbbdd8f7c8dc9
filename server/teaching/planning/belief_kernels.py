"""The particle filter of the planning teachers' belief, compiled with numba (thesis 3.4, B.3).

``belief_update`` is one filter step on a real block, over the learner of ``pomcp_kernels`` (the same
episodes, the same SplitMix64 stream): each particle is jittered (eps), propagated through the block
*conditioned on the observed outcomes* and weighted by the exact probability of that transcript; then the
particles are resampled.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from .pomcp_kernels import _episode, _normal, _sigmoid, _uniform


class Rejuvenated(NamedTuple):
    """What a filter step starts from: each particle's eps, learning rate and per-level eps offsets, and the
    sd of the jitter each gets (``belief_update``)."""

    eps: np.ndarray
    lr: np.ndarray
    off: np.ndarray
    eps_jitter: float
    lr_jitter: float = 0.0
    off_jitter: float = 0.0


@njit(cache=True, nogil=True, error_model="numpy")
def belief_update(bq, beps, blr, blapse, boff, n_levels, level, outcomes, jitter, lr_jitter, off_jitter, lr_lo, lr_hi,
                  forget, reward, st, out_q, out_eps, out_lr, out_lapse, out_off):
    """One filter step for a block of ``outcomes`` observed at ``level``; writes the new belief to ``out_*``.

    Each particle's eps is jittered (thesis B.3 reinvigoration, before the block as
    the reference's root jitter is), then each episode is simulated conditioned on
    its observed outcome: the halting uniform is drawn from ``[0, S)`` for a success
    and from ``[S, 1)`` for a failure, ``S`` being the particle's success
    probability before the episode, and the particle's log-weight gains ``log S``
    or ``log(1 - S)``. The propagated particles are resampled systematically by
    weight. Returns ``(ess, degenerate)``: the effective sample size as a fraction
    of the particles, and 1 when every weight was zero (then all particles are
    kept with equal weight).

    ``boff[j]`` is particle ``j``'s per-level eps offset (the step ``i`` of an
    episode succeeds with ``sigma(q[i] + eps + off[i])``; zeros for the thesis
    learner). Four extensions, each off at 0 (then no random number is drawn for it, so the
    thesis model keeps its stream exactly): ``lr_jitter`` rejuvenates the learning
    rate too (``lr * exp(N(0, lr_jitter))``, reflected into ``[lr_lo, lr_hi]``); a
    particle's ``lapse`` rate makes a success ``(1 - lapse) S`` likely and a failure
    ``lapse + (1 - lapse)(1 - S)``, and a failure is then a lapse (nothing learned) with
    probability ``lapse / (lapse + (1 - lapse)(1 - S))``; and with probability
    ``forget`` a particle forgets before the block: every ``q`` is scaled by one
    ``U(0, 1)`` factor (a jump the filter keeps only where the outcomes call for it,
    e.g. after a long break); ``off_jitter`` rejuvenates the offsets of levels 2 and
    up (``N(0, off_jitter)`` each; level 1's stays 0, so eps remains its bias).

    ``n_levels`` is the student's own curriculum length: the arrays may be wider (a batch padded to its longest
    curriculum), and the offsets' jitter is drawn for the student's levels only, so that a student draws the same
    numbers in a padded batch (the benchmarks) as alone (the daemon).
    """
    m, n_max = bq.shape
    t = outcomes.shape[0]
    prop_q = np.empty((m, n_max))
    prop_eps = np.empty(m)
    prop_lr = np.empty(m)
    prop_off = np.empty((m, n_max))
    logw = np.empty(m)
    q = np.empty(n_max)
    p = np.empty(n_max)
    off = np.empty(n_max)
    for j in range(m):
        eps = beps[j] + jitter * _normal(st) if jitter > 0.0 else np.float64(beps[j])
        lr = np.float64(blr[j])
        if lr_jitter > 0.0:
            lr = _reflect(lr * math.exp(lr_jitter * _normal(st)), lr_lo, lr_hi)
        lapse = np.float64(blapse[j])
        for i in range(n_max):
            q[i] = bq[j, i]
            off[i] = boff[j, i]
        if off_jitter > 0.0:
            for i in range(1, n_levels):
                off[i] += off_jitter * _normal(st)
        if forget > 0.0 and _uniform(st) < forget:
            kept = _uniform(st)
            for i in range(n_max):
                q[i] *= kept
        for i in range(level):
            p[i] = _sigmoid(q[i] + eps + off[i])
        ll = 0.0
        for e in range(t):
            s = 1.0
            for i in range(level):
                s *= p[i]
            u = _uniform(st)
            if outcomes[e] != 0:
                ll += math.log(s * (1.0 - lapse)) if s > 0.0 and lapse < 1.0 else -math.inf
                u = u * s
            else:
                fail = lapse + (1.0 - lapse) * (1.0 - s)
                ll += math.log(fail) if fail > 0.0 else -math.inf
                if lapse > 0.0 and _uniform(st) * fail < lapse:
                    continue  # a lapse: the learner took nothing from this episode
                u = s + u * (1.0 - s)
            _episode(q, p, eps, off, lr, level, reward, u)
        for i in range(n_max):
            prop_q[j, i] = q[i]
            prop_off[j, i] = off[i]
        prop_eps[j] = eps
        prop_lr[j] = lr
        logw[j] = ll

    top = -math.inf
    for j in range(m):
        top = max(top, logw[j])
    degenerate = 0
    w = np.empty(m)
    if top == -math.inf:
        degenerate = 1
        w[:] = 1.0
    else:
        for j in range(m):
            w[j] = math.exp(logw[j] - top)
    total, total_sq = 0.0, 0.0
    for j in range(m):
        total += w[j]
        total_sq += w[j] * w[j]
    ess = total * total / total_sq / m

    # Systematic resampling: one uniform offset, m evenly spaced positions.
    u0 = _uniform(st)
    cum = w[0]
    k = 0
    for j in range(m):
        target = (u0 + j) / m * total
        while cum <= target and k < m - 1:
            k += 1
            cum += w[k]
        for i in range(n_max):
            out_q[j, i] = prop_q[k, i]
            out_off[j, i] = prop_off[k, i]
        out_eps[j] = prop_eps[k]
        out_lr[j] = prop_lr[k]
        out_lapse[j] = blapse[k]
    return ess, degenerate


@njit(cache=True, inline="always", error_model="numpy")
def _reflect(x, lo, hi):
    """``x`` folded back into ``[lo, hi]`` (a jittered parameter stays inside its prior's support)."""
    width = hi - lo
    if width <= 0.0:
        return lo
    y = (x - lo) % (2.0 * width)
    return lo + (y if y <= width else 2.0 * width - y)
