"""``teachd bench latency``: the time of every decision along one training run (issue 3).

One simulated student (bias ``eps``, ``N`` levels, seed ``seed``) is trained by
the teacher until it is trained (reference 2.3 criterion) or ``decisions``
decisions have been timed. Each decision is timed on the path the daemon serves:
the single-student ``Teacher.step`` on the JSON state (decode, decide, encode).
A teacher that needs the true student state (the oracle) is timed on
``step_batch`` over a batch of one instead, after ``observe_students``. The
teacher's compiled kernels are warmed up on a throwaway state first, so compile
time is not counted. The process is single-threaded: the numbers are one core.
``p50_ms`` etc. are wall-clock; ``cpu_*_ms`` are the thread's CPU time per
decision, which on a shared machine shows the work apart from waiting for a core.
"""

from __future__ import annotations

import json
import os
import platform
import time

import numpy as np

from server.teaching.teachers import make_teacher
from sim import oracle as _oracle  # noqa: F401  (registers "oracle")
from sim.sequence import SequenceStudents


def measure(teacher: str = "pomcp", levels: int = 10, eps: float = -2.0, simulations: int | None = None,
            decisions: int = 200, seed: int = 0, params: dict | None = None) -> dict:
    """Train one student and time each decision; returns the summary (and ``times_ms``, every decision).
    ``simulations``: a planning teacher's budget (None: the teacher's default), unless ``params`` sets it."""
    params = dict(params or {})
    t = make_teacher(teacher, None)
    if simulations is not None and "simulations" in type(t.config).model_fields:
        params.setdefault("simulations", simulations)
    t = make_teacher(teacher, params)
    needs_truth = getattr(t, "needs_student_state", False)

    # Warm-up: compile (or load from cache) every kernel on a throwaway student.
    warm = t.init(levels, seed + 1)
    for _ in range(2):
        _, warm = t.step(warm, [1] * 3)

    student = SequenceStudents(np.array([eps], dtype=np.float64), levels, np.array([seed]))
    state = t.init_batch(np.array([levels]), np.array([seed])) if needs_truth else t.init(levels, seed)
    times_ms: list[float] = []
    cpu_ms: list[float] = []  # CPU time of this thread: the work on one core, whatever else the machine runs
    trained = False
    load_before = os.getloadavg()
    while len(times_ms) < decisions:
        level = int(state["level"][0]) if needs_truth else t.level(state)
        outcomes = student.train(np.array([level]))
        if level == levels and bool(student.trained(np.array([levels]))[0]):
            trained = True
            break
        c0, t0 = time.thread_time(), time.perf_counter()
        if needs_truth:
            state = t.observe_students(state, student.q, student.eps, student.lr)
            _, state = t.step_batch(state, outcomes)
        else:
            _, state = t.step(state, outcomes[0].tolist())
        times_ms.append((time.perf_counter() - t0) * 1000.0)
        cpu_ms.append((time.thread_time() - c0) * 1000.0)
    a = np.array(times_ms) if times_ms else np.zeros(1)
    c = np.array(cpu_ms) if cpu_ms else np.zeros(1)
    return {"teacher": teacher, "N": levels, "simulations": getattr(t.config, "simulations", None),
            "decisions": len(times_ms),
            "p50_ms": round(float(np.percentile(a, 50)), 3), "p99_ms": round(float(np.percentile(a, 99)), 3),
            "max_ms": round(float(a.max()), 3), "mean_ms": round(float(a.mean()), 3),
            "cpu_p50_ms": round(float(np.percentile(c, 50)), 3),
            "cpu_p99_ms": round(float(np.percentile(c, 99)), 3),
            "cpu_max_ms": round(float(c.max()), 3), "eps": eps, "seed": seed,
            "trained_within": trained, "path": "step_batch" if needs_truth else "json step",
            "machine": f"{_cpu_model()}, {os.cpu_count()} cores",
            "load_avg_before": [round(x, 2) for x in load_before],
            "load_avg_after": [round(x, 2) for x in os.getloadavg()],
            "times_ms": [round(x, 3) for x in times_ms]}


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _run(args) -> int:
    params = json.loads(args.params) if args.params else None
    doc = measure(args.teacher, args.levels, args.eps, args.simulations, args.decisions, args.seed, params)
    print(json.dumps({k: v for k, v in doc.items() if k != "times_ms"}, indent=2))
    if args.out:  # the file also keeps every decision's time
        with open(args.out, "w") as f:
            f.write(json.dumps(doc, indent=2) + "\n")
    return 0


def register(sub) -> None:
    p = sub.add_parser("latency", help="time every decision of a teacher along one training run")
    p.add_argument("--teacher", default="pomcp")
    p.add_argument("--levels", type=int, default=10, help="task length N")
    p.add_argument("--eps", type=float, default=-2.0, help="student bias")
    p.add_argument("--simulations", type=int, default=None,
                   help="simulations per decision (planning teachers; default: the teacher's own)")
    p.add_argument("--decisions", type=int, default=200, help="decisions to time at most")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--params", help="further teacher parameters as JSON")
    p.add_argument("--out", help="write the summary as JSON here")
    p.set_defaults(func=_run)
