"""Populations of zoo students: a cohort of one line (issue 16), the students a learned prior is fit on.

A lab's animals of one line are not one student: each has its own bias, learning
rate and lapse rate, drawn from the line's distribution. ``Line`` is such a
distribution, independent in each parameter, in the coordinates the planners'
priors use (``server.teaching.priors``): ``eps`` normal, ``lr`` and ``lapse``
logit-normal (for rates this small, nearly log-normal). A ``Population`` is a
mixture of lines (one line, or two: a cohort from two breeding lines).

Every student is a ``LapsingStudent`` (the zoo's family with lapses) with its
own seed. The draws of student ``i`` are a pure function of (population seed,
``i``), so student 17 of a cohort is the same animal under every teacher and
prior, and a second cohort of the same population is other animals.

``outlier``: a student of the population's first line ``sds`` standard
deviations out (Mahalanobis distance: each of the three parameters
``sds / sqrt(3)`` sds out), slow (lower bias and rate, more lapses) or fast
(the other way): the student a prior that is too narrow would ruin. A draw
of the line lies that far out with probability P(chi2_3 > 9) = 2.9% at 3 sds;
every parameter 3 sds out at once (distance 5.2) would be a 1-in-50,000
animal, and its slow side cannot learn the task within the zoo's cap under
any teacher.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from server.teaching import rng

from .families import LapsingStudent

STREAM_POPULATION = 13
PARAMS = ("eps", "lr", "lapse")


@dataclass(frozen=True)
class Line:
    """One line: per parameter (mean, sd) in prior coordinates (eps; logit of lr and of lapse)."""

    eps: tuple[float, float]
    lr: tuple[float, float]
    lapse: tuple[float, float]

    def at(self, z: np.ndarray) -> dict[str, float]:
        """The parameters ``z`` (one standard normal per parameter, in ``PARAMS`` order) of the line's sds out."""
        out = {}
        for name, zi in zip(PARAMS, z, strict=True):
            mean, sd = getattr(self, name)
            x = mean + sd * float(zi)
            out[name] = x if name == "eps" else 1.0 / (1.0 + math.exp(-x))
        return out


def _logit(p: float) -> float:
    return math.log(p / (1.0 - p))


@dataclass(frozen=True)
class Population:
    """A mixture of lines; ``student(i)`` draws the i-th student."""

    name: str
    summary: str
    lines: tuple[Line, ...]
    weights: tuple[float, ...] = (1.0,)
    seed: int = 0

    def draw(self, i: int) -> tuple[int, dict[str, float]]:
        """Student ``i``'s (line, parameters)."""
        key = rng.key(self.seed, STREAM_POPULATION, i)
        u = rng.uniform(rng.key(key, 0), (1,))[0]
        line = int(min(np.searchsorted(np.cumsum(self.weights), u, side="right"), len(self.lines) - 1))
        return line, self.lines[line].at(rng.normal(rng.key(key, 1), (len(PARAMS),)))

    def student(self, i: int, levels: int) -> LapsingStudent:
        _, p = self.draw(i)
        return make_student(p, levels, self.student_seed(i))

    def student_seed(self, i: int) -> int:
        """The learner's own seed (its trials' randomness), apart from the draw of its parameters."""
        return int(rng.key(self.seed, STREAM_POPULATION, i, 1) >> np.uint64(33))

    def outlier(self, repeat: int, levels: int, direction: str = "slow", sds: float = 3.0
                ) -> tuple[dict[str, float], LapsingStudent]:
        """An outlier of the first line, ``sds`` sds out (Mahalanobis); ``repeat`` gives its seed (its
        parameters are fixed)."""
        signs = {"slow": (-1.0, -1.0, 1.0), "fast": (1.0, 1.0, -1.0)}
        if direction not in signs:
            raise ValueError(f"outlier direction: one of {', '.join(signs)}, not {direction!r}")
        p = self.lines[0].at(sds / math.sqrt(len(PARAMS)) * np.array(signs[direction]))
        return p, make_student(p, levels, self.student_seed(-1 - repeat))


def make_student(params: dict[str, float], levels: int, seed: int) -> LapsingStudent:
    return LapsingStudent(levels, seed, lapse_rate=params["lapse"], eps=params["eps"], lr=params["lr"])


#: The issue's line: eps ~ N(-1.5, 0.4), lr log-normal around 0.08 (sd 0.3 in log), lapse around 5%.
LINE_A = Line(eps=(-1.5, 0.4), lr=(_logit(0.08), 0.3), lapse=(_logit(0.05), 0.4))
#: A second line, easier and faster: eps ~ N(-0.5, 0.5), lr around 0.15.
LINE_B = Line(eps=(-0.5, 0.5), lr=(_logit(0.15), 0.3), lapse=(_logit(0.05), 0.4))

#: The issue's line without lapses (a lapse rate of 1e-9): the student the oracle models exactly.
LINE_A_STEADY = Line(eps=LINE_A.eps, lr=LINE_A.lr, lapse=(_logit(1e-9), 0.0))

POPULATIONS: dict[str, Population] = {p.name: p for p in (
    Population("line", "one line: eps N(-1.5, 0.4), lr ~0.08 (log sd 0.3), lapse ~5%", (LINE_A,), seed=1601),
    # the same seed: student i has line's eps and lr and its trials' random numbers, and never lapses
    Population("line-steady", "the line's students without their lapses (same eps, lr and seeds)", (LINE_A_STEADY,),
               seed=1601),
    Population("line-b", "an easier, faster line: eps N(-0.5, 0.5), lr ~0.15, lapse ~5%", (LINE_B,), seed=1602),
    Population("two-lines", "half from each line", (LINE_A, LINE_B), (0.5, 0.5), seed=1603),
)}


def population(name: str) -> Population:
    try:
        return POPULATIONS[name]
    except KeyError:
        raise ValueError(f"unknown population {name!r}; known: {', '.join(POPULATIONS)}") from None
