"""Counter-based random numbers: a draw is a pure function of (seed, counters).

Teachers, estimators and simulated students need randomness that is

* reproducible from the student's seed and its position in the transcript alone,
  so that replaying a stored transcript gives the same decisions, and
* independent of how students are batched, so that one student stepped alone
  (the daemon) and the same student stepped inside a batch of thousands (the
  benchmarks) see the same numbers.

A stateful generator per student would need its state stored and would cost a
constructor per student per step. Instead every draw hashes its coordinates
(seed, stream, step, index) with the SplitMix64 finaliser, the idea behind
counter-based generators such as Philox (Salmon et al., SC'11). Vectorised over
numpy arrays it costs a handful of integer operations per number.
"""

from __future__ import annotations

import numpy as np

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)
_TO_UNIT = 2.0**-53

# Streams keep the draws of different consumers apart.
STREAM_TEACHER = 1
STREAM_ESTIMATOR = 2
STREAM_STUDENT = 3
STREAM_PLANNER = 4


def _mix(z: np.ndarray) -> np.ndarray:
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


def _as_u64(x) -> np.ndarray:
    a = np.asarray(x)
    if a.dtype == np.uint64:
        return a
    return a.astype(np.int64).astype(np.uint64)


def key(seed, *counters) -> np.ndarray:
    """Hash a seed (scalar or array) and integer counters into one uint64 key each."""
    with np.errstate(over="ignore"):
        k = _mix(_as_u64(seed) + _GOLDEN)
        for c in counters:
            k = _mix(k ^ (_as_u64(c) * _GOLDEN + _GOLDEN))
    return k


_AXIS_BITS = 20
_MAX_AXES = 3


def _position(shape: tuple[int, ...]) -> np.ndarray:
    """A code per position of ``shape`` that does not depend on the extent of the axes.

    Position ``(i, j, l)`` gets ``1 + i * 2^40 + j * 2^20 + l`` whatever ``shape`` is,
    so the number drawn for, say, step ``l`` of episode ``j`` is the same for a
    learner with 10 steps or 1000: a student draws the same numbers alone, in a
    batch padded to a longer curriculum, or replayed.
    """
    if len(shape) > _MAX_AXES or any(d >= 1 << _AXIS_BITS for d in shape):
        raise ValueError(f"draw shapes have at most {_MAX_AXES} axes of fewer than 2^{_AXIS_BITS}")
    code = np.ones(shape, dtype=np.uint64)
    for axis, extent in enumerate(shape):
        stride = np.uint64(1 << (_AXIS_BITS * (len(shape) - 1 - axis)))
        code = code + (np.arange(extent, dtype=np.uint64) * stride).reshape(
            (extent,) + (1,) * (len(shape) - 1 - axis))
    return code


def uniform(k: np.ndarray, shape: tuple[int, ...] = ()) -> np.ndarray:
    """Uniform numbers in [0, 1), of shape ``k.shape + shape``.

    The number at a position depends only on the key and the position's index
    (``_position``), not on ``shape``: a prefix of a larger draw equals a smaller draw.
    """
    k = np.asarray(k, dtype=np.uint64)
    with np.errstate(over="ignore"):
        z = _mix(k.reshape(k.shape + (1,) * len(shape)) ^ (_position(tuple(shape)) * _GOLDEN))
    return (z >> _S11).astype(np.float64) * _TO_UNIT


def normal(k: np.ndarray, shape: tuple[int, ...] = ()) -> np.ndarray:
    """Standard normal numbers by Box-Muller over two independent uniform blocks."""
    k1, k2 = key(k, 1), key(k, 2)
    u1 = 1.0 - uniform(k1, shape)  # (0, 1]: log is finite
    u2 = uniform(k2, shape)
    return np.sqrt(-2.0 * np.log(u1)) * np.cos(2.0 * np.pi * u2)
