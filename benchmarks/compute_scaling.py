"""Teacher work on every core (issue 11): POMCP decisions of many students through ``ComputePool``.

    .venv/bin/python -m benchmarks.compute_scaling [--students 20] [--decisions 4] [--simulations 5000]

In this process, no server: ``--students`` POMCP students (N = ``--levels``), each a chain of
``--decisions`` decisions of one 3-trial block, submitted to a ``ComputePool`` of 1 thread, then of one
thread per core (``os.cpu_count()``), the same work both times. Reported: decisions per second and the
speed-up over one thread. The pool's threads run at nice 0 here (nothing else competes), and the planner's
kernels release the GIL, so the speed-up is what the cores give; in the daemon the same threads run below
request handling, so they take what the requests leave (see "Mixed load" in docs/benchmarks.md).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from concurrent.futures import wait

from server.service.compute import ComputePool
from server.teaching.config import StudentConfig
from server.teaching.engine import Engine
from server.teaching.records import TrialObservation


def run(threads: int, engines: list[Engine], states: list[dict], decisions: int) -> float:
    pool = ComputePool(workers=threads, nice=0)
    block = [TrialObservation(1, "success"), TrialObservation(1, "failure"), TrialObservation(1, "success")]
    try:
        t0 = time.perf_counter()
        current = list(states)
        for _ in range(decisions):  # one decision of every student per round, all at once
            futures = [pool.submit(i, e.observe, s, block) for i, (e, s) in enumerate(zip(engines, current,
                                                                                          strict=True))]
            wait(futures)
            current = [f.result().state for f in futures]
        return len(engines) * decisions / (time.perf_counter() - t0)
    finally:
        pool.close()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--students", type=int, default=20)
    p.add_argument("--decisions", type=int, default=4, help="decisions per student")
    p.add_argument("--simulations", type=int, default=5000)
    p.add_argument("--levels", type=int, default=10)
    args = p.parse_args(argv)
    engines, states = [], []
    for i in range(args.students):
        config = StudentConfig.model_validate({"curriculum": {"kind": "discrete", "levels": args.levels},
                                               "teacher": {"name": "pomcp",
                                                           "params": {"simulations": args.simulations}},
                                               "seed": 1000 + i})
        engine = Engine(config)
        engines.append(engine)
        states.append(engine.start()[1])
    run(1, engines[:1], states[:1], 1)  # compile the kernels first
    cores = os.cpu_count() or 1
    one = run(1, engines, states, args.decisions)
    many = run(cores, engines, states, args.decisions)
    print("| threads | POMCP decisions/s | vs one thread |")
    print("|---:|---:|---:|")
    print(f"| 1 | {one:.1f} | 1.00× |")
    print(f"| {cores} | {many:.1f} | {many / one:.2f}× |")
    print(f"\n{args.students} students × {args.decisions} decisions, {args.simulations} simulations, "
          f"N = {args.levels}; {cores} CPUs; load average {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
