"""What Adaptive's tree decides in large blocks: the thesis learner of the zoo, in lockstep at decide_every B.

    .venv/bin/python benchmarks/zoo_adaptive_blocks.py --repeats 100 --blocks 3,8,16,32,64,100

Per block size B: trials to proficiency (mean ± SE), decisions per run, and
of the decisions taken at a level the student already knew (its true log
success there above -0.05, the zoo's criterion): the share that were
decrements, and the median |ds| (the EMA's change since the last decision)
that the tree read there. Every run is the zoo's ``thesis`` student at its
repeat's seed (``sim.zoo``), so the columns teach the same students.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from sim.cli_args import comma_list
from sim.zoo.clients import _Client
from sim.zoo.families import family
from sim.zoo.run import CAP_PER_LEVEL, LEVELS, engine_for


def run(block: int, repeat: int, levels: int = LEVELS) -> dict:
    fam = family("thesis")
    seed = fam.seed(repeat)
    student = fam.make(levels, seed)
    c = _Client(engine_for("adaptive", levels, student, seed, decide_every=block), student,
                levels * CAP_PER_LEVEL, tagged=False)
    known = []  # (action, |ds|) of decisions taken at a level the student knew
    while not c.over:
        before = len(c.decisions)
        c.post(c.runs(1))
        c.apply(c.answer)
        for d in c.decisions[before:]:
            if student.knows(d.previous_level):
                known.append((d.action, abs(d.estimate.get("delta") or 0.0)))
    return {"trials": c.result().trials, "decisions": len(c.decisions) - 1, "known": known}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=100)
    p.add_argument("--blocks", type=comma_list(int), default=[3, 8, 16, 32, 64, 100])
    args = p.parse_args(argv)
    print("| B | trials | decisions per run | at a known level: decrements | median abs(ds) there |")
    print("|---|---|---|---|---|")
    for b in args.blocks:
        runs = [run(b, r) for r in range(args.repeats)]
        x = np.array([r["trials"] for r in runs], float)
        known = [k for r in runs for k in r["known"]]
        dec = sum(a == "decrement" for a, _ in known) / max(len(known), 1)
        med = float(np.median([ds for _, ds in known])) if known else float("nan")
        print(f"| {b} | {x.mean():.0f} ± {x.std(ddof=1) / math.sqrt(len(x)):.0f} "
              f"| {np.mean([r['decisions'] for r in runs]):.1f} | {dec:.0%} of {len(known)} | {med:.2g} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
