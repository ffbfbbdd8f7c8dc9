"""The thesis sequence learner (thesis 3.1, eq. 3.1-3.3; reference section 2.1), vectorised.

A student on a task of length ``n`` starts at step 0 and at each step ``i`` moves
forward with probability ``sigma(q_i)``, ``q_i = q_r[i] + eps[i]``; halting ends the
episode with no reward, reaching the end pays ``R``. Only ``q_r`` is learned, by
expected SARSA with ``gamma = 1``::

    moved i -> i+1 < n :  q_r[i] += lr * (sigma(q_{i+1}) * q_r[i+1] - q_r[i])
    moved i -> n       :  q_r[i] += lr * (R - q_r[i])
    halted at i        :  no update

Each state is left at most once per episode and every update reads the value of
the *next* state, which that episode has not touched yet, so one episode is one
vectorised update from the pre-episode values. The same functions serve the
simulated students (shape ``(B, L)``), the particle filter (``(B, M, L)``) and the
tests: any leading shape works; the last axis is the level axis ``L >= n``.

The true success probability on level ``n`` is ``s_n = prod_{i<n} sigma(q_i)``
(thesis eq. A.1), and the benchmarks call a student trained when it is on the
final level with ``log s_N > -0.05`` (reference section 2.3).
"""

from __future__ import annotations

import numpy as np
from scipy.special import expit, log_expit

LEARNING_RATE = 0.1
REWARD = 10.0
EPISODES_PER_INTERACTION = 3
TRAINED_LOG_SUCCESS = -0.05


def level_mask(level: np.ndarray, n_max: int) -> np.ndarray:
    """Boolean mask ``(..., n_max)``: True where step index ``i < level``."""
    return np.arange(n_max) < np.asarray(level)[..., None]


def log_success(q_r: np.ndarray, eps: np.ndarray, level) -> np.ndarray:
    """log s_n = sum_{i<n} log sigma(q_r[i] + eps[i]) over the last axis."""
    terms = log_expit(q_r + eps)
    return np.where(level_mask(level, q_r.shape[-1]), terms, 0.0).sum(axis=-1)


def success_prob(q_r: np.ndarray, eps: np.ndarray, level) -> np.ndarray:
    return np.exp(log_success(q_r, eps, level))


def run_episode(q_r, eps, level, u, lr=LEARNING_RATE, reward=REWARD, k_step: int = 1):
    """One episode for every learner at once.

    ``q_r``, ``eps`` and ``u`` (uniforms in [0, 1)) have shape ``(..., L)``;
    ``level`` has the leading shape. Returns ``(success, new_q_r)``.

    ``k_step = K > 1`` is the K-step expected SARSA of the continuous student
    (thesis 5.1.1, eq. 5.2; reference 2.2): a visited state is updated toward
    the expected value ``K`` states ahead; at the end of the episode the states
    still in the K-long buffer are updated toward the terminal reward, R on
    success and 0 on failure (after dropping the oldest when the buffer is
    full). So a failure depresses the last K - 1 values, the halting state
    included: the "secondary extinction wave". ``K = 1`` is the discrete rule
    of the module docstring. Every update still reads pre-episode values, so
    the episode is one vectorised step.
    """
    n_max = q_r.shape[-1]
    level = np.asarray(level)
    inside = level_mask(level, n_max)
    p = expit(q_r + eps)
    halts = (u >= p) | ~inside
    # Index of the first halt; a learner that never halts inside its level
    # reaches the end (the sentinel column makes argmax find ``level``).
    sentinel = np.ones((*halts.shape[:-1], 1), dtype=bool)
    moves = np.argmax(np.concatenate([halts, sentinel], axis=-1), axis=-1)
    moves = np.minimum(moves, level)
    success = moves >= level

    k = int(k_step)
    ahead = p * q_r  # expected value of each state under the policy (halt is worth 0)
    if k < n_max:
        ahead_k = np.concatenate([ahead[..., k:], np.zeros_like(q_r[..., :k])], axis=-1)
    else:
        ahead_k = np.zeros_like(q_r)
    # Bootstrapped states j < boot_end, terminal states in [term_start, term_end).
    boot_end = np.maximum(np.where(success, level - k, moves - k + 1), 0)
    term_start = np.maximum(np.where(success, level - k, moves - k + 2), 0)
    term_end = np.where(success, level, moves + 1)
    terminal_value = np.where(success, reward, 0.0)[..., None]
    idx = np.arange(n_max)
    boot = idx < boot_end[..., None]
    term = (idx >= term_start[..., None]) & (idx < term_end[..., None])
    target = np.where(boot, ahead_k, terminal_value)
    new_q = np.where(boot | term, q_r + lr * (target - q_r), q_r)
    return success, new_q


def run_block(q_r, eps, level, u, lr=LEARNING_RATE, reward=REWARD, k_step: int = 1):
    """``T`` consecutive episodes on one level; ``u`` has shape ``(..., T, L)``.

    Returns ``(outcomes (..., T) bool, new_q_r)``.
    """
    n_episodes = u.shape[-2]
    outcomes = np.empty(u.shape[:-1], dtype=bool)
    for e in range(n_episodes):
        outcomes[..., e], q_r = run_episode(q_r, eps, level, u[..., e, :], lr, reward, k_step)
    return outcomes, q_r


def continuous_eps(eps, resolution: float = 0.01):
    """Per-step bias of the continuous student (thesis eq. 5.1; reference ``to_cont``).

    ``eps_dx = logit(sigma(eps) ** dx)``: ``1/dx`` steps of it succeed together
    with probability ``sigma(eps)``, as one discrete step does. (The thesis
    typesets the exponent as ``1/dx``; the reference and its numbers, e.g.
    eps = 0 -> 4.969 at dx = 0.01, use ``dx``.)
    """
    log_p = log_expit(np.asarray(eps, dtype=np.float64)) * resolution
    return log_p - np.log(-np.expm1(log_p))
