"""``teachd bench ...``: the thesis reproductions and speed benchmarks.

Each benchmark module provides ``register(bench_subparsers)``; the list below
is the one place they are wired in.
"""

from __future__ import annotations

import importlib

_MODULES = [
    "sim.bench.figures",
    "sim.bench.trajectory",
    "sim.bench.latency",
    "sim.bench.tracking",
]


def register(sub) -> None:
    parser = sub.add_parser("bench", help="reproduce the thesis figures; measure speed")
    bench_sub = parser.add_subparsers(dest="bench", metavar="BENCHMARK", required=True)
    for name in _MODULES:
        importlib.import_module(name).register(bench_sub)
