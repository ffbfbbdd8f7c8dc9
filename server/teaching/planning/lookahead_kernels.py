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
included), so a decision is a pure function of its arrays and the seed.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .pomcp_kernels import _block, _first_unmastered, _next_u64, _normal, _sigmoid, _toward, _uniform


@njit(cache=True, nogil=True, error_model="numpy")
def lookahead(n_samples, root_level, n_goal, bq, beps, blr, blapse, off, jitter, episodes, reward, threshold,
              max_depth, totals, votes, q, p, st):
    """Add each root action's ``n_samples`` returns to ``totals`` (length 3); ``votes[a]`` counts the samples
    whose rollout policy would take ``a`` at the root (the decision when every return is the same). ``q`` and
    ``p`` (length >= n_goal) are scratch; ``st`` is the stream's state."""
    m = bq.shape[0]
    stream = np.empty(1, dtype=np.uint64)
    for _ in range(n_samples):
        j = min(int(_uniform(st) * m), m - 1)
        eps = beps[j] + jitter * _normal(st) if jitter > 0.0 else np.float64(beps[j])
        lr = np.float64(blr[j])
        lapse = np.float64(blapse[j])
        seed = _next_u64(st)
        offj = off[j]
        for i in range(n_goal):
            p[i] = _sigmoid(bq[j, i] + eps + offj[i])
        votes[_toward(root_level, _first_unmastered(p, n_goal, threshold), n_goal)] += 1
        for a in range(3):
            for i in range(n_goal):
                q[i] = bq[j, i]
                p[i] = _sigmoid(q[i] + eps + offj[i])
            stream[0] = seed
            level = min(max(root_level + a - 1, 1), n_goal)
            blocks = max_depth
            for depth in range(max_depth):
                _block(q, p, eps, offj, lr, level, episodes, reward, lapse, stream)
                fu = _first_unmastered(p, n_goal, threshold)
                if level == n_goal and fu > n_goal:
                    blocks = depth + 1
                    break
                level = min(max(level + _toward(level, fu, n_goal) - 1, 1), n_goal)
            totals[a] -= blocks
