"""``teachd demo``: a daemon, a handful of simulated students under three teachers, live progress, plots.

``run_demo(url, key, config, out)``: one simulated sequence student (thesis
3.1) per (teacher, eps, repeat), all driven at once through the daemon at
``url`` (``clients.sequence_student.driver``: the benchmark's loop, seeds
``run_seed``). Each runs until it is proficient (the benchmark's criterion) or
has used ``budget`` interactions. Progress goes to ``progress`` (stderr) about
once a second: per teacher, each student's level, or a check mark and its
interactions once proficient.

Then it reads every student back from the daemon (the plots show what the
daemon stored, as ``teachd plot`` would) and writes to ``out``:

* ``demo_trajectories.png``: each student's level and success estimate over
  interactions (thesis Figures 3.3, 3.6), with the simulator's true success;
* ``demo_proficiency.png``: interactions to proficiency per teacher and eps;
* ``demo.png``: both in one figure (the README's);
* ``demo.json``: the numbers behind them.
"""

from __future__ import annotations

import asyncio
import json
import logging
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np

from clients.http import TeachdClient
from clients.sequence_student.driver import Run, RunResult, run_runs
from sim.bench.sequence import run_seed

from . import plots

log = logging.getLogger(__name__)

SHORT = {"incremental": "Incremental", "adaptive": "Adaptive", "pomcp": "POMCP"}


@dataclass(frozen=True)
class DemoConfig:
    teachers: tuple[str, ...] = ("incremental", "adaptive", "pomcp")
    eps: tuple[float, ...] = (-2.0, 0.0, 2.0)
    levels: int = 8
    repeats: int = 2
    budget: int = 300  # interactions per student at most
    # POMCP's default is 5000; 2000 keeps the demo near 20 s and still teaches eps = -2
    pomcp_simulations: int = 2000
    concurrency: int = 16
    prefix: str = "demo"

    def name(self, teacher: str) -> str:
        """How a teacher is shown: POMCP with its (demo-sized) budget, since that shapes how well it does."""
        shown = SHORT.get(teacher, teacher)
        return f"{shown} ({self.pomcp_simulations} sims)" if teacher == "pomcp" else shown

    def runs(self) -> list[Run]:
        runs = []
        for name in self.teachers:
            params = {"simulations": self.pomcp_simulations} if name == "pomcp" else None
            for ie, eps in enumerate(self.eps):
                for r in range(self.repeats):
                    runs.append(Run(teacher=name, n=self.levels, eps=float(eps), i_eps=ie, repeat=r,
                                    seed=run_seed(self.levels, ie, r), cap=self.budget, teacher_params=params,
                                    student_id=f"{self.prefix}.{name}.eps{eps:g}.r{r}"))
        return runs


@dataclass
class Progress:
    """Live state of every student, printed about once a second."""

    runs: list[Run]
    stream: IO[str] | None = None
    started: float = field(default_factory=time.perf_counter)
    level: dict[str, int] = field(default_factory=dict)
    done: dict[str, RunResult] = field(default_factory=dict)
    blocks: int = 0
    truth: dict[str, list[tuple[int, float]]] = field(default_factory=dict)

    def on_block(self, run: Run, t: int, level: int, student) -> None:
        self.blocks += 1
        self.level[run.student_id] = level
        # True success on the assigned level after this block: what the teacher's estimate estimates.
        s = float(np.exp(student.log_success(np.array([level]))[0]))
        self.truth.setdefault(run.student_id, []).append((3 * t, s))

    def on_done(self, result: RunResult) -> None:
        self.done[result.run.student_id] = result

    def line(self) -> str:
        parts = []
        for name in dict.fromkeys(r.teacher for r in self.runs):
            cells = []
            for r in (r for r in self.runs if r.teacher == name):
                d = self.done.get(r.student_id)
                if d is not None:
                    cells.append(f"{'cap' if d.capped else '✓'}{d.interactions}")
                else:
                    cells.append(f"L{self.level.get(r.student_id, '-')}")
            parts.append(f"{SHORT.get(name, name)} [{' '.join(cells)}]")
        elapsed = time.perf_counter() - self.started
        return (f"{elapsed:5.1f} s  " + "  ".join(parts) +
                f"  | {self.blocks} interactions, {self.blocks / max(elapsed, 1e-9):.0f}/s")

    def show(self) -> None:
        if self.stream is not None:
            print(self.line(), file=self.stream, flush=True)


async def _drive_with_progress(url: str, key: str | None, config: DemoConfig, progress: Progress,
                               every_s: float) -> list[RunResult]:
    async def ticker():
        while True:
            await asyncio.sleep(every_s)
            progress.show()

    tick = asyncio.create_task(ticker())
    try:
        grid = await run_runs(url, key, progress.runs, config.concurrency, on_done=progress.on_done,
                              on_block=progress.on_block)
    finally:
        tick.cancel()
    progress.show()
    return grid.results


def run_demo(url: str, key: str | None, config: DemoConfig, out: str | Path,
             progress: IO[str] | None = None, quiet: bool = False, every_s: float = 1.0) -> dict[str, Any]:
    """Run the students, read them back, write the plots and ``demo.json``; returns that document.

    Progress lines go to ``progress`` (default: the current ``sys.stderr``), none with ``quiet``.
    """
    progress = None if quiet else (progress or sys.stderr)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    prog = Progress(runs=config.runs(), stream=progress)
    results = asyncio.run(_drive_with_progress(url, key, config, prog, every_s))
    drive_s = time.perf_counter() - t0

    with TeachdClient(url, key, timeout_s=60.0) as api:
        histories = []
        for r in results:
            h = plots.fetch(api, r.run.student_id)
            h.truth = prog.truth.get(r.run.student_id, [])
            h.proficient_at = None if r.capped else 3 * r.interactions
            h.title = f"{config.name(r.run.teacher)}, ε = {r.run.eps:g}" + (
                f" (#{r.run.repeat + 1})" if r.run.repeat else "")
            h.unfinished = f"not proficient in {config.budget}"
            histories.append(h)
    rows = [{"teacher": r.run.teacher, "label": config.name(r.run.teacher), "group": f"ε = {r.run.eps:g}",
             "eps": r.run.eps, "steps": r.interactions,
             "capped": r.capped, "student_id": r.run.student_id} for r in results]
    files = {"trajectories": plots.trajectories(histories, out / "demo_trajectories.png", per="interactions",
                                                cols=len(config.eps)),
             "proficiency": plots.proficiency(rows, out / "demo_proficiency.png"),
             # The README's figure: the first student of each (teacher, eps); the bars use them all.
             "combined": combined([h for h, r in zip(histories, results, strict=True) if r.run.repeat == 0],
                                  rows, out / "demo.png", cols=len(config.eps))}
    doc = {"config": asdict(config), "url": url, "drive_s": drive_s, "wall_s": time.perf_counter() - t0,
           "interactions": prog.blocks, "students": rows, "files": {k: str(v) for k, v in files.items()}}
    (out / "demo.json").write_text(json.dumps(doc, indent=1))
    return doc


def combined(histories: list[plots.History], rows: list[dict[str, Any]], path: Path, cols: int) -> Path:
    """Trajectories (a panel per student, teachers by row) over the proficiency bars, in one PNG."""
    plt = plots._pyplot()
    shown = histories[:plots.MAX_PANELS]
    cols = max(1, min(cols, len(shown)))
    n_rows = (len(shown) + cols - 1) // cols
    fig = plt.figure(figsize=(4.6 * cols, 2.3 * n_rows + 3.2))
    grid = fig.add_gridspec(n_rows + 1, cols, height_ratios=[1.0] * n_rows + [1.35])
    for i, h in enumerate(shown):
        ax = fig.add_subplot(grid[i // cols, i % cols])
        plots.draw_trajectory(ax, h, per="interactions")
        if i // cols == n_rows - 1:
            ax.set_xlabel("interactions (blocks of 3 trials)", fontsize=8)
    ax = fig.add_subplot(grid[n_rows, :])
    plots.draw_proficiency(ax, rows, "interactions")
    fig.suptitle("teachd demo: level (red), teacher's success estimate (orange), true success (dotted); "
                 "dashed: proficient", fontsize=9)
    fig.tight_layout()
    return plots._save(fig, plt, path)
