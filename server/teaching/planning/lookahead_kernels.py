"""One-step lookahead over the rollout policy, with common random numbers (numba; ``pomcp-robust``'s planner).

``lookahead`` scores each root action (decrement, stay, increment) by the simulated blocks the student then
needs to reach the goal when every later block follows the rollout policy of ``pomcp_kernels`` (move toward
the first level the simulated student has not mastered): a rollout algorithm in Bertsekas's sense, one policy
improvement step over that rule, over the belief. One sample draws a particle (and its root eps jitter) and
one random stream, and runs the three actions' rollouts from the same particle on copies of that stream, so
that the three returns differ by the action far more than by luck (common random numbers): the particle,
which dominates a return's variance, cancels out of the differences the decision rests on.

The return is minus the blocks to the goal (``T``), or minus ``max_depth`` when a rollout does not reach it
within ``max_depth`` blocks: the quantity the Figure 3.7 benchmark and the zoo count, where POMCP's tree
maximises ``R gamma^T``. A rollout runs the same learner as the tree's (``pomcp_kernels._block``: lapses
included), so a decision is a pure function of its arrays and the seed. ``plan`` is one decision: the
lookahead from a fresh stream and the rule that reads its returns or its vote.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .pomcp_kernels import _block, _first_unmastered, _next_u64, _normal, _sigmoid, _success, _toward, _uniform


def plan(max_samples, min_samples, every, z, root_level, n_goal, bq, beps, blr, blapse, off, jitter, episodes,
         reward, threshold, back, vote_back, stay, min_reach, vote_stop, max_depth, key
         ) -> tuple[int, np.ndarray, bool, int]:
    """One decision: ``lookahead`` from a fresh stream keyed ``key`` (stopping on a settled vote only with
    ``vote_stop``); returns (samples run, each action's value, decided by the vote, action). A value is minus
    the mean blocks to the goal. The rollout policy's vote decides where no action changes a return, or where
    fewer than ``min_reach`` of the samples reach the goal for their returns to speak for the belief."""
    totals, pairs = np.zeros(3), np.zeros((3, 2))
    votes, reached = np.zeros(3, dtype=np.int64), np.zeros(1, dtype=np.int64)
    n_max = bq.shape[1]
    n = lookahead(max_samples, min_samples, every, z, root_level, n_goal, bq, beps, blr, blapse, off, jitter,
                  episodes, reward, threshold, back, vote_back, stay, min_reach if vote_stop else 0.0, max_depth,
                  totals, pairs, votes, reached, np.empty(n_max), np.empty(n_max), np.array([key], dtype=np.uint64))
    values = totals / n
    if values.max() == values.min() or reached[0] < min_reach * n:
        return n, values, True, int(np.argmax(votes))
    return n, values, False, int(np.argmax(values))


@njit(cache=True, nogil=True, error_model="numpy")
def lookahead(max_samples, min_samples, every, z, root_level, n_goal, bq, beps, blr, blapse, off, jitter,
              episodes, reward, threshold, back, vote_back, stay, min_reach, max_depth, totals, pairs, votes, reached,
              q, p, st):
    """Add each root action's returns to ``totals`` (length 3), one per sample, until the decision is settled
    (``settled``, checked after ``min_samples`` samples and then every ``every``; or, with ``min_reach`` above 0,
    ``vote_settled``: the vote will decide, and more samples would hardly change it) or ``max_samples`` ran; returns
    the samples run. ``pairs`` (3 x 2) accumulates each pair of actions' paired differences (0-1, 0-2, 1-2) and
    their squares; ``votes[a]`` counts the samples whose rollout policy would take ``a`` at the root (the
    decision when every return is the same, or when few samples reach the goal), with the back step at
    ``vote_back`` (``threshold``: none, POMCP's rule); ``reached[0]`` counts the samples in which at least one
    action's rollout reached the goal within ``max_depth`` blocks. ``q`` and ``p`` (length >= n_goal) are
    scratch; ``st`` is the stream's state. A function of its arguments alone (never of the clock), so a replay
    stops where the decision did.

    The rollouts follow ``_policy``: the rollout rule of ``pomcp_kernels`` with its back step at ``back`` and
    ``stay``."""
    m = bq.shape[0]
    stream = np.empty(1, dtype=np.uint64)
    ret = np.zeros(3)
    n = 0
    while n < max_samples:
        j = min(int(_uniform(st) * m), m - 1)
        eps = beps[j] + jitter * _normal(st) if jitter > 0.0 else np.float64(beps[j])
        lr = np.float64(blr[j])
        lapse = np.float64(blapse[j])
        seed = _next_u64(st)
        offj = off[j]
        for i in range(n_goal):
            p[i] = _sigmoid(bq[j, i] + eps + offj[i])
        votes[_policy(root_level, _first_unmastered(p, n_goal, threshold), p, n_goal, threshold, vote_back, stay)] += 1
        for a in range(3):
            level = min(max(root_level + a - 1, 1), n_goal)
            if a > 0 and level == min(max(root_level + a - 2, 1), n_goal):
                ret[a] = ret[a - 1]  # clipped to the previous action's level: the same rollout, the same stream
                continue
            for i in range(n_goal):
                q[i] = bq[j, i]
                p[i] = _sigmoid(q[i] + eps + offj[i])
            stream[0] = seed
            blocks = max_depth
            for depth in range(max_depth):
                _block(q, p, eps, offj, lr, level, episodes, reward, lapse, stream)
                fu = _first_unmastered(p, n_goal, threshold)
                if level == n_goal and fu > n_goal:
                    blocks = depth + 1
                    break
                level = min(max(level + _policy(level, fu, p, n_goal, threshold, back, stay) - 1, 1), n_goal)
            ret[a] = -blocks
        if ret[0] > -max_depth or ret[1] > -max_depth or ret[2] > -max_depth:
            reached[0] += 1
        for a in range(3):
            totals[a] += ret[a]
        for k, (a, b) in enumerate(((0, 1), (0, 2), (1, 2))):
            d = ret[a] - ret[b]
            pairs[k, 0] += d
            pairs[k, 1] += d * d
        n += 1
        if n >= min_samples and (n - min_samples) % every == 0 and (
                settled(totals, pairs, n, z) or (min_reach > 0.0 and vote_settled(votes, reached[0], n, z, min_reach))):
            break
    return n


@njit(cache=True, inline="always", error_model="numpy")
def _policy(level, first_unmastered, p, n_goal, threshold, back, stay):
    """The rollout policy's action at ``level`` (0 decrement, 1 stay, 2 increment): toward the first unmastered
    level (``pomcp_kernels._toward``), with one change when ``back < threshold``: a simulated student the rule
    would move back stays where it is while every level below still succeeds with more than ``back`` (short of
    mastered, not lost) and it succeeds with at least ``stay`` at its own level (0: whatever it does there), so
    that it goes back for a real loss below, or when the failures at its own level would erode the levels
    below (an extinction wave), not for a level below that only slips."""
    move = _toward(level, first_unmastered, n_goal)
    if move == 0 and back < threshold and _first_unmastered(p, n_goal, back) >= level and (
            stay <= 0.0 or _success(p, level) >= stay):
        return 1
    return move


@njit(cache=True, inline="always", error_model="numpy")
def vote_settled(votes, reached, n, z, min_reach):
    """Whether the rollout policy's vote decides and more samples would hardly change it: the samples that
    reach the goal are fewer than ``min_reach`` of ``n`` by more than ``z`` standard errors of that share (a
    one-sided test at the boundary), and the leading vote leads the next by more than ``z`` standard errors of
    their difference (``sqrt`` of their sum). Far from the goal, where few samples reach it, the returns do not
    decide, and a sample that reaches nothing costs three rollouts to the horizon."""
    if reached >= min_reach * n - z * (n * min_reach * (1.0 - min_reach)) ** 0.5:
        return False
    first, second = 0, 0
    for a in range(3):
        if votes[a] > first:
            first, second = votes[a], first
        elif votes[a] > second:
            second = votes[a]
    lead = first - second
    return lead > 0 and lead * lead > z * z * (first + second)


@njit(cache=True, inline="always", error_model="numpy")
def settled(totals, pairs, n, z):
    """Whether more samples would hardly change the decision: the best action so far leads each other by more
    than ``z`` standard errors of the paired difference of their returns (a mean of ``n`` samples that share a
    particle and a stream). Never while every return so far was the same (no lead is then above 0)."""
    best = 0
    for a in range(1, 3):
        if totals[a] > totals[best]:
            best = a
    for k, (a, b) in enumerate(((0, 1), (0, 2), (1, 2))):
        if a != best and b != best:
            continue
        mean = pairs[k, 0] / n if a == best else -pairs[k, 0] / n
        var = max(pairs[k, 1] / n - mean * mean, 0.0)
        if mean <= 0.0 or mean * mean * n <= z * z * var:
            return False
    return True
