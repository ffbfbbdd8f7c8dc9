"""Simulated sequence students (thesis 3.1) taught by a live daemon, many at once, over HTTP.

``run_grid_via_http(url, key, teachers, levels, eps, repeats)`` runs the
Figure 3.7 grid (``sim.bench.sequence``) through the API: every run is one
student of the daemon, created with ``PUT /v1/students/{id}`` (curriculum of N
levels, the teacher, ``decide_every = 3``, ``seed = run_seed(n, i_eps,
repeat)``) and driven by its own asyncio task:

1. the simulated student trains one block (T = 3 episodes) at the assigned
   level;
2. if it is on level N and trained (true log s_N > -0.05), or the run has hit
   its cap, the run ends, counting this block;
3. otherwise the block's three outcomes are POSTed as three trials, and the
   one decision they make is the next assignment.

With ``lag_blocks`` = k > 0, step 1 trains at the assignment answered k
posts earlier (a rig or an RL env that picks a new level up k blocks late):
its trials then run at a level the teacher has left, judged ``off_level``, or
``late`` for a student created with ``count_late``; a post may then make no
decision. With k = 0 (the default) it is ``run_teacher``'s loop step for step, with the same seeds on both
sides: the student's randomness depends only on its seed and blocks trained
(``sim.sequence``), and the engine cuts one teacher step per three counted
trials from a teacher seeded with the student's seed. So the decisions, and
the interactions to proficiency, are identical to the in-process benchmark
(``tests/clients/test_sequence_student.py`` checks it level by level).

Throughput counted here: one *interaction* is one block posted and answered
(one ``POST .../trials`` with three trials and one decision).
"""

from __future__ import annotations

import asyncio
import itertools
import logging
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from clients.http import AsyncTeachdClient
from sim.bench.sequence import CellResult, run_seed
from sim.sequence import SequenceStudents

log = logging.getLogger(__name__)

EPISODES = 3  # thesis T: episodes per interaction, and the engine's decide_every


class DecisionMismatch(RuntimeError):
    """The daemon answered a block with other than exactly one decision: the student is not configured as the
    benchmark needs (decide_every must be 3, every trial counted)."""


@dataclass(frozen=True)
class Run:
    teacher: str
    n: int
    eps: float
    i_eps: int
    repeat: int
    seed: int
    cap: int
    student_id: str
    teacher_params: dict[str, Any] | None = None
    lag_blocks: int = 0  # the student trains at the assignment answered this many posts earlier
    count_late: bool = False
    base_seed: int = 0  # the seed set (``run_seed``)

    def config(self) -> dict[str, Any]:
        """The student's PUT, as ``AsyncTeachdClient.put_student`` keywords."""
        late = {"count_late": True} if self.count_late else {}
        return {"curriculum": {"kind": "discrete", "levels": self.n},
                "teacher": {"name": self.teacher, "params": self.teacher_params or {}},
                "decide_every": EPISODES, "seed": self.seed, **late,
                "metadata": {"source": "clients.sequence_student", "eps": self.eps, "repeat": self.repeat}}


@dataclass
class RunResult:
    run: Run
    interactions: int
    capped: bool
    levels: list[int] = field(default_factory=list)  # the level assigned at each interaction, in order


def grid_runs(teachers, levels, eps_values, repeats: int, cap_factor: int = 100, cap: int | None = None,
              base_seed: int = 0, prefix: str | None = None, teacher_params: dict | None = None,
              lag_blocks: int = 0, count_late: bool = False) -> list[Run]:
    """The runs of ``run_teacher`` for each teacher, in its order, with its seeds and caps."""
    prefix = prefix or f"bench-{uuid.uuid4().hex[:8]}"
    runs = []
    for name in teachers:
        for n, ie in itertools.product(levels, range(len(eps_values))):
            for r in range(repeats):
                seed = run_seed(n, ie, r, base_seed)
                runs.append(Run(teacher=name, n=int(n), eps=float(eps_values[ie]), i_eps=ie, repeat=r,
                                seed=seed, cap=cap if cap is not None else cap_factor * int(n),
                                student_id=f"{prefix}.{name}.N{n}.e{ie}.r{r}", teacher_params=teacher_params,
                                lag_blocks=lag_blocks, count_late=count_late, base_seed=base_seed))
    return runs


async def drive(api: AsyncTeachdClient, run: Run,
                on_block: Callable[[Run, int, int, SequenceStudents], None] | None = None) -> RunResult:
    """One run, through the daemon (module docstring).

    ``on_block(run, t, level, student)`` is called after each block is trained (progress, plots of the
    simulated student's true state).
    """
    assigned = [(await api.put_student(run.student_id, **run.config())).assignment.level]
    student = SequenceStudents(np.array([run.eps]), run.n, np.array([run.seed], dtype=np.int64))
    goal = np.array([run.n])
    result = RunResult(run=run, interactions=0, capped=False)
    t = 0
    while True:
        t += 1
        level = assigned[max(0, len(assigned) - 1 - run.lag_blocks)]
        outcomes = student.train(np.array([level]))[0]
        result.levels.append(level)
        if on_block is not None:
            on_block(run, t, level, student)
        if level == run.n and bool(student.trained(goal)[0]):
            break
        if t >= run.cap:
            result.capped = True
            break
        trials = [{"trial_id": f"b{t}.{k}", "level": level, "outcome": "success" if o else "failure"}
                  for k, o in enumerate(outcomes)]
        answer = await api.post_trials(run.student_id, trials)
        allowed = (1,) if run.lag_blocks == 0 else (0, 1)  # a late block may decide nothing
        if len(answer.decisions) not in allowed:
            raise DecisionMismatch(f"{run.student_id}: block {t} gave {len(answer.decisions)} decisions, "
                                   f"not {' or '.join(map(str, allowed))}")
        assigned.append(answer.assignment.level)
    result.interactions = t
    return result


@dataclass
class HttpGrid:
    results: list[RunResult]
    wall_s: float
    requests: int  # PUTs and POSTs

    @property
    def posts(self) -> int:
        return sum(r.interactions - 1 for r in self.results)  # the last block of a run is not posted

    def throughput(self) -> dict[str, float]:
        return {"interactions": float(self.posts), "requests": float(self.requests), "wall_s": self.wall_s,
                "interactions_per_s": self.posts / self.wall_s if self.wall_s else 0.0,
                "trials_per_s": EPISODES * self.posts / self.wall_s if self.wall_s else 0.0}


async def run_runs(url: str, key: str | None, runs: list[Run], concurrency: int = 8,
                   on_done: Callable[[RunResult], None] | None = None,
                   on_block: Callable[[Run, int, int, SequenceStudents], None] | None = None) -> HttpGrid:
    """Drive every run, at most ``concurrency`` at a time, over one connection pool."""
    t0 = time.perf_counter()
    gate = asyncio.Semaphore(concurrency)
    async with AsyncTeachdClient(url, key, timeout_s=60.0, max_connections=concurrency) as api:
        async def one(run: Run) -> RunResult:
            async with gate:
                result = await drive(api, run, on_block)
            if on_done is not None:
                on_done(result)
            return result

        results = await asyncio.gather(*(one(r) for r in runs))
    wall = time.perf_counter() - t0
    requests = len(runs) + sum(r.interactions - 1 for r in results)
    return HttpGrid(results=list(results), wall_s=wall, requests=requests)


def cells(results: list[RunResult]) -> list[CellResult]:
    """Per (teacher, N, eps) cell, in grid order: the shape ``run_teacher`` returns."""
    out: dict[tuple[str, int, int], CellResult] = {}
    for r in results:
        k = (r.run.teacher, r.run.n, r.run.i_eps)
        cell = out.setdefault(k, CellResult(teacher=r.run.teacher, N=r.run.n, eps=r.run.eps))
        cell.interactions.append(r.interactions)
        cell.capped.append(r.capped)
        cell.base_seeds.append(r.run.base_seed)
    return list(out.values())


def run_grid_via_http(url: str, key: str | None, teachers, levels, eps, repeats: int, cap_factor: int = 100,
                      cap: int | None = None, concurrency: int = 8, prefix: str | None = None,
                      progress: bool = True, lag_blocks: int = 0, count_late: bool = False) -> dict[str, Any]:
    """The grid through the daemon; the JSON document of ``sim.bench.figures.run_grid`` plus ``http``."""
    runs = grid_runs(teachers, levels, eps, repeats, cap_factor=cap_factor, cap=cap, prefix=prefix,
                     lag_blocks=lag_blocks, count_late=count_late)
    bar = None
    if progress:
        import sys

        from tqdm import tqdm
        bar = tqdm(total=len(runs), desc="students", unit="student", file=sys.stderr)
    on_done = (lambda _: bar.update()) if bar else None
    grid = asyncio.run(run_runs(url, key, runs, concurrency, on_done=on_done))
    if bar is not None:
        bar.close()
    return {"wall_s": grid.wall_s, "teacher_s": {}, "results": [c.as_dict() for c in cells(grid.results)],
            "http": {**grid.throughput(), "concurrency": concurrency, "students": len(runs), "url": url},
            "trajectories": {r.run.student_id: r.levels for r in grid.results}}
