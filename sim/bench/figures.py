"""``teachd bench sequence`` (thesis Figure 3.7), ``estimators`` (Figure A.5), ``continuous`` (Figure 5.3).

``sequence --via-http URL`` (the same grid through a daemon) is added to
``sequence`` by ``clients.bench``: it drives the daemon's HTTP client.
"""

from __future__ import annotations

import sys
import time
from concurrent.futures import ProcessPoolExecutor

from tqdm import tqdm

from ..cli_args import comma_list
from . import reference, report
from .sequence import run_teacher, shared_runs

FIG_3_7_TEACHERS = ["adaptive", "incremental", "incremental-beta", "matiisen-online", "matiisen-naive",
                    "matiisen-window", "matiisen-sampling", "random", "final"]
FIG_A_5_TEACHERS = ["incremental", "incremental-beta", "incremental-particle", "random", "final"]
FIG_5_3_TEACHERS = ["adaptive-cont", "incremental-cont", "adaptive-cont-thesis"]
FIG_3_7_TITLE = "Sequence task (thesis Figure 3.7)"
FIG_A_5_TITLE = "Estimators (thesis Figure A.5)"
FIG_5_3_TITLE = "Continuous sequence task (thesis Figure 5.3)"


def _one(args):
    name, levels, eps, repeats, cap_factor, cap, sigma, base_seed = args
    t0 = time.perf_counter()
    cells = run_teacher(name, levels, eps, repeats, cap_factor=cap_factor, cap=cap, sigma=sigma, base_seed=base_seed)
    return name, base_seed, [c.as_dict() for c in cells], time.perf_counter() - t0


def run_grid(teachers, levels, eps, repeats, cap_factor=100, cap=None, sigma=None, workers=2, progress=True,
             base_seeds=(0,)):
    """Every teacher over the grid once per seed set (``base_seeds``), the runs spread over a process pool.
    Returns the JSON document: a cell per (teacher, N, eps) holding its runs of every seed set, in the order of
    ``base_seeds`` (each run's set in the cell's ``base_seeds``)."""
    t0 = time.perf_counter()
    jobs = [(t, levels, eps, repeats, cap_factor, cap, sigma, b) for t in teachers for b in base_seeds]
    done, per_teacher_s = {}, dict.fromkeys(teachers, 0.0)
    bar = tqdm(total=len(jobs), desc="teachers", unit="grid", file=sys.stderr, disable=not progress)
    if workers > 1 and len(jobs) > 1:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            # Slow teachers first so the pool stays busy to the end.
            for name, base, cells, secs in pool.map(_one, sorted(jobs, key=_cost, reverse=True)):
                done[name, base], per_teacher_s[name] = cells, per_teacher_s[name] + secs
                bar.update()
    else:
        for job in jobs:
            name, base, cells, secs = _one(job)
            done[name, base], per_teacher_s[name] = cells, per_teacher_s[name] + secs
            bar.update()
    bar.close()
    results = []
    for t in teachers:
        for parts in zip(*(done[t, b] for b in base_seeds), strict=True):  # one cell, each seed set's part
            cell = dict(parts[0])
            for key in ("interactions", "capped", "base_seeds"):
                cell[key] = [x for part in parts for x in part[key]]
            results.append(cell)
    return {"wall_s": time.perf_counter() - t0, "teacher_s": per_teacher_s, "results": results}


def _cost(job) -> int:
    return {"incremental-particle": 3, "pomcp": 4, "oracle": 4, "adaptive-cont-thesis": 2}.get(job[0], 1)


def run_figure(args, default_teachers, title, grid=None) -> int:
    """One figure's command: the grid, its table, and the files asked for.

    ``grid(args, teachers)`` computes the JSON document (``run_grid``'s) another
    way, or returns None to refuse (exit 2); by default the grid runs here.
    ``clients.bench`` passes one for ``teachd bench sequence --via-http``.
    """
    teachers = args.teachers or default_teachers
    shared = shared_runs(args.base_seed, args.repeats)
    if shared is not None:
        print(f"--base-seed: the seed sets {shared[0]} and {shared[1]} share runs (a cell's runs are --repeats "
              f"consecutive seeds from its base); give bases at least {args.repeats} apart, such as 0,100,200",
              file=sys.stderr)
        return 2
    if grid is not None:
        doc = grid(args, teachers)
        if doc is None:
            return 2
    else:
        doc = run_grid(teachers, args.levels, args.eps, args.repeats, cap_factor=args.cap_factor,
                       cap=args.cap, sigma=args.sigma, workers=args.workers, progress=not args.quiet,
                       base_seeds=args.base_seed)
    doc["config"] = {"teachers": teachers, "levels": args.levels, "eps": args.eps, "repeats": args.repeats,
                     "cap": args.cap or f"{args.cap_factor}*N", "sigma": args.sigma, "base_seeds": args.base_seed}
    print(report.table(doc["results"]))
    print(f"wall_s = {doc['wall_s']:.2f}")
    against = report.against_oracle(doc["results"])
    if against:
        print("\n" + against)
    if args.compare_reference:
        text, ok = reference.compare(doc["results"])
        print("\nAgreement with the reference re-run (spec 7.3):\n" + text)
        print(f"all compared cells agree: {ok}")
    if args.out:
        report.write_json(args.out, doc)
    if args.plot:
        report.bar_chart(doc["results"], args.plot, title)
    return 0


def _add_common(p, levels, eps, cap):
    p.add_argument("--teachers", type=comma_list(str), default=None, help="comma-separated teacher names")
    p.add_argument("--levels", type=comma_list(int), default=levels, help="task lengths N")
    p.add_argument("--eps", type=comma_list(float), default=eps, help="student biases")
    p.add_argument("--repeats", type=int, default=10)
    p.add_argument("--cap-factor", type=int, default=100, help="cap = factor * N interactions")
    p.add_argument("--cap", type=int, default=cap, help="a fixed cap instead of factor * N")
    p.add_argument("--sigma", type=float, default=None,
                   help="heterogeneous eps: one per step from N(eps, sigma)")
    p.add_argument("--workers", type=int, default=2, help="processes")
    p.add_argument("--base-seed", type=comma_list(int), default=[0],
                   help="seed sets: run r of cell (N, i-th eps) has seed base + 100000 N + 1000 i + r; several "
                   "bases (0,100,200) run the grid once on each, and beside the oracle say each set's ratio to it "
                   "and the pooled one")
    p.add_argument("--out", help="write the results as JSON here")
    p.add_argument("--plot", help="write a bar chart (PNG) here")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--compare-reference", action="store_true",
                   help="also print agreement with the reference re-run (spec 7.3)")


def register(sub) -> None:
    p = sub.add_parser("sequence", help="Figure 3.7: interactions to proficiency on the sequence task")
    _add_common(p, [3, 5, 10], [-2, -1, 0, 1, 2], None)
    p.set_defaults(func=lambda a: run_figure(a, FIG_3_7_TEACHERS, FIG_3_7_TITLE))
    p = sub.add_parser("estimators", help="Figure A.5: Incremental with EMA / Beta / particle filter")
    _add_common(p, [10], [-1, 0, 1], 1000)
    p.set_defaults(func=lambda a: run_figure(a, FIG_A_5_TEACHERS, FIG_A_5_TITLE))
    p = sub.add_parser("continuous", help="Figure 5.3: continuous curriculum (dx = 0.01, K = 100)")
    _add_common(p, [3, 5, 10], [-2, -1, 0, 1, 2], None)
    p.set_defaults(func=lambda a: run_figure(a, FIG_5_3_TEACHERS, FIG_5_3_TITLE))
