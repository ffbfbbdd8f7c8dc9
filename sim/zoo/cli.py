"""``teachd bench zoo``: teachers against the student zoo (issue 12 §1).

    teachd bench zoo --teachers incremental,adaptive,pomcp,oracle --families all --repeats 2 --out zoo.json
    teachd bench zoo --families lapses --teachers pomcp --repeats 3          # one pair, quickly
    teachd bench zoo --families bias --points default --set eps=-3 --teachers adaptive,pomcp

Prints a table (a row per family point, a column per teacher: mean ± sd of
trials to proficiency, and how many runs hit the cap) and, when Adaptive is
among the teachers, each teacher's geometric mean of its mean trials over
Adaptive's and the points where it needs more than Adaptive by over two
standard errors. ``--out`` writes ``{"wall_s", "config", "results":
[{"teacher", "family", "params", "trials", "capped"}]}``. Any registered
teacher name works (``--teacher-params`` sets its parameters).
"""

from __future__ import annotations

import json
import math

import numpy as np

from sim.bench import report
from sim.cli_args import comma_list

from . import client_bench
from .clients import parse_clients
from .families import FAMILIES
from .families import family as family_of
from .run import DEFAULT_TEACHERS, LEVELS, ORACLE_SCOPES, run_zoo

DEFAULT_REPEATS = 2
BASELINE = "adaptive"


def point_label(family: str, params: dict) -> str:
    """``default`` or the parameters that differ from the family's defaults (``lr=0.02``)."""
    diff = {k: v for k, v in params.items() if family_of(family).defaults.get(k) != v}
    return ", ".join(f"{k}={v}" for k, v in diff.items()) or "default"


def _cell(r: dict) -> str:
    x = np.asarray(r["trials"], dtype=float)
    sd = x.std(ddof=1) if len(x) > 1 else 0.0
    n_cap = int(np.sum(r["capped"]))
    return f"{x.mean():.0f}±{sd:.0f}" + (f" ({n_cap}/{len(x)} cap)" if n_cap else "")


def table(results: list[dict]) -> str:
    """Markdown: a row per (family, point), a column per teacher."""
    teachers = list(dict.fromkeys(r["teacher"] for r in results))
    rows: dict[tuple[str, str], dict[str, dict]] = {}
    for r in results:
        rows.setdefault((r["family"], json.dumps(r["params"], sort_keys=True)), {})[r["teacher"]] = r
    out = ["| family | point | " + " | ".join(teachers) + " |", "|---|---|" + "---|" * len(teachers)]
    for (family, params), cells in rows.items():
        texts = (_cell(cells[t]) if t in cells else "—" for t in teachers)
        out.append(f"| {family} | {point_label(family, json.loads(params))} | " + " | ".join(texts) + " |")
    return "\n".join(out)


def against_baseline(results: list[dict], baseline: str = BASELINE) -> str:
    """Per teacher: geometric mean over points of mean trials / the baseline's, and where it is worse."""
    base = {(r["family"], json.dumps(r["params"], sort_keys=True)): r for r in results if r["teacher"] == baseline}
    if not base:
        return ""
    lines = []
    for teacher in dict.fromkeys(r["teacher"] for r in results):
        if teacher == baseline:
            continue
        ratios, worse = [], []
        for r in (r for r in results if r["teacher"] == teacher):
            b = base.get((r["family"], json.dumps(r["params"], sort_keys=True)))
            if b is None:
                continue
            x, y = np.asarray(r["trials"], float), np.asarray(b["trials"], float)
            ratios.append(x.mean() / y.mean())
            se = math.sqrt((x.var(ddof=1) / len(x) if len(x) > 1 else 0) + (y.var(ddof=1) / len(y) if len(y) > 1
                                                                                else 0))
            if x.mean() - y.mean() > 2 * se:
                worse.append(f"{r['family']} {point_label(r['family'], r['params'])} "
                             f"({x.mean():.0f} vs {y.mean():.0f})")
        if ratios:
            gm = math.exp(np.mean(np.log(ratios)))
            lines.append(f"{teacher}: {gm:.2f}× {baseline} in geometric mean over {len(ratios)} points; "
                         f"worse by > 2 SE at {len(worse)}" + (": " + "; ".join(worse) if worse else ""))
    return "\n".join(lines)


def _assignment(s: str) -> tuple[str, object]:
    name, sep, value = s.partition("=")
    if not sep:
        raise ValueError(f"--set wants NAME=VALUE, got {s!r}")
    try:
        return name.strip(), json.loads(value)
    except json.JSONDecodeError:
        return name.strip(), value


def _run(args) -> int:
    if args.clients:
        return _run_clients(args)
    families = list(FAMILIES) if args.families in (None, ["all"]) else args.families
    overrides = dict(args.set or [])
    doc = run_zoo(args.teachers or list(DEFAULT_TEACHERS), families, args.repeats or DEFAULT_REPEATS,
                  points=args.points or "ends", levels=args.levels, cap=args.cap,
                  base_seed=args.base_seed, teacher_params=json.loads(args.teacher_params or "{}"),
                  overrides=overrides, oracle=args.oracle, workers=args.workers,
                  progress=not args.quiet)
    print(table(doc["results"]))
    summary = against_baseline(doc["results"])
    if summary:
        print("\n" + summary)
    print(f"\nwall_s = {doc['wall_s']:.1f}, cpu_s = {doc['cpu_s']:.1f} (all runs, {args.workers} workers)")
    if args.out:
        report.write_json(args.out, doc)
    return 0


def _run_clients(args) -> int:
    families = (list(client_bench.DEFAULT_FAMILIES) if args.families is None
                else list(FAMILIES) if args.families == ["all"] else args.families)
    doc = client_bench.run_clients(
        args.teachers or list(client_bench.DEFAULT_TEACHERS), parse_clients(args.clients), families,
        args.repeats or client_bench.DEFAULT_REPEATS, points=args.points or "default", levels=args.levels,
        cap=args.cap, base_seed=args.base_seed, teacher_params=json.loads(args.teacher_params or "{}"),
        overrides=dict(args.set or []), workers=args.workers, progress=not args.quiet)
    print(client_bench.table(doc["results"]))
    print("\n" + client_bench.targets(doc["results"]))
    print(f"\nwall_s = {doc['wall_s']:.1f}, cpu_s = {doc['cpu_s']:.1f} (all runs, {args.workers} workers; "
          f"{doc['config']['repeats']} repeats)")
    if args.out:
        report.write_json(args.out, doc)
    return 0


def register(sub) -> None:
    p = sub.add_parser("zoo", help="teachers against the student zoo: trials to proficiency per family")
    p.add_argument("--teachers", type=comma_list(str), default=None,
                   help=f"comma-separated teacher names (default {','.join(DEFAULT_TEACHERS)}; with --clients "
                        f"{','.join(client_bench.DEFAULT_TEACHERS)})")
    p.add_argument("--families", type=comma_list(str), default=None,
                   help=f"comma-separated, or all: {', '.join(FAMILIES)}; or thesis (the thesis learner, the "
                        "default with --clients)")
    p.add_argument("--clients", type=comma_list(str), default=None,
                   help="asynchronous clients, each point tagged and untagged beside its lockstep baseline: "
                        f"{', '.join(client_bench.DEFAULT_CLIENTS)} (their default points) or NAME:PARAM=V1/V2 "
                        "(e.g. latency:k=2/6, offline:chunk=1/10/100); docs/zoo.md")
    p.add_argument("--points", choices=("default", "ends"), default=None,
                   help="each family at its default only, or also at both ends of each range (default ends; "
                        "with --clients default)")
    p.add_argument("--set", type=_assignment, action="append", metavar="NAME=VALUE",
                   help="a family parameter for every point of the families that have it (repeatable)")
    p.add_argument("--repeats", type=int, default=None,
                   help=f"runs per cell (default {DEFAULT_REPEATS}; with --clients {client_bench.DEFAULT_REPEATS})")
    p.add_argument("--levels", type=int, default=LEVELS, help="curriculum length N")
    p.add_argument("--cap", type=int, default=None, help="trials per run at most (default 300 N)")
    p.add_argument("--teacher-params", help='JSON per teacher, e.g. \'{"pomcp": {"simulations": 2000}}\'')
    p.add_argument("--oracle", choices=ORACLE_SCOPES, default="defaults",
                   help="where the oracle runs: each exact family's default point (defaults), every point of "
                        "those families (exact), or every point of every family (all)")
    p.add_argument("--base-seed", type=int, default=0)
    p.add_argument("--workers", type=int, default=2, help="processes")
    p.add_argument("--out", help="write the results as JSON here")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(func=_run)
