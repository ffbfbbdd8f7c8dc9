"""Odour trails on the ground: generalized worm-like chains (thesis 4.2, B.6; reference 4.1).

A trail is the path of a persistent random walk in arc length ``s`` whose
curvature is itself an Ornstein-Uhlenbeck process (the "generalized worm-like
chain" ensemble of Reddy, Shraiman & Vergassola, PNAS 2022), integrated by
Euler-Maruyama with step ``dt = 1 / res``::

    x' = cos(theta),  y' = sin(theta)
    d theta = K ds + sqrt(diff_rate) dW          (short-scale "kinks")
    d K     = -K ds + sqrt(1 / radius**2) dW'    (curvature, relaxation length 1)

It starts at the origin, and is then rotated about the origin so that the chord
start -> end points at a compass heading (0 = north, clockwise) drawn uniformly
from ``heading_range`` (the whole compass in the benchmarks). Breaks delete the
points between fractions of the arc length, so no odour comes from there.

Odour at ``p``: ``exp(-d(p)**2 / width)`` with ``d`` the distance to the nearest
emitting point (thesis 4.2's ``exp(-x**2 / sigma)``; no Poisson noise, as in the
thesis and the reference). The target is the trail's last point.

Departures from the reference, all immaterial to the ensemble: the curvature
recursion is evaluated as a linear filter rather than a Python loop, the trail
has ``round(length / dt) + 1`` points so that its arc length is exactly
``length``, and "length" is the arc length as in the reference (the thesis
text says "distance"; spec 10.9).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.signal import lfilter
from scipy.spatial import cKDTree

#: Odour below exp(-7.2) ~ 7e-4 (a fifth of one green level) is reported as 0: it bounds the search.
_ODOUR_CUTOFF = 7.2


@dataclass(frozen=True)
class TrailParams:
    """One trail distribution. Defaults: the benchmark values (thesis B.6, reference meander_bench)."""

    length: float = 50.0
    breaks: tuple[tuple[float, float], ...] = ()
    width: float = 5.0
    diff_rate: float = 0.02
    radius: float = 70.0
    heading_range: tuple[float, float] = (-math.pi, math.pi)
    heading: float | None = None  # a fixed chord heading overrides heading_range
    res: int = 25
    max_steps: int = 200

    def __post_init__(self):
        if not self.length > 0:
            raise ValueError(f"trail length must be positive, got {self.length}")
        if not (self.width > 0 and self.radius > 0 and self.diff_rate >= 0 and self.res >= 1):
            raise ValueError("trail width and radius must be positive, diff_rate non-negative, res >= 1")
        for lo, hi in self.breaks:
            if not 0.0 <= lo <= hi < 1.0:
                raise ValueError(f"a break is (start, end) with 0 <= start <= end < 1, got {(lo, hi)}")
        object.__setattr__(self, "breaks", tuple((float(a), float(b)) for a, b in self.breaks))

    def with_(self, **changes) -> TrailParams:
        return replace(self, **changes)


@dataclass
class Trail:
    """A sampled trail: its centreline, the points that emit odour, and the target.

    ``odour`` finds the nearest emitting point through a grid of square buckets
    as wide as the cutoff distance ``sqrt(7.2 width)``: each bucket keeps the
    points of its 3 x 3 neighbourhood, so a query scans one short array (about
    3x faster than a k-d tree query for one point, which the step loop does).
    """

    centre: np.ndarray  # (n, 2) every point of the walk, breaks included (for pictures)
    emitting: np.ndarray = field(repr=False)  # (m, 2) the points outside the breaks
    width: float = 5.0

    def __post_init__(self):
        self.cutoff = math.sqrt(_ODOUR_CUTOFF * self.width)
        self._own = _buckets(self.emitting, self.cutoff)
        # Buckets with an emitting point in their 3 x 3 neighbourhood; elsewhere the odour is 0 at once.
        self._smelly = {(kx + i, ky + j) for kx, ky in self._own for i in (-1, 0, 1) for j in (-1, 0, 1)}
        self._near: dict[tuple[int, int], np.ndarray] = {}  # filled as the agent visits smelly buckets
        self._tree: cKDTree | None = None

    @property
    def start(self) -> np.ndarray:
        return self.centre[0]

    @property
    def end(self) -> np.ndarray:
        return self.centre[-1]

    def odour(self, x: float, y: float) -> float:
        """Odour concentration in [0, 1] at one point."""
        c = self.cutoff
        key = (math.floor(x / c), math.floor(y / c))
        if key not in self._smelly:
            return 0.0
        cand = self._near.get(key)
        if cand is None:
            cand = self._near[key] = _neighbourhood(self._own, key, c)
        # |q - p|^2 = |q|^2 - 2 q.p + |p|^2 over the candidates p, as one product (numpy calls, not
        # arithmetic, are what a single query costs); coordinates are relative to the bucket's corner.
        qx, qy = x - key[0] * c, y - key[1] * c
        d2 = float((cand @ (-2.0 * qx, -2.0 * qy, 1.0)).min()) + qx * qx + qy * qy
        return math.exp(-d2 / self.width) if d2 < _ODOUR_CUTOFF * self.width else 0.0

    def odour_field(self, xy: np.ndarray) -> np.ndarray:
        """Odour at many points, shape ``xy.shape[:-1]`` (for pictures and tests)."""
        flat = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        if len(self.emitting) == 0:
            return np.zeros(np.shape(xy)[:-1])
        if self._tree is None:
            self._tree = cKDTree(self.emitting)
        d, _ = self._tree.query(flat, distance_upper_bound=self.cutoff)
        out = np.where(np.isinf(d), 0.0, np.exp(-np.minimum(d, 1e9) ** 2 / self.width))
        return out.reshape(np.shape(xy)[:-1])


def _buckets(points: np.ndarray, size: float) -> dict[tuple[int, int], np.ndarray]:
    """Bucket key -> (k, 2) the points in that square bucket of side ``size``.

    A trail is a path: it stays in a bucket for a run of consecutive points, so
    grouping runs (a few dozen) is cheaper than sorting every point.
    """
    if len(points) == 0:
        return {}
    keys = np.floor(points / size).astype(np.int64)
    starts = np.flatnonzero(np.any(keys[1:] != keys[:-1], axis=1)) + 1
    bounds = [0, *starts.tolist(), len(points)]
    runs: dict[tuple[int, int], list[np.ndarray]] = {}
    for a, b in itertools.pairwise(bounds):
        runs.setdefault((int(keys[a, 0]), int(keys[a, 1])), []).append(points[a:b])
    return {k: v[0] if len(v) == 1 else np.concatenate(v) for k, v in runs.items()}


def _neighbourhood(own: dict, key: tuple[int, int], size: float) -> np.ndarray | None:
    """(k, 3) rows ``(px, py, px**2 + py**2)`` of the points in the 3 x 3 buckets around ``key``,
    relative to that bucket's corner; None if there are none."""
    kx, ky = key
    parts = [own[(kx + i, ky + j)] for i in (-1, 0, 1) for j in (-1, 0, 1) if (kx + i, ky + j) in own]
    if not parts:
        return None
    p = np.concatenate(parts) - (kx * size, ky * size)
    return np.ascontiguousarray(np.column_stack([p, (p * p).sum(axis=1)]))


def sample_trail(params: TrailParams, rng: np.random.Generator) -> Trail:
    """Draw one trail from ``params``'s ensemble with ``rng``."""
    dt = 1.0 / params.res
    n = max(2, round(params.length / dt) + 1)
    d_k = 1.0 / params.radius**2  # curvature diffusion (local length 1, as in the reference)
    noise = rng.standard_normal((2, n - 1))
    k0 = math.sqrt(d_k) * rng.standard_normal()
    # K[i+1] = (1 - dt) K[i] + sqrt(D dt) xi: a first-order recursive filter.
    curv = lfilter([1.0], [1.0, -(1.0 - dt)], np.concatenate([[k0], math.sqrt(d_k * dt) * noise[0, : n - 2]]))
    theta = np.concatenate([[0.0], np.cumsum(dt * curv + math.sqrt(params.diff_rate * dt) * noise[1])])
    x = np.concatenate([[0.0], np.cumsum(dt * np.cos(theta[:-1]))])
    y = np.concatenate([[0.0], np.cumsum(dt * np.sin(theta[:-1]))])

    net = float(params.heading) if params.heading is not None else float(rng.uniform(*params.heading_range))
    chord = math.atan2(x[-1], y[-1])  # compass heading of start -> end
    phi = net - chord
    c, s = math.cos(phi), math.sin(phi)
    centre = np.stack([x * c + y * s, -x * s + y * c], axis=1)

    keep = np.ones(n, dtype=bool)
    for lo, hi in params.breaks:
        keep[int(n * lo): int(n * hi)] = False
    keep[-1] = True  # the target always smells, whatever the breaks
    return Trail(centre=centre, emitting=centre[keep], width=params.width)


def compass_heading(v) -> float:
    """Compass heading (radians, 0 = north, clockwise) of the vector ``v``."""
    return math.atan2(v[0], v[1])
