"""``teachd fit-adaptive``: optimise an Adaptive teacher's tree for a family of students (thesis 3.5, B.4).

Coordinate ascent, as thesis B.4 describes: differential evolution over the
two splits with the leaves fixed, then an exhaustive search over every
assignment of actions to the four leaves with the splits fixed, alternating
until a round improves neither. Departures from the reference scripts (spec
3.3), which cannot reproduce their own trees: the best leaves of one round are
fed to the next, and the continuous search enumerates the nine actions of the
continuous tree (move x increment change) rather than re-running the discrete one.

Objective: mean interactions to proficiency over the family (every N and eps,
``repeats`` seeded runs each, a cap on interactions); a capped run counts the
cap and is penalised by another cap, so a tree that fails a student is never
preferred to one that trains it (the reference scores it ``inf``, which leaves
differential evolution blind while every candidate fails somewhere).
The tree found and the starting tree are both re-scored on held-out seeds.

Evaluations run on a local process pool, or on a Ray cluster given its address
(``pip install 'teachd[ray]'``).
"""

from __future__ import annotations

import itertools
import json
import logging
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from functools import partial

import numpy as np
from scipy.optimize import differential_evolution

from server.teaching.teachers import make_teacher
from server.teaching.teachers.continuous import REFERENCE_TREE
from sim.bench.sequence import run_teacher
from sim.cli_args import comma_list

log = logging.getLogger(__name__)

DISCRETE_ACTIONS = ["decrement", "stay", "increment"]
CONTINUOUS_ACTIONS = [{"move": m, "step": s} for s in ("keep", "shrink", "grow") for m in DISCRETE_ACTIONS]
SPLIT_BOUNDS = [(0.0, 1.0), (-1.0, 1.0)]
HELD_OUT_SEED = 7_000_000


@dataclass
class Family:
    teacher: str = "adaptive"
    levels: list[int] = field(default_factory=lambda: [10])
    eps: list[float] = field(default_factory=lambda: [-2.0, -1.0, 0.0])
    repeats: int = 10
    cap: int = 500
    base_seed: int = 0


def initial_params(teacher: str) -> dict:
    """The tree the search starts from: the thesis's discrete tree, or the reference's continuous one."""
    if teacher == "adaptive":
        return {"splits": [0.8, 0.0], "leaves": ["decrement", "stay", "decrement", "increment"]}
    if teacher == "adaptive-cont":
        return {k: list(v) if isinstance(v, tuple) else v for k, v in REFERENCE_TREE.items()}
    raise ValueError(f"fit-adaptive fits 'adaptive' or 'adaptive-cont', not {teacher!r}")


def score(params: dict, family: Family, base_seed: int | None = None, repeats: int | None = None) -> float:
    cells = run_teacher(family.teacher, family.levels, family.eps, repeats or family.repeats, cap=family.cap,
                        base_seed=family.base_seed if base_seed is None else base_seed, teacher_params=params)
    x = np.concatenate([c.interactions for c in cells]).astype(float)
    capped = sum(sum(c.capped) for c in cells)
    return float(x.mean() + family.cap * capped / len(x))


def _score_splits(splits, params, family):
    return score({**params, "splits": [float(s) for s in splits]}, family)


def _score_leaves(leaves, params, family):
    return score({**params, "leaves": list(leaves)}, family)


def _mapper(workers: int, ray_address: str | None):
    if ray_address:
        from ray.util.multiprocessing import Pool  # optional extra: teachd[ray]

        # "local" starts a single-machine Ray for this run; anything else is a cluster address.
        pool = Pool(ray_address=None if ray_address == "local" else ray_address)
        return pool, pool.map
    if workers <= 1:
        return None, map
    pool = ProcessPoolExecutor(max_workers=workers)
    return pool, pool.map


def fit(family: Family, rounds: int = 4, de_maxiter: int = 10, de_popsize: int = 10, workers: int = 2,
        ray_address: str | None = None, seed: int = 0, progress=None) -> dict:
    """Run the coordinate ascent; returns the result document (see ``teachd fit-adaptive --help``)."""
    t0 = time.perf_counter()
    make_teacher(family.teacher)  # a bad name fails here, not in a worker
    start = initial_params(family.teacher)
    params = dict(start)
    best = score(params, family)
    history = [{"step": "start", "objective": best, "params": params}]
    actions = DISCRETE_ACTIONS if family.teacher == "adaptive" else CONTINUOUS_ACTIONS
    pool, mapper = _mapper(workers, ray_address)
    try:
        for r in range(rounds):
            improved = False
            de = differential_evolution(partial(_score_splits, params=params, family=family), SPLIT_BOUNDS,
                                        x0=np.clip(params["splits"], [b[0] for b in SPLIT_BOUNDS],
                                                   [b[1] for b in SPLIT_BOUNDS]),
                                        maxiter=de_maxiter, popsize=de_popsize, seed=seed + r, polish=False,
                                        workers=mapper, updating="deferred", tol=1e-3)
            if de.fun < best - 1e-9:
                params, best, improved = {**params, "splits": [float(s) for s in de.x]}, float(de.fun), True
            history.append({"step": f"round {r + 1}: splits", "objective": best, "params": params})
            if progress:
                progress(history[-1])
            candidates = list(itertools.product(actions, repeat=4))
            scores = list(mapper(partial(_score_leaves, params=params, family=family), candidates))
            i = int(np.argmin(scores))
            if scores[i] < best - 1e-9:
                params, best, improved = {**params, "leaves": list(candidates[i])}, float(scores[i]), True
            history.append({"step": f"round {r + 1}: leaves", "objective": best, "params": params})
            if progress:
                progress(history[-1])
            if not improved:
                break
    finally:
        if pool is not None and hasattr(pool, "shutdown"):
            pool.shutdown()
        elif pool is not None:
            pool.terminate()
    held_out = {"found": score(params, family, base_seed=HELD_OUT_SEED, repeats=max(20, family.repeats)),
                "start": score(start, family, base_seed=HELD_OUT_SEED, repeats=max(20, family.repeats))}
    return {"teacher": {"name": family.teacher, "params": params}, "objective": best,
            "start": {"params": start, "objective": history[0]["objective"]}, "held_out": held_out,
            "family": asdict(family), "history": history, "wall_s": time.perf_counter() - t0}


def _run(args) -> int:
    family = Family(teacher=args.teacher, levels=args.levels, eps=args.eps, repeats=args.repeats,
                    cap=args.cap)
    doc = fit(family, rounds=args.rounds, de_maxiter=args.de_maxiter, de_popsize=args.de_popsize,
              workers=args.workers, ray_address=args.ray, seed=args.seed,
              progress=lambda h: print(f"{h['step']}: objective {h['objective']:.2f}", flush=True))
    print(json.dumps(doc["teacher"], indent=1))
    print(f"objective {doc['objective']:.2f} (start {doc['start']['objective']:.2f}); held-out: found "
          f"{doc['held_out']['found']:.2f}, start {doc['held_out']['start']:.2f}; wall {doc['wall_s']:.0f} s")
    if args.out:
        with open(args.out, "w") as f:
            json.dump(doc, f, indent=1)
    return 0


def register(sub) -> None:
    p = sub.add_parser("fit-adaptive", help="optimise an Adaptive tree for a family of students (thesis B.4)")
    p.add_argument("--teacher", default="adaptive", choices=["adaptive", "adaptive-cont"])
    p.add_argument("--levels", type=comma_list(int), default=[10])
    p.add_argument("--eps", type=comma_list(float), default=[-2.0, -1.0, 0.0])
    p.add_argument("--repeats", type=int, default=10)
    p.add_argument("--cap", type=int, default=500, help="interactions per run before it counts as failed")
    p.add_argument("--rounds", type=int, default=4, help="at most this many split/leaf rounds")
    p.add_argument("--de-maxiter", type=int, default=10)
    p.add_argument("--de-popsize", type=int, default=10)
    p.add_argument("--workers", type=int, default=2, help="local processes (ignored with --ray)")
    p.add_argument("--ray", metavar="ADDRESS",
                   help="run evaluations on this Ray cluster ('auto': the one this machine belongs to; "
                        "'local': start one for this run)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", help="write the result JSON (its 'teacher' is what PUT /v1/students accepts)")
    p.set_defaults(func=_run)
