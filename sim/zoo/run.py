"""The zoo's episode loop: one zoo student taught by one teacher through the Engine, in-process.

A run gives a fresh student of a family (``sim.zoo.families``) to a teacher
driven exactly as the daemon drives it (``server.teaching.engine.Engine``:
the student's ``StudentConfig`` carries the family's ``decide_every`` and
counting rules, block ends go in as engine rule 5, every trial is reported at
the level it was assigned). After every trial the student is checked on its
true hidden state: it is *proficient* when the trial ran on the final level N
and its true log s_N > -0.05 (Figure 3.7's criterion, checked after every
trial instead of every block of 3). ``trials`` counts every trial run until
then, omitted, aborted and lapsed ones included (what a lab pays for); a run
not proficient after ``cap`` trials counts ``cap`` and is marked capped.

The oracle (``sim.oracle``, simulation only) is given the student's true
``(q_r, eps, lr)`` before every trial's report, so whatever decision that
report triggers rests on the truth.

``run_zoo`` spreads the runs over a process pool; every number of a run is a
function of its (teacher, family, params, repeat), so the pool's size and
order change nothing.
"""

from __future__ import annotations

import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from typing import Any

from server.teaching import state as state_codec
from server.teaching.config import StudentConfig, TeacherSpec, resolve_config
from server.teaching.curriculum import DiscreteCurriculum
from server.teaching.engine import Engine
from server.teaching.records import DecisionRecord, TrialObservation
from server.teaching.teachers import PRESETS, TEACHERS, make_teacher
from sim import oracle as _oracle  # noqa: F401  (registers the simulation-only "oracle" teacher)

from .families import Family, family

LEVELS = 5  # the thesis grid's middle size; --levels 10 costs more than twice as much (docs/zoo.md)
CAP_PER_LEVEL = 300  # trials: Figure 3.7's cap of 100 N blocks of 3
DEFAULT_TEACHERS = ("incremental", "adaptive", "pomcp", "oracle")
# Relative cost of a trial under each teacher, to start the slow runs first.
_COST = {"pomcp": 50.0, "oracle": 50.0, "pomcp-robust": 10.0, "incremental-particle": 5.0}


@dataclass(frozen=True)
class Run:
    teacher: str
    family: str
    params: dict[str, Any]
    repeat: int
    levels: int = LEVELS
    cap: int = LEVELS * CAP_PER_LEVEL
    base_seed: int = 0
    teacher_params: dict[str, Any] | None = None


def needs_student_state(teacher: str) -> bool:
    cls = TEACHERS.get(PRESETS.get(teacher, {}).get("teacher", teacher))
    return bool(getattr(cls, "needs_student_state", False))


def engine_for(teacher: str, levels: int, student, seed: int, teacher_params: dict | None = None,
               decide_every: int | None = None) -> Engine:
    """The Engine that teaches ``student``: its config says how the client decides and counts (``decide_every``:
    the client's block size instead of the student's)."""
    simulation_only = needs_student_state(teacher)
    spec_name = "pomcp" if simulation_only else teacher
    params = dict(teacher_params or {})
    if simulation_only:  # the daemon refuses such teachers, so resolve the config as POMCP's and swap in
        params = make_teacher(teacher, params).config.model_dump()
    config = resolve_config(StudentConfig(
        curriculum=DiscreteCurriculum(levels=levels), teacher=TeacherSpec(name=spec_name, params=params),
        decide_every=decide_every or student.decide_every, count_omission=student.count_omission,
        count_abort=student.count_abort, seed=seed))
    engine = Engine(config)
    if simulation_only:
        engine.teacher = make_teacher(teacher, params)
    return engine


def run_one(run: Run) -> tuple[int, bool]:
    """``(trials to proficiency, capped)`` for one run."""
    fam = family(run.family)
    seed = fam.seed(run.repeat, run.base_seed)
    student = fam.make(run.levels, seed, run.params)
    taught = teach(engine_for(run.teacher, run.levels, student, seed, run.teacher_params), student, run.cap,
                   oracle=needs_student_state(run.teacher))
    return taught.trials, taught.capped


@dataclass
class Taught:
    """One student taught: trials until proficient (the cap if never), the engine's state then, every trial
    as reported (what a replay of the student takes) and every decision (0, the first assignment, first)."""

    trials: int
    capped: bool
    state: dict[str, Any]
    observations: list[TrialObservation]
    decisions: list[DecisionRecord]
    #: The engine's state right after its first graduation (None: never graduated): where the daemon reads the
    #: belief of a cohort's student that graduated (``server.service.fitting``), however long it is taught after.
    graduated_state: dict[str, Any] | None = None


def teach(engine: Engine, student, cap: int, oracle: bool = False) -> Taught:
    """Teach ``student`` through ``engine`` until it is proficient on the final level or ``cap`` trials ran.

    ``oracle``: the teacher reads the student's true state before each report (``needs_student_state``)."""
    levels = engine.config.curriculum.size
    first, state = engine.start()
    level = state["level"]
    observations: list[TrialObservation] = []
    decisions = [first]
    graduated: dict[str, Any] | None = None
    for t in range(1, cap + 1):
        trial = step(student, level, levels)
        if trial is None:
            return Taught(t, False, state, observations, decisions, graduated)
        if oracle:
            state = {**state, "teacher": _observed(engine, state["teacher"], student)}
        observations.append(trial)
        observed = engine.observe(state, observations[-1:])
        decisions += observed.decisions
        state = observed.state
        if graduated is None and any(d.action == "graduate" for d in observed.decisions):
            graduated = state  # one trial observed: the graduation is its last decision
        level = state["level"]
    return Taught(cap, True, state, observations, decisions, graduated)


def step(student, level: int, levels: int) -> TrialObservation | None:
    """One trial of ``student`` at the ``level`` it was assigned: the trial as its client reports it, or None when
    the trial found it proficient (the run ends there; that trial counts, and is not reported). ``teach`` and
    drivers that teach through the daemon (``clients.cohort_bench``) step students with it."""
    outcome = student.trial(level)
    if level == levels and student.knows(levels):
        return None
    return TrialObservation(level, outcome, block_end=student.block_end())


def _observed(engine: Engine, tstate: dict, student) -> dict:
    q, eps, lr = student.hidden()
    batch = engine.teacher.observe_students(state_codec.from_json(tstate), q, eps, lr)
    return state_codec.to_json(batch)


ORACLE_SCOPES = ("defaults", "exact", "all")


def plan(teachers, families, points: str = "ends", overrides: dict | None = None, oracle: str = "defaults"
         ) -> list[tuple[str, str, dict[str, Any]]]:
    """The (teacher, family, params) cells of a zoo run, in table order.

    ``overrides`` apply to every point of the families that have the parameter.
    A teacher that reads the true state (the oracle) runs, by ``oracle``: at the
    default point of each family whose dynamics are its model
    (``Family.oracle_exact``; ``defaults``, which keeps the default zoo's cost
    down), at every point of those families (``exact``), or everywhere (``all``).
    """
    if oracle not in ORACLE_SCOPES:
        raise ValueError(f"oracle: one of {', '.join(ORACLE_SCOPES)}, not {oracle!r}")
    known = {k for name in families for k in _family(name).defaults}
    unknown = set(overrides or {}) - known
    if unknown:
        raise ValueError(f"no family among {', '.join(families)} has parameter {', '.join(sorted(unknown))}")
    cells = []
    for name in families:
        family = _family(name)
        own = {k: v for k, v in (overrides or {}).items() if k in family.defaults}
        for i, point in enumerate(family.points(points)):
            params = family.params(**{**point, **own})
            for teacher in teachers:
                if needs_student_state(teacher) and oracle != "all" and not (
                        family.oracle_exact and (oracle == "exact" or i == 0)):
                    continue
                if (teacher, name, params) not in cells:
                    cells.append((teacher, name, params))
    return cells


def run_zoo(teachers, families, repeats: int, points: str = "ends", levels: int = LEVELS, cap: int | None = None,
            base_seed: int = 0, teacher_params: dict[str, dict] | None = None, overrides: dict | None = None,
            oracle: str = "defaults", workers: int = 2, progress: bool = True) -> dict:
    """Every (teacher, family point, repeat); returns ``{"wall_s", "cpu_s", "config", "results"}``.

    ``cpu_s``: the CPU time of all runs together (on a shared machine, what the
    wall time would be on free cores is about ``cpu_s / workers``).
    """
    for t in teachers:
        make_teacher(t, (teacher_params or {}).get(t))  # refuse a bad name or parameter before any work
    t0 = time.perf_counter()
    cap = cap or levels * CAP_PER_LEVEL
    cells = plan(teachers, families, points, overrides, oracle)
    runs = [Run(t, f, p, r, levels, cap, base_seed, (teacher_params or {}).get(t))
            for t, f, p in cells for r in range(repeats)]
    outcomes = execute(_timed, runs, [_COST.get(r.teacher, 1.0) for r in runs], workers, progress)
    results = []
    for t, f, p in cells:
        idx = [i for i, r in enumerate(runs) if (r.teacher, r.family, r.params) == (t, f, p)]
        results.append({"teacher": t, "family": f, "params": p, "trials": [outcomes[i][0] for i in idx],
                        "capped": [outcomes[i][1] for i in idx]})
    config = {"teachers": list(teachers), "families": list(families), "repeats": repeats, "points": points,
              "levels": levels, "cap": cap, "base_seed": base_seed, "teacher_params": teacher_params or {},
              "overrides": overrides or {}, "oracle": oracle, "workers": workers}
    cpu_s = sum(o[2] for o in outcomes)
    return {"wall_s": time.perf_counter() - t0, "cpu_s": cpu_s, "config": config, "results": results}


def execute(fn, runs: list, costs: list[float], workers: int = 2, progress: bool = True) -> list:
    """``[fn(run) for run in runs]``, over ``workers`` processes, the costliest (by ``costs``) started first."""
    t0 = time.perf_counter()
    order = sorted(range(len(runs)), key=lambda i: -costs[i])
    outcomes: dict[int, Any] = {}
    if workers > 1 and len(runs) > 1:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futures = {pool.submit(fn, runs[i]): i for i in order}
            for fut in as_completed(futures):
                outcomes[futures[fut]] = fut.result()
                _progress(progress, len(outcomes), len(runs), t0)
    else:
        for i in order:
            outcomes[i] = fn(runs[i])
            _progress(progress, len(outcomes), len(runs), t0)
    return [outcomes[i] for i in range(len(runs))]


def _timed(run: Run) -> tuple[int, bool, float]:
    c0 = time.process_time()
    trials, capped = run_one(run)
    return trials, capped, time.process_time() - c0


def _family(name: str) -> Family:
    return family(name)


def _progress(on: bool, done: int, total: int, t0: float) -> None:
    if on:
        print(f"\r{done}/{total} runs, {time.perf_counter() - t0:.0f} s", end="" if done < total else "\n",
              file=sys.stderr, flush=True)
