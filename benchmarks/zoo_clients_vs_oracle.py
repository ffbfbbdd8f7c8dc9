"""Teachers behind a client against the oracle behind the same client: ``teachd bench zoo --clients`` results.

    .venv/bin/python benchmarks/zoo_clients_vs_oracle.py results/robust.json results/oracle.json

Reads the JSON of one or more ``teachd bench zoo --clients ... --out`` runs
(one of them with ``--teachers oracle``) and prints, per teacher and client
point that the oracle ran too, the mean trials over the repeats both ran and
the ratio to the oracle's (± SE by the delta method over the paired repeats:
a repeat is the same student whatever the teacher). The oracle behind a client
is what that client's schedule allows a teacher who knows the student's true
state; a teacher's ratio to it, beside its ratio to the oracle in lockstep,
says what the client costs the teacher rather than the schedule.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from sim.zoo.client_bench import _fmt, _label, _ratio


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("results", nargs="+", help="JSON files of teachd bench zoo --clients --out")
    p.add_argument("--oracle", default="oracle", help="the teacher to divide by")
    args = p.parse_args(argv)
    results = [r for path in args.results for r in json.loads(Path(path).read_text())["results"]]

    def key(r):
        return r["family"], json.dumps(r["params"], sort_keys=True), r["client"], json.dumps(r["client_params"],
                                                                                             sort_keys=True)
    oracle = {key(r): r for r in results if r["teacher"] == args.oracle}
    print(f"| teacher | client | point | tagged | trials | {args.oracle} | ÷ {args.oracle} |")
    print("|---|---|---|---|---|---|---|")
    seen = set()
    for r in results:
        o = oracle.get(key(r))
        if r["teacher"] == args.oracle or o is None or (r["teacher"], key(r)) in seen:
            continue
        seen.add((r["teacher"], key(r)))
        n = min(len(r["trials"]), len(o["trials"]))
        x, y = r["trials"][:n], o["trials"][:n]
        print(f"| {r['teacher']} | {r['client']} | {_label(r['client_params'])} | "
              f"{'yes' if r['client_params'].get('tagged') else 'no'} | {np.mean(x):.0f} | {np.mean(y):.0f} "
              f"| {_fmt(_ratio([x], y))} ({n} repeats) |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
