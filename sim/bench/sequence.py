"""Figure 3.7 and Figure A.5: interactions to proficiency, per teacher, N and eps.

One run: a fresh student with bias eps on a curriculum of N levels. Each
interaction trains it for one block (T = 3 episodes) at the assigned level;
it is *trained* when the level is N and its true log s_N > -0.05, checked
after every block (reference 2.3). Otherwise the teacher sees the block's
outcomes and assigns the next level. ``interactions`` counts blocks until
trained; a run that is not trained after ``cap`` blocks counts ``cap`` and is
marked capped. The reference reports ``len(traj)``, which is interactions + 1
for its Adaptive, Incremental, Matiisen, Random and Final runners and
interactions for its Beta and Particle runners (spec 2.3).

All runs of one teacher advance together as one batch (students and teacher
state are arrays); a finished run leaves the batch.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np

from server.teaching import state as state_codec
from server.teaching.teachers import make_teacher
from sim import oracle as _oracle  # noqa: F401  (registers the simulation-only "oracle" teacher)
from sim.sequence import SequenceStudents


@dataclass
class CellResult:
    teacher: str
    N: int
    eps: float
    interactions: list[int] = field(default_factory=list)
    capped: list[bool] = field(default_factory=list)
    base_seeds: list[int] = field(default_factory=list)  # each run's seed set (``run_seed``'s base_seed)

    def as_dict(self) -> dict:
        return {"teacher": self.teacher, "N": self.N, "eps": self.eps, "interactions": self.interactions,
                "capped": self.capped, "base_seeds": self.base_seeds}


def run_seed(n: int, i_eps: int, repeat: int, base_seed: int = 0) -> int:
    return base_seed + 100_000 * n + 1_000 * i_eps + repeat


def shared_runs(base_seeds, repeats: int) -> tuple[int, int] | None:
    """Two seed sets (base seeds) of ``repeats`` runs a cell that share runs, or None. A set's runs in a cell
    are ``repeats`` consecutive seeds from its base (``run_seed``), so two sets are independent only when their
    bases are at least ``repeats`` apart (0, 100, 200, ... for up to 100 repeats)."""
    bases = sorted(base_seeds)
    for a, b in itertools.pairwise(bases):
        if b - a < repeats:
            return a, b
    return None


def run_teacher(name: str, levels, eps_values, repeats: int, cap_factor: int = 100, cap: int | None = None,
                base_seed: int = 0, teacher_params: dict | None = None, sigma: float | None = None,
                resolution: float = 0.01, on_block=None) -> list[CellResult]:
    """Run every (N, eps, repeat) of one teacher as one batch; returns one CellResult per cell."""
    cells = list(itertools.product(levels, range(len(eps_values))))
    runs = [(n, ie, r) for n, ie in cells for r in range(repeats)]
    n_arr = np.array([n for n, _, _ in runs], dtype=np.int64)
    eps_arr = np.array([eps_values[ie] for _, ie, _ in runs], dtype=np.float64)
    seeds = np.array([run_seed(n, ie, r, base_seed) for n, ie, r in runs], dtype=np.int64)
    caps = np.array([cap if cap is not None else cap_factor * n for n, _, _ in runs], dtype=np.int64)
    n_max = int(n_arr.max())

    teacher = make_teacher(name, teacher_params)
    if teacher.curriculum_kind == "continuous":
        # Thesis 5.1: effective length N on a grid of dx, start and increment one effective unit.
        steps = round(1 / resolution)
        students = SequenceStudents.continuous(eps_arr, n_max, seeds, resolution=resolution)
        n_arr = n_arr * steps
        state = teacher.init_batch(n_arr, seeds, start=np.full(len(runs), float(steps)),
                                   increment=np.full(len(runs), float(steps)))
    else:
        if sigma is None:
            students = SequenceStudents(eps_arr, n_max, seeds)
        else:
            students = SequenceStudents.heterogeneous(eps_arr, sigma, n_max, seeds)
        state = teacher.init_batch(n_arr, seeds)
    alive = np.arange(len(runs))  # original indices of the runs still in the batch
    result_n = np.zeros(len(runs), dtype=np.int64)
    result_capped = np.zeros(len(runs), dtype=bool)

    t = 0
    while len(alive):
        t += 1
        level = state["level"]
        outcomes = students.train(level)
        trained = (level == n_arr[alive]) & students.trained(n_arr[alive])
        over = ~trained & (t >= caps[alive])
        finished = trained | over
        if finished.any():
            result_n[alive[finished]] = t
            result_capped[alive[over]] = True
            keep = ~finished
            alive = alive[keep]
            students.keep(keep)
            state = state_codec.take(state, keep)
            outcomes = outcomes[keep]
        if len(alive):
            if getattr(teacher, "needs_student_state", False):  # the oracle: true hidden state
                state = teacher.observe_students(state, students.q, students.eps, students.lr)
            _, state = teacher.step_batch(state, outcomes)
        if on_block is not None:
            on_block(t, len(alive))

    results = []
    for n, ie in cells:
        cell = CellResult(teacher=name, N=int(n), eps=float(eps_values[ie]))
        for i, (rn, rie, _) in enumerate(runs):
            if rn == n and rie == ie:
                cell.interactions.append(int(result_n[i]))
                cell.capped.append(bool(result_capped[i]))
                cell.base_seeds.append(base_seed)
        results.append(cell)
    return results
