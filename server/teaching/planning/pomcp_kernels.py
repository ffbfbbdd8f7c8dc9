"""POMCP over the thesis learner, compiled with numba (thesis 3.4 and B.3; reference 3.5).

The search kernels and the learner they simulate, pure functions of their arrays and a seed (``search``, and
``search_settled``, ``search`` run until its root decision is settled); the filter that updates the belief
between decisions is ``belief_kernels``, the lookahead planner ``lookahead_kernels``, both over this module's
learner:

``search``
    Monte-Carlo tree search from a particle belief (Silver & Veness 2010, the
    algorithm the thesis uses). One simulation samples a root particle, jitters
    its eps by N(0, jitter), then walks the tree with UCB1
    (``value + explore * sqrt(ln N(h) / N(h, a))``, unvisited actions first),
    expands one node, and finishes with the rollout policy until ``gamma^depth``
    falls to the horizon threshold. Every step is one block of ``episodes``
    simulated episodes of the learner at the new level; the block is terminal
    with reward ``R`` when the level is the goal ``N`` and the success
    probability there exceeds ``exp(log_threshold)``. Returns are backed up as
    incremental means of the discounted return on each action node.

The kernels simulate the learner the same way as ``learner_model`` (expected SARSA,
gamma = 1, no update on a halt), with the per-level success probabilities
``p[i] = sigma(q[i] + eps + off[i])`` cached and refreshed only where an update
changed ``q[i]``. An episode draws one uniform ``u`` and halts at the first step
``i`` where ``u >= prod_{k<=i} p[k]``: the inverse CDF of the halting step, the
same distribution as one Bernoulli per step at a third of the random numbers.

The tree lives in flat arrays allocated once per decision (node ``h`` owns action nodes
``3h .. 3h + 2``; ``child[3h + a, o]`` is the node reached by observation
``o``), and a simulation allocates nothing. Randomness is a SplitMix64 stream
whose state is one ``uint64`` the caller seeds, so results do not depend on
numba's global generator or on the thread that runs them; the kernels release
the GIL, so decisions for different students can run on different threads.
Every kernel compiles with ``error_model="numpy"``: a division by zero gives
inf or nan instead of a Python exception, so the compiled loops carry no
zero checks (no divisor here can be zero; the results are bit-identical and
about 9% faster at N = 10).

numba's on-disk cache (``cache=True``) keys a kernel on its own file only: after editing a function here that
another module's kernel inlines, delete ``__pycache__`` here before timing or testing that kernel.

Departures from the reference implementation (all deliberate, all in the
teacher's docstring too):

* the belief is updated by the filter above, not taken from the tree's node
  particles, so no tree survives a decision and an observation the search never
  simulated needs no special case;
* the first move of a simulation at the root counts a vote for the rollout
  policy's action; the teacher uses the votes when no simulation found a reward
  (the reference raises "no values converged" there).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

OBS_TRANSCRIPT = 0
OBS_BINNED = 1
OBS_COUNT = 2  # the number of successes in the block (a block of T episodes: T + 1 observations)

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S11, _S27, _S30, _S31 = np.uint64(11), np.uint64(27), np.uint64(30), np.uint64(31)
_TO_UNIT = 2.0**-53
_UNVISITED = 999.0  # UCB score of an untried action (reference); returns are at most R = 10


# -- random numbers -------------------------------------------------------------
@njit(cache=True, inline="always", error_model="numpy")
def _next_u64(st):
    z = st[0] + _GOLDEN
    st[0] = z
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@njit(cache=True, inline="always", error_model="numpy")
def _uniform(st):
    return np.float64(_next_u64(st) >> _S11) * _TO_UNIT


@njit(cache=True, inline="always", error_model="numpy")
def _normal(st):
    u1 = 1.0 - _uniform(st)  # (0, 1]: the log is finite
    u2 = _uniform(st)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


# -- the learner -----------------------------------------------------------------
@njit(cache=True, inline="always", error_model="numpy")
def _sigmoid(x):
    return 1.0 / (1.0 + math.exp(-x))


@njit(cache=True, inline="always", error_model="numpy")
def _episode(q, p, eps, off, lr, n, reward, u):
    """One episode on a task of length ``n``; updates ``q`` and ``p`` in place; True on success.

    Reading ``p[i + 1] * q[i + 1]`` before step ``i + 1`` updates it gives the same
    result as the vectorised update from pre-episode values.
    """
    c = 1.0
    for i in range(n):
        c *= p[i]
        if u >= c:
            return False
        if i + 1 < n:
            target = p[i + 1] * q[i + 1]
        else:
            target = reward
        q[i] += lr * (target - q[i])
        p[i] = _sigmoid(q[i] + eps + off[i])
    return True


@njit(cache=True, inline="always", error_model="numpy")
def _block(q, p, eps, off, lr, n, episodes, reward, lapse, st):
    """``episodes`` episodes at level ``n``; the transcript as bits (bit e = episode e succeeded). With
    probability ``lapse`` an episode fails whatever the learner knows and teaches it nothing (no random
    number is drawn for it when ``lapse`` is 0, so a lapse-free model keeps its stream)."""
    bits = 0
    for e in range(episodes):
        if lapse > 0.0 and _uniform(st) < lapse:
            continue
        if _episode(q, p, eps, off, lr, n, reward, _uniform(st)):
            bits |= 1 << e
    return bits


@njit(cache=True, inline="always", error_model="numpy")
def _first_unmastered(p, n_goal, threshold):
    """The first level (1-based) whose success probability is at most ``threshold``; ``n_goal + 1`` if none."""
    c = 1.0
    for i in range(n_goal):
        c *= p[i]
        if c <= threshold:
            return i + 1
    return n_goal + 1


@njit(cache=True, inline="always", error_model="numpy")
def _success(p, level):
    """The success probability at ``level``: the product of its steps' ``p``."""
    c = 1.0
    for i in range(level):
        c *= p[i]
    return c


@njit(cache=True, inline="always", error_model="numpy")
def _toward(level, first_unmastered, n_goal):
    """Rollout policy (reference ``_sample_inc_policy``): the action that moves toward the first unmastered level."""
    target = min(first_unmastered, n_goal)
    if level > target:
        return 0
    if level < target:
        return 2
    return 1


@njit(cache=True, inline="always", error_model="numpy")
def _bin(p, level, bins):
    """Thesis eq. 3.6 observation: the success logit on ``level``, binned on [-2, 2] into ``bins + 1`` values."""
    s = _success(p, level)
    if s <= 0.0:
        return 0
    logit = math.log(s) - math.log(1.0 - s + 1e-8)
    b = math.floor((logit + 2.0) / 4.0 * bins + 0.5)
    return int(min(max(b, 0.0), float(bins)))


@njit(cache=True, inline="always", error_model="numpy")
def _popcount(bits):
    n = 0
    while bits:
        n += bits & 1
        bits >>= 1
    return n


# -- search ---------------------------------------------------------------------
@njit(cache=True, inline="always", error_model="numpy")
def _clear_node(h, a_visits, a_value, h_visits, child):
    """Nodes are initialised when created, so the tree arrays can be allocated uninitialised."""
    h_visits[h] = 0
    for a in range(3 * h, 3 * h + 3):
        a_visits[a] = 0
        a_value[a] = 0.0
        for o in range(child.shape[1]):
            child[a, o] = -1


@njit(cache=True, inline="always", error_model="numpy")
def _ucb(h, a_visits, a_value, h_visits, explore):
    base = 3 * h
    ln_n = math.log(h_visits[h]) if h_visits[h] > 0 else 0.0
    best, best_a = -math.inf, 0
    for a in range(3):
        n = a_visits[base + a]
        s = _UNVISITED if n == 0 else a_value[base + a] + explore * math.sqrt(ln_n / n)
        if s > best:
            best, best_a = s, a
    return best_a


@njit(cache=True, inline="always", error_model="numpy")
def _rollout(level, depth, fu, n_goal, q, p, eps, off, lr, episodes, reward, threshold, gamma, max_depth, lapse,
             st):
    """Discounted return of the rollout policy from (level, depth); ``fu`` is the current first unmastered level."""
    disc = 1.0
    while depth < max_depth:
        level = min(max(level + _toward(level, fu, n_goal) - 1, 1), n_goal)
        _block(q, p, eps, off, lr, level, episodes, reward, lapse, st)
        fu = _first_unmastered(p, n_goal, threshold)
        depth += 1
        if level == n_goal and fu > n_goal:
            return disc * reward
        disc *= gamma
    return 0.0


@njit(cache=True, nogil=True, error_model="numpy")
def search(n_sims, root_level, n_goal, bq, beps, blr, blapse, off, jitter, episodes, reward, threshold, gamma,
           max_depth, explore, obs_mode, bins, a_visits, a_value, h_visits, child, counters, votes,
           q, p, path_a, path_r, st):
    """Run ``n_sims`` simulations into the tree arrays (which may already hold earlier ones).

    ``counters[0]`` is the number of nodes in use (the root is node 0) and
    ``counters[1]`` the simulations run so far; a call with ``counters[0] == 0``
    creates the root, so the tree arrays may come uninitialised. When the tree is
    full, simulations still run but expand nothing. ``off[j]`` is particle ``j``'s
    per-level eps offset (a row of zeros for the thesis learner). ``q``, ``p``
    (length >= n_goal), ``path_a`` and ``path_r`` (length >= max_depth) are scratch.
    """
    m = bq.shape[0]
    capacity = h_visits.shape[0]
    if counters[0] == 0:
        _clear_node(0, a_visits, a_value, h_visits, child)
        counters[0] = 1
    for _ in range(n_sims):
        j = min(int(_uniform(st) * m), m - 1)
        eps = beps[j] + jitter * _normal(st) if jitter > 0.0 else np.float64(beps[j])
        lr = np.float64(blr[j])
        lapse = np.float64(blapse[j])
        offj = off[j]
        for i in range(n_goal):
            q[i] = bq[j, i]
            p[i] = _sigmoid(q[i] + eps + offj[i])
        level = root_level
        fu = _first_unmastered(p, n_goal, threshold)
        votes[_toward(level, fu, n_goal)] += 1

        h, depth, n_path, tail = 0, 0, 0, 0.0
        while depth < max_depth:
            a = _ucb(h, a_visits, a_value, h_visits, explore)
            node = 3 * h + a
            level = min(max(level + a - 1, 1), n_goal)
            bits = _block(q, p, eps, offj, lr, level, episodes, reward, lapse, st)
            fu = _first_unmastered(p, n_goal, threshold)
            depth += 1
            path_a[n_path] = node
            if level == n_goal and fu > n_goal:
                path_r[n_path] = reward
                n_path += 1
                break
            path_r[n_path] = 0.0
            n_path += 1
            if obs_mode == OBS_TRANSCRIPT:
                o = bits
            elif obs_mode == OBS_COUNT:
                o = _popcount(bits)
            else:
                o = _bin(p, level, bins)
            c = child[node, o]
            if c < 0:
                if counters[0] < capacity:
                    c = counters[0]
                    counters[0] += 1
                    child[node, o] = c
                    _clear_node(c, a_visits, a_value, h_visits, child)
                    h_visits[c] = 1
                tail = _rollout(level, depth, fu, n_goal, q, p, eps, offj, lr, episodes, reward, threshold,
                                gamma, max_depth, lapse, st)
                break
            h = c

        g = tail
        for k in range(n_path - 1, -1, -1):
            g = path_r[k] + gamma * g
            node = path_a[k]
            a_visits[node] += 1
            a_value[node] += (g - a_value[node]) / a_visits[node]
            h_visits[node // 3] += 1
        counters[1] += 1


@njit(cache=True, nogil=True, error_model="numpy")
def search_settled(budget, min_sims, every, root_level, n_goal, bq, beps, blr, blapse, off, jitter, episodes, reward,
                   threshold, gamma, max_depth, explore, obs_mode, bins, a_visits, a_value, h_visits, child, counters,
                   votes, q, p, path_a, path_r, st):
    """``search`` until the root decision is settled (``settled``), checked after ``min_sims`` simulations and
    then every ``every``, or until ``budget`` simulations have run. The same tree, stream and result as calling
    ``search`` in those chunks from Python (the chunks continue one stream), without a dispatch per chunk."""
    chunk = min(min_sims, budget)
    while True:
        search(chunk, root_level, n_goal, bq, beps, blr, blapse, off, jitter, episodes, reward, threshold, gamma,
               max_depth, explore, obs_mode, bins, a_visits, a_value, h_visits, child, counters, votes, q, p, path_a,
               path_r, st)
        done = counters[1]
        if done >= budget or settled(a_visits, a_value, budget - done):
            return
        chunk = min(every, budget - done)


@njit(cache=True, inline="always", error_model="numpy")
def settled(a_visits, a_value, left):
    """Whether the rest of the budget can hardly change the root decision: no simulation has reached the
    reward (the decision is the rollout policy's vote, which more simulations only refine), or the most
    visited root action leads every other by more than the ``left`` simulations still to run, so that no other
    could become the most visited (the stopping rule of Leela Zero's and KataGo's searches). UCB1 visits the
    best-valued action most, so the action taken, the best-valued one, is then all but settled too.

    A function of the tree alone, never of the clock, so a decision stays a pure function of
    (config, seed, transcript)."""
    if max(a_value[0], a_value[1], a_value[2]) <= 0.0:
        return True
    v0, v1, v2 = a_visits[0], a_visits[1], a_visits[2]
    top = max(v0, v1, v2)
    second = v0 + v1 + v2 - top - min(v0, v1, v2)
    return top - second > left
