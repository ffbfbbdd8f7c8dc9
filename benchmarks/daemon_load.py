"""Load benchmark of ``teachd serve`` (issue 4, Must show 3; issue 11, Must show 2 and 3). Loopback only; bounded.

    .venv/bin/python -m benchmarks.daemon_load                       # SQLite and the bare endpoint
    .venv/bin/python -m benchmarks.daemon_load --postgres postgresql+psycopg://postgres@127.0.0.1:5432/test

Targets, pinned to CPU 0:

* ``bare``: a FastAPI POST that parses the same body (``benchmarks.bare_app``) and answers a constant
  (one uvicorn worker);
* ``sqlite``: teachd on a fresh SQLite file (the default settings, one worker);
* ``postgres``: teachd on a fresh schema of the given PostgreSQL database (when ``--postgres`` is given),
  with ``--postgres-workers`` worker processes (default 2; the PostgreSQL server itself is not pinned).

``--server-cpus all`` leaves every target free to run on every CPU instead (the generator stays on CPU 1):
a server's other threads (teachd's SQLite writer) and processes (workers) then need not share one core.

The load generator (``benchmarks.loadgen``: closed loop, one keep-alive connection and one student per
client, one trial per request, Adaptive teacher) runs in this process, pinned to CPU 1. For each number
of clients, the targets take turns, ``--rounds`` times (so a neighbour's load on a shared machine falls
on all of them alike); the table gives the median over rounds. Each round uses new students.
Also reported: the server's CPU time per request (from /proc), a measure that a busy machine disturbs
less than throughput, and the generator's own CPU share (well under 1: it is not the bottleneck).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import uuid
from pathlib import Path

import httpx

from clients.testing import free_port

from . import loadgen
from .servers import CLIENT_CPU, EVERY_CPU, SERVER_CPU, Target, bench_env, machine, postgres_schema, start_teachd
from .servers import pin as _pin
from .servers import wait_ready as _wait_ready


def start_bare(workdir: Path, cpu: int = SERVER_CPU) -> Target:
    port = free_port()
    log = open(workdir / "bare.log", "wb")  # noqa: SIM115 - the child holds it for its lifetime
    proc = subprocess.Popen([sys.executable, "-m", "uvicorn", "benchmarks.bare_app:app", "--host", "127.0.0.1",
                             "--port", str(port), "--no-access-log", "--log-level", "warning"],
                            stdout=log, stderr=subprocess.STDOUT, cwd=Path(__file__).resolve().parents[1])
    _pin(proc.pid, cpu)
    url = f"http://127.0.0.1:{port}"
    _wait_ready(url, proc, "/docs")
    return Target("bare", url, None, proc)


def make_students(target: Target, prefix: str, n: int) -> list[str]:
    ids = [f"{prefix}-{i}" for i in range(n)]
    if target.key is None:
        return ids
    with httpx.Client(base_url=target.url, headers={"Authorization": f"Bearer {target.key}"}, timeout=30) as c:
        for sid in ids:
            r = c.put(f"/v1/students/{sid}", json={"curriculum": {"kind": "discrete", "levels": 10},
                                                   "teacher": {"name": "adaptive"}})
            r.raise_for_status()
    return ids


def measure(targets: list[Target], clients: int, seconds: float, rounds: int) -> dict[str, dict]:
    per_target: dict[str, list[dict]] = {t.name: [] for t in targets}
    for r in range(rounds):
        order = targets if r % 2 == 0 else list(reversed(targets))
        for target in order:
            students = make_students(target, f"r{clients}-{r}-{uuid.uuid4().hex[:4]}", clients)
            result = loadgen.run_sync(target.url, target.key, students, seconds, content_type=target.content_type,
                                      probe=target.tree_cpu_s)
            cpu = result.probe_delta
            row = result.summary()
            row["server_cpu_us_per_request"] = round(cpu / max(result.requests, 1) * 1e6)
            per_target[target.name].append(row)
            print(f"  {clients:>3} clients, round {r + 1}, {target.name:<8} {row}", file=sys.stderr)
    out = {}
    for name, rows in per_target.items():
        out[name] = {k: statistics.median(row[k] for row in rows)
                     for k in ("throughput_rps", "p50_ms", "p99_ms", "server_cpu_us_per_request",
                               "generator_cpu_share")}
        out[name]["errors"] = sum(row["errors"] for row in rows)
        out[name]["rounds"] = rows
    return out


def table(results: dict[int, dict[str, dict]]) -> str:
    lines = ["| clients | target | requests/s | vs bare | p50 ms | p99 ms | server CPU µs/request | errors |",
             "|---:|---|---:|---:|---:|---:|---:|---:|"]
    for clients, by_target in results.items():
        bare = by_target.get("bare", {}).get("throughput_rps")
        for name, row in by_target.items():
            ratio = f"{row['throughput_rps'] / bare:.0%}" if bare else "-"
            lines.append(f"| {clients} | {name} | {row['throughput_rps']:.0f} | {ratio} | {row['p50_ms']:.1f} | "
                         f"{row['p99_ms']:.1f} | {row['server_cpu_us_per_request']:.0f} | {row['errors']} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--clients", type=int, nargs="+", default=[64, 8])
    p.add_argument("--seconds", type=float, default=5.0, help="measured seconds per round (after 1 s warm-up)")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--postgres", default=os.environ.get("TEACHD_BENCH_POSTGRES_URL"),
                   help="a PostgreSQL database to benchmark on (a fresh schema is made and dropped)")
    p.add_argument("--postgres-workers", type=int, default=2,
                   help="worker processes of the PostgreSQL target (teachd serve --workers)")
    p.add_argument("--server-cpus", choices=["one", "all"], default="one",
                   help="where every target's server runs: pinned to CPU 0 (default), or free on every CPU, beside "
                   "the generator (pinned to CPU 1 either way)")
    p.add_argument("--out", default="results/daemon_load.json")
    args = p.parse_args(argv)
    if hasattr(os, "sched_setaffinity") and (os.cpu_count() or 1) > CLIENT_CPU:
        os.sched_setaffinity(0, {CLIENT_CPU})
    env = bench_env()
    workdir = Path(tempfile.mkdtemp(prefix="teachd-bench-"))
    targets: list[Target] = []
    before = machine()
    try:
        cpu = SERVER_CPU if args.server_cpus == "one" else EVERY_CPU
        targets.append(start_bare(workdir, cpu))
        targets.append(start_teachd("sqlite", f"sqlite:///{workdir / 'bench.db'}", workdir, env, cpu=cpu))
        if args.postgres:
            url, drop = postgres_schema(args.postgres)
            targets.append(start_teachd("postgres", url, workdir, env, cleanup=[drop],
                                        cpu=cpu,
                                        extra_args=["--workers", str(args.postgres_workers)]))
        results = {c: measure(targets, c, args.seconds, args.rounds) for c in args.clients}
    finally:
        for t in targets:
            t.stop()
        shutil.rmtree(workdir, ignore_errors=True)
    doc = {"machine_before": before, "machine_after": machine(), "seconds": args.seconds, "rounds": args.rounds,
           "generator": "benchmarks.loadgen (asyncio streams + uvloop, closed loop, pinned to CPU 1)",
           "postgres_workers": args.postgres_workers, "server_cpus": args.server_cpus,
           "results": {str(k): v for k, v in results.items()}}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(doc, indent=2))
    print(table(results))
    where = "each pinned to CPU 0" if args.server_cpus == "one" else "free on every CPU"
    print(f"\nservers: {where}; postgres: {args.postgres_workers} workers")
    print(f"\nmachine: {before['cpus']} CPUs ({before['cpu_model']}); load average before "
          f"{before['loadavg'][0]:.2f}, after {doc['machine_after']['loadavg'][0]:.2f}; raw: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
