"""``teachd bench ...``: the thesis reproductions and speed benchmarks.

Each benchmark module provides ``register(bench_subparsers)``; the list below
is the one place sim's own are wired in. Benchmarks that live outside ``sim``
(those that drive a daemon through ``clients``: ``clients.bench``) register
through the ``teachd.bench`` entry-point group, loaded after them, so sim never
imports clients; such a registrar may also add options to a command above.
"""

from __future__ import annotations

import importlib
import sys
from importlib.metadata import entry_points

_MODULES = [
    "sim.bench.figures",
    "sim.bench.trajectory",
    "sim.bench.latency",
    "sim.bench.tracking",
    "sim.zoo.cli",
    "sim.bench.cohort",
]


def register(sub) -> None:
    parser = sub.add_parser("bench", help="reproduce the thesis figures; measure speed")
    bench_sub = parser.add_subparsers(dest="bench", metavar="BENCHMARK", required=True)
    for name in _MODULES:
        importlib.import_module(name).register(bench_sub)
    for ep in sorted(entry_points(group="teachd.bench"), key=lambda e: e.name):
        try:
            registrar = ep.load()
        except ImportError as exc:  # an optional extra is missing: say so only if that benchmark is asked for
            if ep.name not in bench_sub.choices:
                p = bench_sub.add_parser(ep.name, help=f"(unavailable: {exc})")
                p.set_defaults(func=lambda args, exc=exc: _unavailable(args, exc))
            continue
        registrar(bench_sub)


def _unavailable(args, exc) -> int:
    print(f"teachd bench {args.bench}: unavailable here ({exc}); install the extra that provides it",
          file=sys.stderr)
    return 2
