"""Airborne odour plumes: the Vergassola et al. (2007) encounter-rate model (thesis 4.3, B.7; spec 4.3, 8).

The source sits at the origin; the wind comes from compass heading ``heading``
(0 = from the north, so it blows south). With ``L = length_scale``::

    D = diffusivity L**2,  V = wind_speed L,  a = sensor_size L,  R = emission_rate,  tau = lifetime
    lam = sqrt(D tau / (1 + V**2 tau / (4 D)))
    rate(p) = (a R / |p|) exp(u(p) V / (2 D)) exp(-|p| / lam)

where ``u(p)`` is the distance of ``p`` downwind of the source (for heading 0,
``u = -y``). This is the 3-D form of Vergassola's mean encounter rate,
evaluated on the plane, as in the reference (spec 8; not the 2-D ``K0`` form).
Detections per step are Poisson with that mean. At the benchmark parameters
(``L=20, V=5``) ``lam = 7.996`` and ``V/2D = 0.125``, so on the downwind
centreline the two exponentials (nearly) cancel and ``rate = 20 / distance``.

Start points (reference ``_sample_point``): for a start rate ``r``, the
iso-rate contour's downwind extent ``y_min`` comes from Lambert W; the start's
downwind distance is uniform over the contour's downwind third, its
cross-wind side is random, and its distance to the source solves
``rate = r`` exactly. Episodes last at most ``round(distance_factor * |start|)``
steps (3 x the start distance).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from scipy.special import lambertw


@dataclass(frozen=True)
class PlumeParams:
    """One plume and start-rate. Defaults: the benchmark values (thesis B.7, reference plume_bench)."""

    start_rate: float = 0.5
    length_scale: float = 20.0
    diffusivity: float = 1.0
    emission_rate: float = 1.0
    particle_lifetime: float = 150.0
    wind_speed: float = 5.0
    sensor_size: float = 1.0
    heading: float = 0.0  # where the wind comes from (compass, radians)
    distance_factor: float = 3.0
    max_steps: int | None = None  # None: round(distance_factor * start distance)
    odour_gain: float = 1.0 / 50.0  # detections -> observed odour (the reference divides by 50)

    def __post_init__(self):
        if not self.start_rate > 0:
            raise ValueError(f"start_rate must be positive, got {self.start_rate}")
        for name in ("length_scale", "diffusivity", "emission_rate", "particle_lifetime", "sensor_size"):
            if not getattr(self, name) > 0:
                raise ValueError(f"plume {name} must be positive")
        if self.wind_speed < 0:
            raise ValueError("wind_speed must be non-negative")

    def with_(self, **changes) -> PlumeParams:
        return replace(self, **changes)


class Plume:
    """The encounter-rate field of one source; stateless apart from its parameters."""

    def __init__(self, params: PlumeParams):
        p = params
        self.params = p
        L = p.length_scale
        self.D = p.diffusivity * L * L
        self.V = p.wind_speed * L
        self.a = p.sensor_size * L
        self.R = p.emission_rate
        self.tau = p.particle_lifetime
        self.lam = math.sqrt(self.D * self.tau / (1.0 + self.V**2 * self.tau / (4.0 * self.D)))
        self.base_rate = self.a * self.R
        self.drift = self.V / (2.0 * self.D)
        # Downwind unit vector: the wind blows from `heading` towards heading + pi.
        self.downwind = (-math.sin(p.heading), -math.cos(p.heading))

    def rate(self, x: float, y: float) -> float:
        """Mean detections per step at one point (inf at the source)."""
        d = math.hypot(x, y)
        if d == 0.0:
            return math.inf
        u = x * self.downwind[0] + y * self.downwind[1]
        return self.base_rate / d * math.exp(u * self.drift - d / self.lam)

    def rate_field(self, xy: np.ndarray) -> np.ndarray:
        xy = np.asarray(xy, dtype=np.float64)
        d = np.maximum(np.hypot(xy[..., 0], xy[..., 1]), 1e-9)
        u = xy[..., 0] * self.downwind[0] + xy[..., 1] * self.downwind[1]
        return self.base_rate / d * np.exp(u * self.drift - d / self.lam)

    def downwind_extent(self, rate: float) -> float:
        """How far downwind of the source the contour ``rate(p) = rate`` reaches (on the centreline)."""
        f = 1.0 / self.lam - self.drift
        z = self.base_rate / rate
        if abs(f) < 1e-12:
            return z
        return float(np.real(lambertw(f * z))) / f

    def upwind_extent(self, rate: float) -> float:
        f = 1.0 / self.lam + self.drift
        return float(np.real(lambertw(f * self.base_rate / rate))) / f

    def sample_start(self, rate: float, rng: np.random.Generator) -> tuple[float, float]:
        """A start point on the iso-rate contour ``rate``, in the downwind third.

        Reference ``_sample_point``.
        """
        u_max = self.downwind_extent(rate)
        u = float(rng.uniform(u_max * (1.0 - 1.0 / 3.0), u_max))  # downwind distance
        # |p| such that rate(p) = rate at downwind distance u:  d exp(d / lam) = (aR / rate) exp(u V / 2D)
        arg = self.base_rate / (self.lam * rate) * math.exp(u * self.drift)
        d = self.lam * float(np.real(lambertw(arg)))
        cross = math.sqrt(max(d * d - u * u, 0.0)) * (1.0 if rng.random() < 0.5 else -1.0)
        # Frame: downwind axis w and the cross-wind axis (w rotated 90 degrees).
        wx, wy = self.downwind
        return (u * wx + cross * wy, u * wy - cross * wx)

    def detect(self, x: float, y: float, rng: np.random.Generator) -> int:
        r = self.rate(x, y)
        return int(rng.poisson(min(r, 1e6)))
