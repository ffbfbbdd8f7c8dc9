"""Difficulty schedules for the tracking worlds (thesis 4.2, 4.3, B.6, B.7; reference 5.5).

A ``Curriculum`` maps a level ``1..n`` (1 = easiest, ``n`` = the target task)
to the world's parameters, and a continuous difficulty ``x`` in [0, 1] to
parameters that interpolate between its first and last level.

Trail (difficulty = arc length; every level has a break over 50-60 % of it):

* ``thesis`` (default, B.6): lengths 10, 30, 50, 70, 90.
* ``reference`` (HEAD ``meander_bench``): the same plus length 100 with a
  (0.5, 0.63) break; 6 levels.
* continuous: length ``10 + 80 x``, break (0.5, 0.6).

Plume (difficulty = the start's detection rate; lower is farther and harder):

* ``thesis`` (default, B.7): rates ``1 / (0.5 + 0.1 k)``, k = 0..23; 24 levels.
* ``reference`` (HEAD ``plume_bench``): ``1 / (0.5 + 0.75 k)``, k = 0..7; 8 levels.
* continuous: rate ``1 / (0.5 + 2.3 x)``, i.e. the thesis's range, linear in
  ``1 / rate`` (which the start distance is proportional to).

The reference's success thresholds go with the worlds: 0.95 for trails, 0.9
for plumes (spec 5.3), as ``Curriculum.tau``.

``ContinuousGrid`` puts a curriculum's continuous difficulty on the daemon's
continuous grid (curriculum kind "continuous", thesis chapter 5): level ``l``
of ``1 / resolution`` is difficulty ``x = l * resolution``, so continuous
teachers (``adaptive-cont``, ``incremental-cont``) can teach a tracker too.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from .plume import PlumeParams
from .trail import TrailParams

BREAK = (0.5, 0.6)


@dataclass(frozen=True)
class Curriculum:
    name: str
    world: str  # "trail" or "plume"
    levels: tuple
    continuous: Callable[[float], object]
    tau: float

    @property
    def n_levels(self) -> int:
        return len(self.levels)

    def params(self, level: int):
        """Parameters of level ``level`` (1-based)."""
        if not 1 <= int(level) <= len(self.levels):
            raise ValueError(f"level must be in 1..{len(self.levels)}, got {level}")
        return self.levels[int(level) - 1]

    def at(self, x: float):
        """Parameters at continuous difficulty ``x`` in [0, 1]."""
        if not 0.0 <= float(x) <= 1.0:
            raise ValueError(f"continuous difficulty must be in [0, 1], got {x}")
        return self.continuous(float(x))

    def describe(self, level: int) -> str:
        return _describe(self.world, self.params(level))

    def daemon_curriculum(self) -> dict:
        """This curriculum as the daemon's ``curriculum`` field."""
        return {"kind": "discrete", "levels": self.n_levels}


def _describe(world, p) -> str:
    if world == "trail":
        return f"length {p.length:g}, breaks {list(p.breaks)}"
    return f"start rate {p.start_rate:.3f}"


@dataclass(frozen=True)
class ContinuousGrid:
    """``base``'s continuous difficulty on a grid of ``resolution``: level ``l`` is ``x = l * resolution``."""

    base: Curriculum
    resolution: float = 0.01
    increment: float = 0.1  # the daemon's initial increment, in difficulty units
    start: float | None = None  # first difficulty (default: the increment)

    @property
    def name(self) -> str:
        return f"{self.base.name}-continuous"

    @property
    def world(self) -> str:
        return self.base.world

    @property
    def tau(self) -> float:
        return self.base.tau

    @property
    def n_levels(self) -> int:
        return round(1.0 / self.resolution)

    def difficulty(self, level: int) -> float:
        if not 1 <= int(level) <= self.n_levels:
            raise ValueError(f"level must be in 1..{self.n_levels}, got {level}")
        return min(1.0, int(level) * self.resolution)

    def params(self, level: int):
        return self.base.at(self.difficulty(level))

    def describe(self, level: int) -> str:
        return f"x = {self.difficulty(level):.2f}: " + _describe(self.world, self.params(level))

    def daemon_curriculum(self) -> dict:
        doc = {"kind": "continuous", "low": 0.0, "high": 1.0, "resolution": self.resolution,
               "increment": self.increment}
        if self.start is not None:
            doc["start"] = self.start
        return doc


def _trail_cont(base: TrailParams):
    return lambda x: base.with_(length=10.0 + 80.0 * x, breaks=(BREAK,))


def _plume_cont(base: PlumeParams):
    return lambda x: base.with_(start_rate=1.0 / (0.5 + 2.3 * x))


TRAIL_SCHEDULES = {
    "thesis": [(10, BREAK), (30, BREAK), (50, BREAK), (70, BREAK), (90, BREAK)],
    "reference": [(10, BREAK), (30, BREAK), (50, BREAK), (70, BREAK), (90, BREAK), (100, (0.5, 0.63))],
}
PLUME_SCHEDULES = {
    "thesis": [1.0 / (0.5 + 0.1 * k) for k in range(24)],
    "reference": [1.0 / (0.5 + 0.75 * k) for k in range(8)],
}


def trail_curriculum(schedule: str = "thesis", base: TrailParams | None = None) -> Curriculum:
    """The trail-length curriculum; ``base`` sets the other trail parameters (benchmark values by default)."""
    base = base or TrailParams()
    try:
        sched = TRAIL_SCHEDULES[schedule]
    except KeyError:
        raise ValueError(f"unknown trail schedule {schedule!r}; "
                         f"known: {', '.join(TRAIL_SCHEDULES)}") from None
    levels = tuple(base.with_(length=float(n), breaks=(b,)) for n, b in sched)
    return Curriculum(f"trail-{schedule}", "trail", levels, _trail_cont(base), tau=0.95)


def plume_curriculum(schedule: str = "thesis", base: PlumeParams | None = None) -> Curriculum:
    """The plume start-rate curriculum.

    ``base`` sets the other plume parameters (benchmark values by default).
    """
    base = base or PlumeParams()
    try:
        rates = PLUME_SCHEDULES[schedule]
    except KeyError:
        raise ValueError(f"unknown plume schedule {schedule!r}; "
                         f"known: {', '.join(PLUME_SCHEDULES)}") from None
    levels = tuple(base.with_(start_rate=r) for r in rates)
    return Curriculum(f"plume-{schedule}", "plume", levels, _plume_cont(base), tau=0.9)


def make_curriculum(world: str, schedule: str = "thesis"):
    """A world's curriculum by schedule name.

    "thesis", "reference", or "continuous" (a ``ContinuousGrid``).
    """
    if schedule == "continuous":
        return ContinuousGrid(make_curriculum(world, "thesis"))
    if world == "trail":
        return trail_curriculum(schedule)
    if world == "plume":
        return plume_curriculum(schedule)
    raise ValueError(f"unknown world {world!r}; known: trail, plume")
