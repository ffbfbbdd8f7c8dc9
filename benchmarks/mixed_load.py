"""Mixed load (issue 11): 8 Adaptive clients beside 20 POMCP students posting nonstop. Loopback only; bounded.

    .venv/bin/python -m benchmarks.mixed_load --backend sqlite
    .venv/bin/python -m benchmarks.mixed_load --backend postgres --workers 2 \\
        --postgres postgresql+psycopg://postgres@127.0.0.1:5432/test

What it measures, per backend (a fresh SQLite file, or a fresh schema of the given PostgreSQL database that
is dropped at the end; ``teachd serve --workers N``):

1. **alone**: ``--adaptive`` (8) closed-loop clients, one student each (teacher adaptive, a discrete
   curriculum of ``--levels`` = 10, decide_every 3), one trial per request at the level the last answer
   assigned, outcomes random from a fixed seed; ``--seconds`` measured after ``--warmup`` seconds.
   Reported: their posts/s and p50/p99 latency.
2. **mixed**: the same 8 clients and students, plus ``--pomcp`` (20) students with teacher pomcp
   (``--simulations`` = 5000, N = ``--levels``, decide_every 3), each driven by its own closed-loop client
   posting one trial per request nonstop. Reported: the Adaptive clients' posts/s and p50/p99 again, and the
   POMCP decisions per second: the growth of the POMCP students' decision numbers
   (``GET /v1/students/{id}`` -> ``assignment.seq``) between the start and the end of the measured
   seconds (also the count of ``decisions`` in the answers, which agrees while decisions are made inside the
   request).

Also measured first, in this process with no server: one core's POMCP decision rate on the same config
(``server.teaching`` Engine, ``--single-decisions`` = 30 decisions of 3 trials on one thread).

Latency is from writing a trial post to knowing the next level: when an answer says
``"decision_pending": true``, the client first does ``GET .../assignment?wait=5`` until the assignment is
no longer pending (or polls the assignment until its ``seq`` moves, where the server refuses the ``wait``
parameter), and that time counts. (A pending answer's ``counted`` is 0: the trials are not judged yet.)

Targets: mixed/alone p99 <= 2x, mixed/alone throughput >= 80%, POMCP decisions/s >= 1.7x one core.
Nothing is pinned: the server(s) and this generator share the machine's cores, as on a small host.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import random
import shutil
import sys
import tempfile
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

from . import wire
from .servers import Target, finish, machine, start_backend

TARGETS = {"p99_ratio": 2.0, "throughput_ratio": 0.8, "pomcp_speedup": 1.7}


def student_body(teacher: str, params: dict, levels: int, decide_every: int, seed: int) -> dict:
    return {"curriculum": {"kind": "discrete", "levels": levels},
            "teacher": {"name": teacher, "params": params}, "decide_every": decide_every, "seed": seed}


def p_success(level: int) -> float:
    return max(0.2, 0.95 - 0.1 * (level - 1))  # as benchmarks.loadgen


# ---------------------------------------------------------------------------------------------- one core


def single_core_rate(body: dict, decisions: int, seed: int) -> dict:
    """POMCP decisions per second on one thread, in process: Engine.observe on blocks of 3 trials."""
    from server.teaching.engine import Engine, StudentConfig, TrialObservation, resolve_config

    mask = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    if mask and len(mask) > 1:
        os.sched_setaffinity(0, {max(mask)})
    try:
        engine = Engine(resolve_config(StudentConfig.model_validate(body)))
        rng = random.Random(seed)
        _, state = engine.start()

        def block(state):
            level = state["level"]
            outcome = "success" if rng.random() < p_success(level) else "failure"
            return engine.observe(state, [TrialObservation(level, outcome)] * body["decide_every"])

        t0 = time.perf_counter()
        state = block(state).state  # compiles (or loads) the numba kernels
        warm_s = time.perf_counter() - t0
        made = 0
        t0 = time.perf_counter()
        for _ in range(decisions):
            result = block(state)
            state, made = result.state, made + len(result.decisions)
        elapsed = time.perf_counter() - t0
    finally:
        if mask and len(mask) > 1:
            os.sched_setaffinity(0, mask)
    return {"decisions": made, "seconds": round(elapsed, 3), "decisions_per_s": round(made / elapsed, 2),
            "first_decision_s": round(warm_s, 2)}


# ---------------------------------------------------------------------------------------------- clients


@dataclass
class Record:
    """What one group of clients did: latencies of the posts started in the measured seconds; counts of the
    posts (their answers and decisions) completed in them."""

    latencies_s: list[float] = field(default_factory=list)
    posts: int = 0
    errors: int = 0
    counted: int = 0
    decisions: int = 0  # in the answers
    pending: int = 0  # answers with decision_pending


class Waits:
    """Whether the server takes ``?wait=`` on GET .../assignment (a 422 once: it does not)."""
    ok = True


class Client:
    """One closed-loop client of one student; its level and random stream carry over between phases."""

    def __init__(self, student: str, seed: int, level: int = 1):
        self.student, self.rng, self.level, self.n = student, random.Random(seed), level, 0
        self.path = f"/v1/students/{student}"

    def body(self, trials: int = 1) -> dict:
        out = []
        for _ in range(trials):
            self.n += 1
            outcome = "success" if self.rng.random() < p_success(self.level) else "failure"
            out.append({"trial_id": f"{self.student}-{self.n}", "level": self.level, "outcome": outcome})
        return {"trials": out}

    async def next_level(self, conn: wire.Conn, answer: dict) -> None:
        """The level to run next: from the answer, or (decision pending) from the assignment once decided."""
        assignment = answer.get("assignment") or {}
        if answer.get("decision_pending"):
            seq, deadline = assignment.get("seq", -1), time.perf_counter() + 60
            while time.perf_counter() < deadline:
                if Waits.ok:
                    status, payload = await conn.request("GET", f"{self.path}/assignment?wait=5")
                    if status == 422:
                        Waits.ok = False
                        continue
                    if status != 200:
                        raise RuntimeError(f"GET {self.path}/assignment: {status}")
                    assignment = json.loads(payload)
                    if not assignment.get("decision_pending"):
                        break
                else:
                    assignment = await conn.json("GET", f"{self.path}/assignment")
                    if assignment.get("seq", -1) > seq or assignment.get("decision_pending") is False:
                        break
                    await asyncio.sleep(0.01)
        self.level = assignment.get("level", self.level)

    async def post(self, conn: wire.Conn, trials: int = 1) -> tuple[int, dict | None]:
        status, payload = await conn.request("POST", f"{self.path}/trials", self.body(trials))
        if status != 200:
            return status, None
        answer = json.loads(payload)
        await self.next_level(conn, answer)
        return status, answer

    async def loop(self, url: str, key: str, warm: float, end: float, rec: Record) -> None:
        conn = wire.Conn(url, key)
        try:
            while time.perf_counter() < end:
                t0 = time.perf_counter()
                try:
                    _, answer = await self.post(conn)
                except (TimeoutError, OSError, asyncio.IncompleteReadError, RuntimeError):
                    answer = None
                    conn.close()
                    await asyncio.sleep(0.1)
                t1 = time.perf_counter()
                if answer is None:
                    rec.errors += t0 >= warm
                    continue
                if t0 >= warm:
                    rec.latencies_s.append(t1 - t0)
                if warm <= t1 <= end:
                    rec.posts += 1
                    rec.counted += answer.get("counted", 0)
                    rec.decisions += len(answer.get("decisions", ()))
                    rec.pending += bool(answer.get("decision_pending"))
        finally:
            conn.close()


async def decision_seqs(target: Target, students: list[str]) -> tuple[float, int]:
    """(when, the sum of the students' decision numbers): read all at once, one connection each."""
    async def seq(sid: str) -> int:
        conn = wire.Conn(target.url, target.key)
        try:
            return (await conn.json("GET", f"/v1/students/{sid}"))["assignment"]["seq"]
        finally:
            conn.close()
    t0 = time.perf_counter()
    seqs = await asyncio.gather(*[seq(sid) for sid in students])
    return (t0 + time.perf_counter()) / 2, sum(seqs)


async def run_phase(target: Target, adaptive: list[Client], pomcp: list[Client], warmup_s: float,
                    seconds: float) -> dict:
    start = time.perf_counter()
    warm, end = start + warmup_s, start + warmup_s + seconds
    recs = {"adaptive": Record(), "pomcp": Record()}
    students = [c.student for c in pomcp]

    async def reading(at: float) -> tuple:
        await asyncio.sleep(max(0.0, at - time.perf_counter()))
        cpu = (time.process_time(), target.tree_cpu_s())
        return cpu, (await decision_seqs(target, students) if pomcp else (at, 0))
    at_warm, at_end = asyncio.ensure_future(reading(warm)), asyncio.ensure_future(reading(end))
    await asyncio.gather(*[c.loop(target.url, target.key, warm, end, recs["adaptive"]) for c in adaptive],
                         *[c.loop(target.url, target.key, warm, end, recs["pomcp"]) for c in pomcp])
    (gen0, srv0), (t_seq0, seq0) = await at_warm
    (gen1, srv1), (t_seq1, seq1) = await at_end
    out = {"seconds": seconds, "server_cores": round((srv1 - srv0) / seconds, 2),
           "generator_cores": round((gen1 - gen0) / seconds, 2)}
    for name, clients in (("adaptive", adaptive), ("pomcp", pomcp)):
        if clients:
            rec = recs[name]
            out[name] = {"clients": len(clients), "posts": rec.posts, "errors": rec.errors,
                         "counted": rec.counted, "posts_per_s": round(rec.posts / seconds, 1),
                         **wire.latency_summary(rec.latencies_s), "decisions_in_answers": rec.decisions,
                         "decision_pending_answers": rec.pending}
    if pomcp:
        out["pomcp"]["decisions_by_seq"] = seq1 - seq0
        out["pomcp"]["decisions_per_s"] = round((seq1 - seq0) / (t_seq1 - t_seq0), 2)
        out["pomcp"]["decisions_in_answers_per_s"] = round(recs["pomcp"].decisions / seconds, 2)
    return out


# ---------------------------------------------------------------------------------------------- one backend


async def bench_backend(target: Target, args) -> dict:
    tag = uuid.uuid4().hex[:4]
    adaptive_bodies = {f"ad-{tag}-{i}": student_body("adaptive", {}, args.levels, 3, args.seed + i)
                       for i in range(args.adaptive)}
    pomcp_bodies = {f"po-{tag}-{i}": student_body("pomcp", {"simulations": args.simulations}, args.levels,
                                                   args.decide_every, args.seed + 1000 + i)
                    for i in range(args.pomcp)}
    await wire.put_students(target.url, target.key, adaptive_bodies, connections=4)
    adaptive = [Client(sid, args.seed + i) for i, sid in enumerate(adaptive_bodies)]
    print(f"  {target.name}: alone, {len(adaptive)} Adaptive clients", file=sys.stderr, flush=True)
    alone = await run_phase(target, adaptive, [], args.warmup, args.seconds)
    print(f"    {alone}", file=sys.stderr, flush=True)

    await wire.put_students(target.url, target.key, pomcp_bodies, connections=4)
    pomcp = [Client(sid, args.seed + 1000 + i) for i, sid in enumerate(pomcp_bodies)]
    # Every worker loads the numba kernels at its first POMCP decision: a block each, all at once, unmeasured.
    t0 = time.perf_counter()

    async def first_block(client: Client):
        conn = wire.Conn(target.url, target.key)
        try:
            status, _ = await client.post(conn, trials=args.decide_every)
            if status != 200:
                raise RuntimeError(f"POMCP first block: {status}")
        finally:
            conn.close()
    await asyncio.gather(*[first_block(c) for c in pomcp])
    print(f"  {target.name}: first POMCP blocks took {time.perf_counter() - t0:.1f} s; mixed, "
          f"{len(adaptive)} Adaptive + {len(pomcp)} POMCP clients", file=sys.stderr, flush=True)
    mixed = await run_phase(target, adaptive, pomcp, args.warmup, args.seconds)
    print(f"    {mixed}", file=sys.stderr, flush=True)
    return {"alone": alone, "mixed": mixed}


# ---------------------------------------------------------------------------------------------- report


def ratios(result: dict, single: dict) -> dict:
    a, m = result["alone"]["adaptive"], result["mixed"]["adaptive"]
    pomcp = result["mixed"]["pomcp"]["decisions_per_s"]
    return {"p99_ratio": round(m["p99_ms"] / a["p99_ms"], 2),
            "throughput_ratio": round(m["posts_per_s"] / a["posts_per_s"], 3) if a["posts_per_s"] else None,
            "pomcp_speedup": round(pomcp / single["decisions_per_s"], 2)}


def tables(results: dict, single: dict) -> str:
    lines = ["| backend | workers | phase | Adaptive posts/s | p50 ms | p99 ms | POMCP posts/s | "
             "POMCP p50 / p99 ms | POMCP decisions/s | server cores | errors |",
             "|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for name, r in results.items():
        for phase in ("alone", "mixed"):
            row = r[phase]
            a, p = row["adaptive"], row.get("pomcp")
            pomcp = (f"{p['posts_per_s']:.1f} | {p['p50_ms']:.0f} / {p['p99_ms']:.0f} | "
                     f"{p['decisions_per_s']:.1f}" if p else "- | - | -")
            errors = a["errors"] + (p["errors"] if p else 0)
            head = f"| {name} | {r['workers']} | {phase} | {a['posts_per_s']:.0f} | {a['p50_ms']:.1f} | "
            lines.append(head +
                         f"{a['p99_ms']:.1f} | {pomcp} | {row['server_cores']:.2f} | {errors} |")
    lines += ["", f"One core, in process: {single['decisions_per_s']:.1f} POMCP decisions/s "
              f"({single['decisions']} decisions in {single['seconds']:.1f} s).", "",
              "| backend | Adaptive p99 mixed / alone (target ≤ 2×) | Adaptive posts/s mixed / alone "
              "(≥ 80%) | POMCP decisions/s vs one core (≥ 1.7×) |", "|---|---:|---:|---:|"]
    for name, r in results.items():
        q = r["ratios"]

        def mark(ok):
            return "yes" if ok else "**no**"
        tp = q["throughput_ratio"]
        lines.append(f"| {name} | {q['p99_ratio']:.1f}× ({mark(q['p99_ratio'] <= TARGETS['p99_ratio'])}) | "
                     f"{tp:.0%} ({mark(tp is not None and tp >= TARGETS['throughput_ratio'])}) | "
                     f"{q['pomcp_speedup']:.2f}× ({mark(q['pomcp_speedup'] >= TARGETS['pomcp_speedup'])}) |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--backend", nargs="+", choices=["sqlite", "postgres"], default=["sqlite"])
    p.add_argument("--workers", type=int, default=None,
                   help="teachd serve --workers (default: sqlite 1, postgres 2)")
    p.add_argument("--postgres", default=os.environ.get("TEACHD_BENCH_POSTGRES_URL"),
                   help="a PostgreSQL database (a fresh schema is made and dropped)")
    p.add_argument("--seconds", type=float, default=20.0, help="measured seconds per phase")
    p.add_argument("--warmup", type=float, default=3.0,
                   help="unmeasured seconds before each phase's measurement")
    p.add_argument("--adaptive", type=int, default=8, help="Adaptive clients (one student each)")
    p.add_argument("--pomcp", type=int, default=20, help="POMCP students (one client each)")
    p.add_argument("--levels", type=int, default=10)
    p.add_argument("--simulations", type=int, default=5000, help="POMCP simulations per decision")
    p.add_argument("--decide-every", type=int, default=3, help="the POMCP students' block size")
    p.add_argument("--single-decisions", type=int, default=30, help="decisions timed for the one-core rate")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None, help="also write the raw results to this JSON file")
    p.add_argument("--server-setting", action="append", default=[], metavar="TEACHD_NAME=VALUE",
                   help="a setting for the server, e.g. TEACHD_COMPUTE_PROCESSES=false (repeatable)")
    args = p.parse_args(argv)

    before = machine()
    body = student_body("pomcp", {"simulations": args.simulations}, args.levels, args.decide_every, args.seed)
    print(f"one core: {args.single_decisions} POMCP decisions in process", file=sys.stderr, flush=True)
    single = single_core_rate(body, args.single_decisions, args.seed)
    print(f"    {single}", file=sys.stderr, flush=True)
    results = {}
    for backend in args.backend:
        workers = args.workers or (1 if backend == "sqlite" else 2)
        workdir = Path(tempfile.mkdtemp(prefix="teachd-mixed-"))
        target = None
        try:
            target = start_backend(backend, args.postgres, workers, workdir, "mixed.db",
                                   dict(kv.split("=", 1) for kv in args.server_setting))
            result = wire.run(bench_backend(target, args))
        except BaseException:
            if target is not None:
                log = workdir / f"{target.name}.log"
                print(log.read_text()[-3000:] if log.exists() else "", file=sys.stderr)
            raise
        finally:
            if target is not None:
                target.stop()
            shutil.rmtree(workdir, ignore_errors=True)
        result["workers"] = workers
        result["ratios"] = ratios(result, single)
        results[backend] = result
    finish(args.out, before, tables(results, single), args=vars(args), single_core=single, results=results,
           targets=TARGETS)
    return 0


if __name__ == "__main__":
    sys.exit(main())
