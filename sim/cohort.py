"""Cohorts taught one after another, the prior refit as they finish (issue 16): does a learned prior pay?

A cohort is the first ``students`` students of a population (``sim.zoo.population``)
taught in order by one planner (``pomcp-robust`` by default). Every
``refit_every`` finished students the prior is refit
(``server.teaching.priors.fit_prior``) on the posteriors of all students finished
so far (each one's belief particles at its finish, as the daemon reads them: at
its first graduation, else at the end of its teaching, with the prior it
started from), and every later student starts from the newest prior
(``teacher.params.prior``: it is part of that student's config, so its decisions
stay a pure function of config and transcript, and a later refit changes no
taught student). The same students, with the same seeds, are taught again under
the flat prior; after the cohort, outliers of the population (``sds`` sds out,
slow and fast) are taught under the last prior and under the flat one.

The student simulation and the teacher loop are apart: a ``Job`` names the
student (it builds the zoo student and its seed) and the prior it starts
from; a ``Teach`` takes a job and returns the ``Taught`` run (trials, final
state, transcript, decisions). ``teach_in_process`` is the Engine in this
process, exactly as the zoo drives it (``sim.zoo.run.teach``); a driver that
teaches through the daemon (in ``clients``, which may import this module)
gives ``run_cohort`` its own ``Teach`` and the same students follow.

Students between two refits share their prior, so they run in parallel
(``workers`` processes); every number is a function of (population, index,
teacher, parameters, fit settings), whatever the pool's size.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from server.teaching import priors
from server.teaching.priors import Prior
from server.teaching.teachers import make_teacher
from server.teaching.teachers.pomcp import PomcpConfig

from .zoo.population import Population, population
from .zoo.run import CAP_PER_LEVEL, LEVELS, Taught, engine_for, teach

DEFAULT_TEACHER = "pomcp-robust"
ORACLE = "oracle"
OUTLIER_DIRECTIONS = ("slow", "fast")


@dataclass(frozen=True)
class Fit:
    """How the prior is fit (``priors.fit_prior``'s settings)."""

    components: int = 1
    broad: float = 0.2
    min_sd: float = 0.1
    iterations: int = 200


@dataclass(frozen=True)
class Cohort:
    """What is taught: which students, by which teacher, refit how often and how, and the outliers after."""

    population: str = "line"
    students: int = 40
    first: int = 0  # the population's index of the cohort's first student (another cohort: other animals)
    refit_every: int = 5
    teacher: str = DEFAULT_TEACHER
    teacher_params: dict[str, Any] = field(default_factory=dict)
    levels: int = LEVELS
    cap: int = LEVELS * CAP_PER_LEVEL
    fit: Fit = Fit()
    outliers: int = 3  # seeds per outlier direction
    outlier_sds: float = 3.0


@dataclass(frozen=True)
class Job:
    """One student to teach: the ``index``-th of the population, or outlier ``repeat`` of ``direction``."""

    cohort: Cohort
    prior: dict[str, Any] | None
    index: int | None = None
    direction: str | None = None
    repeat: int = 0
    oracle: bool = False  # taught by the oracle (``sim.oracle``: it reads the student's true state) instead

    def student(self):
        """(the zoo student, its seed: the learner's and the teacher's)."""
        pop = population(self.cohort.population)
        if self.direction is None:
            assert self.index is not None
            i = self.cohort.first + self.index
            return pop.student(i, self.cohort.levels), pop.student_seed(i)
        _, s = pop.outlier(self.repeat, self.cohort.levels, self.direction, self.cohort.outlier_sds)
        return s, s.seed


Teach = Callable[[Job], Taught]


def teacher_params(cohort: Cohort, prior: dict[str, Any] | None) -> dict[str, Any]:
    """The teacher's parameters for a student started from ``prior`` (None: the flat prior)."""
    return {**cohort.teacher_params, **({"prior": prior} if prior is not None else {})}


def teach_in_process(job: Job) -> Taught:
    """``job`` taught by the Engine in this process (``sim.zoo.run.teach``)."""
    student, seed = job.student()
    c = job.cohort
    if job.oracle:
        return teach(engine_for(ORACLE, c.levels, student, seed, {}), student, c.cap, oracle=True)
    return teach(engine_for(c.teacher, c.levels, student, seed, teacher_params(c, job.prior)), student, c.cap)


def posterior(taught: Taught, params: Sequence[str]) -> np.ndarray:
    """The student's belief particles over ``params`` (unconstrained coordinates) at its finish: its first
    graduation, however long it was taught after (a rig keeping a graduated animal on); else where its teaching
    ended (the trainer stops it: the daemon's archive)."""
    state = taught.graduated_state if taught.graduated_state is not None else taught.state
    return priors.posterior_samples(state["teacher"], params)


def planner_config(cohort: Cohort) -> PomcpConfig:
    """The cohort's teacher config; ValueError unless the teacher takes a prior (a POMCP planner)."""
    config = make_teacher(cohort.teacher, cohort.teacher_params).config
    if not isinstance(config, PomcpConfig):
        raise ValueError(f"teacher {cohort.teacher!r} has no belief to start from a prior; use pomcp-robust or "
                         "pomcp")
    if why := config.fit_refusal():
        raise ValueError(why)
    return config


def refit(cohort: Cohort, finished: list[tuple[np.ndarray, Prior | None]]) -> Prior:
    """The prior fit on the finished students' (posterior particles, prior they started from)."""
    config = planner_config(cohort)
    f = cohort.fit
    return priors.fit_prior([s for s, _ in finished], [p for _, p in finished], config.prior_bounds(),
                            config.prior_params, components=f.components, broad=f.broad, min_sd=f.min_sd,
                            iterations=f.iterations)


def _timed(job: Job, how: Teach) -> tuple[Taught, float]:
    c0 = time.process_time()
    taught = how(job)
    return taught, time.process_time() - c0


class _Runner:
    """Teaches jobs on a process pool (or in this process), adding up their CPU time."""

    def __init__(self, how: Teach, workers: int):
        self.how, self.cpu = how, 0.0
        self.pool = ProcessPoolExecutor(max_workers=workers) if workers > 1 else None

    def __call__(self, jobs: list[Job], how: Teach | None = None) -> list[Taught]:
        how = how or self.how
        if self.pool:
            out = list(self.pool.map(_timed, jobs, [how] * len(jobs)))
        else:
            out = [_timed(j, how) for j in jobs]
        self.cpu += sum(c for _, c in out)
        return [t for t, _ in out]

    def __enter__(self) -> _Runner:
        return self

    def __exit__(self, *exc: object) -> None:
        if self.pool:
            self.pool.shutdown()


def run_cohort(cohort: Cohort, how: Teach = teach_in_process, workers: int = 2, keep: Sequence[int] = (),
               progress: Callable[[str], None] | None = None, oracle: bool = False) -> dict[str, Any]:
    """Teach the cohort under its learned prior and under the flat one, then the outliers.

    Returns ``{"config", "wall_s", "cpu_s", "students", "outliers", "priors", "kept"}``: per student its
    parameters, and ``flat`` / ``prior`` runs (trials, capped, which prior); ``priors``: every fitted prior;
    ``kept``: the prior arm's ``Taught`` of the students in ``keep`` (for replay checks; not JSON).

    ``oracle``: each student is also taught by the oracle (in this process's engine whatever ``how`` is: the
    daemon never sees a student's true state), its ``oracle`` run: what no prior can beat, since a prior
    tells the teacher at most the student's parameters and the oracle knows them and its learned state too
    (it knows nothing of lapses: on a lapsing student it is no longer exact)."""
    params = planner_config(cohort).prior_params  # refuse a bad teacher or parameter before any work
    pop: Population = population(cohort.population)
    t0 = time.perf_counter()
    n, k = cohort.students, cohort.refit_every
    with _Runner(how, workers) as run:
        # The flat arm: every student independent. Under the prior arm, students before the first refit are
        # the same runs (same config), so they are taken from it.
        flat = run([Job(cohort, None, index=i) for i in range(n)])
        _say(progress, f"flat prior: {n} students, {time.perf_counter() - t0:.0f} s")
        known = run([Job(cohort, None, index=i, oracle=True) for i in range(n)], teach_in_process) if oracle else []
        if oracle:
            _say(progress, f"oracle: {n} students, {time.perf_counter() - t0:.0f} s")
        fitted: list[Prior] = []
        taught: list[Taught] = []
        which: list[int | None] = []
        finished: list[tuple[np.ndarray, Prior | None]] = []
        for start in range(0, n, k):
            block = range(start, min(start + k, n))
            prior = fitted[-1] if fitted else None
            if prior is None:
                runs = [flat[i] for i in block]
            else:
                runs = run([Job(cohort, prior.model_dump(mode="json"), index=i) for i in block])
            taught += runs
            which += [len(fitted) - 1 if fitted else None] * len(runs)
            finished += [(posterior(t, params), prior) for t in runs]
            if block.stop < n:
                fitted.append(refit(cohort, finished))
            _say(progress, f"prior: {block.stop}/{n} students, {time.perf_counter() - t0:.0f} s")
        fitted.append(refit(cohort, finished))
        r0 = cohort.first // max(n, 1) * cohort.outliers  # another cohort of the population: other outlier seeds
        outliers = _outliers(cohort, fitted[-1], range(r0, r0 + cohort.outliers), run)
        _say(progress, f"outliers: {2 * len(outliers)} runs, {time.perf_counter() - t0:.0f} s")
    students = []
    for i in range(n):
        line, p = pop.draw(cohort.first + i)
        students.append({"index": i, "line": line, "params": p, "seed": pop.student_seed(cohort.first + i),
                         "flat": _run_record(flat[i]), "prior": {**_run_record(taught[i]), "fit": which[i]},
                         **({"oracle": _run_record(known[i])} if oracle else {})})
    return {"config": {**asdict(cohort), "workers": workers}, "wall_s": time.perf_counter() - t0,
            "cpu_s": run.cpu, "students": students, "outliers": outliers,
            "priors": [p.model_dump(mode="json") for p in fitted], "kept": {i: (taught[i], which[i]) for i in keep}}


def run_outliers(cohort: Cohort, prior: Prior, repeats: Sequence[int], how: Teach = teach_in_process,
                 workers: int = 2) -> dict[str, Any]:
    """Only the outliers of ``repeats``, under ``prior`` (a cohort's last, from an earlier run) and the flat one:
    more outlier seeds without teaching the cohort again. ``{"config", "wall_s", "cpu_s", "outliers"}``."""
    planner_config(cohort)
    t0 = time.perf_counter()
    with _Runner(how, workers) as run:
        outliers = _outliers(cohort, prior, repeats, run)
    return {"config": {**asdict(cohort), "workers": workers, "prior": prior.model_dump(mode="json")},
            "wall_s": time.perf_counter() - t0, "cpu_s": run.cpu, "outliers": outliers}


def _outliers(cohort: Cohort, prior: Prior, repeats: Sequence[int], run: _Runner) -> list[dict[str, Any]]:
    pop = population(cohort.population)
    jobs = [Job(cohort, p, direction=d, repeat=r) for d in OUTLIER_DIRECTIONS for r in repeats
            for p in (None, prior.model_dump(mode="json"))]
    runs = run(jobs)
    out = []
    for j in range(0, len(jobs), 2):
        d, r = jobs[j].direction or "", jobs[j].repeat
        p, s = pop.outlier(r, cohort.levels, d, cohort.outlier_sds)
        out.append({"direction": d, "repeat": r, "params": p, "seed": s.seed, "flat": _run_record(runs[j]),
                    "prior": _run_record(runs[j + 1])})
    return out


def _run_record(t: Taught) -> dict[str, Any]:
    return {"trials": t.trials, "capped": t.capped}


def _say(progress: Callable[[str], None] | None, text: str) -> None:
    if progress:
        progress(text)


def geometric_mean_ratio(doc: dict[str, Any], first: int = 11, last: int = 40, arm: str = "prior") -> float:
    """Geometric mean over students ``first``..``last`` (1-based) of trials under ``arm`` (the learned prior, or
    the oracle) / under the flat prior."""
    rows = doc["students"][first - 1:last]
    return float(np.exp(np.mean([np.log(r[arm]["trials"] / r["flat"]["trials"]) for r in rows])))
