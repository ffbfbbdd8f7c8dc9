"""Teaching quality when the student switches a block late, with and without ``count_late``.

The Figure 3.7 students (``clients.sequence_student``) taught through a local
daemon three ways, same seeds: switching at once (lag 0); one block late
(``--lag-blocks 1``: every block trains at the assignment answered one post
earlier, so after each move a whole block runs at the level the teacher left),
its outcomes ``off_level``; and one block late with ``count_late`` (those
outcomes ``late``, evidence about the level they ran at). Prints the geometric
mean of interactions to proficiency per condition and the paired ratio
late/off over the same runs, with its standard error.

    .venv/bin/python -m benchmarks.late_sequence --teachers adaptive,incremental --repeats 12
"""

from __future__ import annotations

import argparse
import logging
import sys
import time

import numpy as np

CONDITIONS = ((0, False), (1, False), (1, True))


def main(argv: list[str] | None = None) -> int:
    from clients.sequence_student.driver import run_grid_via_http
    from clients.testing import local_server
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--teachers", default="adaptive,incremental")
    p.add_argument("--levels", type=lambda s: [int(x) for x in s.split(",")], default=[5, 10])
    p.add_argument("--eps", type=lambda s: [float(x) for x in s.split(",")], default=[-3.0, -2.0, -1.0, 0.0, 1.0],
                   help="comma-separated (write --eps=-2,-1 with the = sign)")
    p.add_argument("--repeats", type=int, default=12)
    p.add_argument("--concurrency", type=int, default=4)
    args = p.parse_args(argv)
    logging.getLogger("clients.http").setLevel(logging.ERROR)  # one warning per off_level trial otherwise
    teachers = args.teachers.split(",")
    runs: dict[tuple[int, bool], dict[tuple, float]] = {}
    with local_server() as (url, key):
        for lag, late in CONDITIONS:
            t0 = time.perf_counter()
            doc = run_grid_via_http(url, key, teachers, args.levels, args.eps, args.repeats, progress=False,
                                    lag_blocks=lag, count_late=late, concurrency=args.concurrency)
            runs[(lag, late)] = {(c["teacher"], c["N"], c["eps"], i): float(x) for c in doc["results"]
                                 for i, x in enumerate(c["interactions"])}
            print(f"lag {lag}, count_late {late}: {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    print(f"N in {args.levels}, eps in {args.eps}, {args.repeats} repeats; interactions to proficiency "
          "(geometric mean over runs)")
    print("| teacher | lag 0 | lag 1, off_level | lag 1, count_late | count_late / off_level (paired, ± 1 SE) |")
    print("|---|---:|---:|---:|---:|")
    for t in teachers:
        logs = {c: np.log([v for k, v in runs[c].items() if k[0] == t]) for c in CONDITIONS}
        d = logs[(1, True)] - logs[(1, False)]
        ratio = float(np.exp(d.mean()))
        se = ratio * float(d.std(ddof=1)) / np.sqrt(len(d))
        cols = " | ".join(f"{np.exp(logs[c].mean()):.1f}" for c in CONDITIONS)
        print(f"| {t} | {cols} | {ratio:.3f} ± {se:.3f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
