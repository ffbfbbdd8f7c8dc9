"""Cost flat in history (issue 11): trial-post latency and batched ingest as the transcript grows.

    .venv/bin/python -m benchmarks.history --quick --postgres URL    # SQLite and PostgreSQL, scaled down
    .venv/bin/python -m benchmarks.history --backend postgres --students 0 \
        --postgres postgresql+psycopg://postgres@127.0.0.1:5432/test     # 10^6 trials, no part 2

Per backend, one ``teachd serve --workers 1`` on a fresh SQLite file or a fresh schema of the given PostgreSQL
database (dropped at the end), every student Adaptive on 10 levels with ``decide_every`` = ``--decide-every``
(1000, so that filling is cheap and the posts measure the write path, not the teacher):

3. **Batched ingest** (done first: it fills the big student): one student, ``--batch`` (1000)-trial posts
   from its first trial to its ``--big``-th (10^6); trials/s per ``--segment`` (100,000) trials. Every trial
   is at the level the previous answer assigned, so all count. Target (PostgreSQL): >= 10,000 trials/s in
   every segment.
1. **POST latency vs stored trials**: one client, one trial per post, alternating in blocks of 50 posts
   between a student with 10 stored trials and the big one; ``--posts`` (2000) measured per student after
   ``--warmup-posts`` (100). Target: the big student's p50 and p99 <= 1.2x the small one's.
2. **vs other students**: ``--students`` (10^5) more students: the first ``--put-students`` (1,000) created
   by PUT over ``--connections`` (16) concurrent connections (their rate is reported), the rest cloned from
   one of them by SQL (``benchmarks.seed``: the same rows, in seconds); then the latency of part 1 again (a
   new 10-trial student, and the big one). Target: <= 1.2x the latency with few students.

``--quick``: 10^5 trials, 2,000 students, 500 posts (unless given).
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
import uuid
from pathlib import Path

from . import wire
from .mixed_load import Client, student_body
from .seed import clone_students
from .servers import Target, finish, machine, start_backend

LEVELS = 10
TARGETS = {"history_ratio": 1.2, "students_ratio": 1.2, "ingest_trials_per_s": 10_000}


async def create(conn: wire.Conn, sid: str, decide_every: int, seed: int, trials: int = 0) -> Client:
    """PUT a student; post ``trials`` trials at once (at its level); its client."""
    body = student_body("adaptive", {}, LEVELS, decide_every, seed)
    answer = await conn.json("PUT", f"/v1/students/{sid}", body)
    client = Client(sid, seed, answer["assignment"]["level"])
    if trials:
        status, _ = await client.post(conn, trials=trials)
        if status != 200:
            raise RuntimeError(f"POST {sid}: {status}")
    return client


def _cpu(target: Target) -> tuple[float, float | None]:
    """CPU seconds so far of the server (all its processes) and of its database backends (None: SQLite)."""
    return target.tree_cpu_s(), target.database_cpu_s()


async def ingest(conn: wire.Conn, target: Target, client: Client, total: int, batch: int, segment: int,
                 label: str) -> dict:
    """Post ``total`` trials to ``client``'s student ``batch`` at a time; trials/s per ``segment`` trials, with the
    CPU per trial of the server and of its PostgreSQL backends (the machine is shared: CPU time says what a
    trial costs whatever else runs)."""
    segments, counted, sent = [], 0, 0
    t_all = t_seg = time.perf_counter()
    cpu_all = cpu_seg = _cpu(target)
    seg_start = 0
    while sent < total:
        n = min(batch, total - sent)
        status, answer = await client.post(conn, trials=n)
        if status != 200:
            raise RuntimeError(f"ingest {client.student} at trial {sent}: {status}")
        sent += n
        counted += answer["counted"]
        if sent - seg_start >= segment or sent == total:
            now, cpu = time.perf_counter(), _cpu(target)
            segments.append({"from": seg_start, "to": sent, "seconds": round(now - t_seg, 3),
                             "trials_per_s": round((sent - seg_start) / (now - t_seg)),
                             **_cpu_per_trial(cpu_seg, cpu, sent - seg_start), "load": os.getloadavg()[0]})
            s = segments[-1]
            print(f"  {label}: trials {seg_start:>9,}-{sent:>9,}: {s['trials_per_s']:>7,} trials/s; CPU per "
                  f"trial: server {s['server_cpu_us']} us, database {s['database_cpu_us']} us; load "
                  f"{s['load']:.1f}", file=sys.stderr, flush=True)
            t_seg, cpu_seg, seg_start = now, cpu, sent
    elapsed = time.perf_counter() - t_all
    return {"trials": sent, "counted": counted, "seconds": round(elapsed, 2),
            "trials_per_s": round(sent / elapsed), **_cpu_per_trial(cpu_all, _cpu(target), sent),
            "segments": segments}


def _cpu_per_trial(before: tuple[float, float | None], after: tuple[float, float | None], trials: int) -> dict:
    server = (after[0] - before[0]) / trials * 1e6
    database = None if after[1] is None or before[1] is None else round((after[1] - before[1]) / trials * 1e6, 1)
    return {"server_cpu_us": round(server, 1), "database_cpu_us": database}


async def latencies(conn: wire.Conn, clients: list[Client], posts: int, warmup: int, block: int = 50
                    ) -> list[dict]:
    """One client's single-trial posts, in turns of ``block`` posts per student; a summary per student."""
    got: list[list[float]] = [[] for _ in clients]
    errors = [0] * len(clients)
    for phase, n in (("warm-up", warmup), ("measured", posts)):
        left = [n] * len(clients)
        while any(left):
            for i, client in enumerate(clients):
                for _ in range(min(block, left[i])):
                    t0 = time.perf_counter()
                    status, _ = await client.post(conn)
                    t1 = time.perf_counter()
                    if phase == "measured":
                        if status == 200:
                            got[i].append(t1 - t0)
                        else:
                            errors[i] += 1
                left[i] -= min(block, left[i])
    return [{"student": c.student, **wire.latency_summary(xs), "errors": e}
            for c, xs, e in zip(clients, got, errors, strict=True)]


async def bench_backend(target: Target, args) -> dict:
    tag = uuid.uuid4().hex[:4]
    conn = wire.Conn(target.url, target.key)
    out: dict = {}
    try:
        small = await create(conn, f"small-{tag}", args.decide_every, args.seed + 1, trials=args.small)
        big = await create(conn, f"big-{tag}", args.decide_every, args.seed + 2)
        out["ingest"] = await ingest(conn, target, big, args.big, args.batch, args.segment, f"{target.name} ingest")
        print(f"  {target.name}: latency, {args.small} vs {args.big:,} stored trials", file=sys.stderr,
              flush=True)
        few = await latencies(conn, [small, big], args.posts, args.warmup_posts)
        out["latency_few"] = {"other_students": 0, "small": few[0], "big": few[1],
                              "big_small_trials": [args.small, args.big]}
        if args.students:
            put = min(args.students, args.put_students)
            bodies = {f"other-{tag}-{i}": student_body("adaptive", {}, LEVELS, 3, args.seed + 10 + i)
                      for i in range(put)}
            cpu0 = target.tree_cpu_s()
            seconds = await wire.put_students(target.url, target.key, bodies, args.connections,
                                              progress=f"{target.name} PUT")
            cpu_ms = (target.tree_cpu_s() - cpu0) / put * 1e3
            out["put"] = {"students": put, "connections": args.connections,
                          "seconds": round(seconds, 1), "per_s": round(put / seconds, 1),
                          "server_cpu_ms_per_put": round(cpu_ms, 2)}
            if args.students > put:
                assert target.db_url is not None
                t0 = time.perf_counter()
                clone_students(target.db_url, f"other-{tag}-0", f"clone-{tag}-", args.students - put)
                out["put"]["cloned"] = args.students - put
                out["put"]["clone_seconds"] = round(time.perf_counter() - t0, 1)
            print(f"  {target.name}: {out['put']}", file=sys.stderr, flush=True)
            small2 = await create(conn, f"small2-{tag}", args.decide_every, args.seed + 3, trials=args.small)
            many = await latencies(conn, [small2, big], args.posts, args.warmup_posts)
            out["latency_many"] = {"other_students": args.students, "small": many[0], "big": many[1]}
    finally:
        conn.close()
    return out


def _ratio(a: dict, b: dict, key: str) -> float:
    return a[key] / b[key] if b[key] else float("nan")


def _mark(x: float, limit: float) -> str:
    return f"{x:.2f}× ({'yes' if x <= limit else '**no**'})"


def tables(results: dict, args) -> str:
    lines = ["**POST latency** (one client, one trial per post)", "",
             "| backend | other students | stored trials | posts | p50 ms | p99 ms |",
             "|---|---:|---:|---:|---:|---:|"]
    for name, r in results.items():
        for key in ("latency_few", "latency_many"):
            if key in r:
                row = r[key]
                for which, trials in (("small", args.small), ("big", args.big)):
                    s = row[which]
                    lines.append(f"| {name} | {row['other_students']:,} | {trials:,} (+ posts) | {s['n']} | "
                                 f"{s['p50_ms']:.2f} | {s['p99_ms']:.2f} |")
    big, many = f"{args.big:,}-trial", f"{args.students:,} students"
    lines += ["", "Ratios (target ≤ 1.2× each): the big student over the small one, with few students; and "
              f"with {args.students:,} other students over with few, for each student.", "",
              "| backend | " + " | ".join(f"{what} {q}" for what in (f"{big} / {args.small}-trial",
                                                                 f"{many} / few, {args.small}-trial",
                                                                 f"{many} / few, {big}")
                                       for q in ("p50", "p99")) + " |", "|---|---:|---:|---:|---:|---:|---:|"]
    limit_h, limit_s = TARGETS["history_ratio"], TARGETS["students_ratio"]
    for name, r in results.items():
        few = r["latency_few"]
        cells = [_mark(_ratio(few["big"], few["small"], k), limit_h) for k in ("p50_ms", "p99_ms")]
        if "latency_many" in r:
            many = r["latency_many"]
            cells += [_mark(_ratio(many[w], few[w], k), limit_s)
                      for w in ("small", "big") for k in ("p50_ms", "p99_ms")]
        else:
            cells += ["-"] * 4
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    puts = [f"{name} {r['put']['students']:,} by PUT at {r['put']['per_s']:.0f}/s "
            f"({r['put']['server_cpu_ms_per_put']:.1f} ms server CPU each)"
            + (f", {r['put']['cloned']:,} cloned by SQL in {r['put']['clone_seconds']:.0f} s"
               if r["put"].get("cloned") else "")
            for name, r in results.items() if "put" in r]
    if puts:
        lines += ["", f"Creating the {args.students:,} students ({args.connections} connections): "
                  + "; ".join(puts) + "."]
    names = list(results)
    lines += ["", f"**Batched ingest** ({args.batch}-trial posts, one student; target on PostgreSQL ≥ 10,000 "
              "trials/s in every segment). CPU µs per trial: the server's processes, and (PostgreSQL) its "
              "database backends; load: the 1-minute load average at the segment's end", "",
              "| trials | " + " | ".join(f"{n} trials/s | {n} CPU µs/trial" for n in names) + " | load |",
              "|---|" + "---:|---:|" * len(names) + "---:|"]

    def cells(s: dict | None) -> str:
        if s is None:
            return "- | -"
        cpu = f"{s['server_cpu_us']:.0f}" + ("" if s["database_cpu_us"] is None else f" + {s['database_cpu_us']:.0f}")
        return f"{s['trials_per_s']:,} | {cpu}"
    segs = {n: results[n]["ingest"]["segments"] for n in names}
    for i in range(max(len(s) for s in segs.values())):
        first = next(s[i] for s in segs.values() if i < len(s))
        row = [cells(segs[n][i] if i < len(segs[n]) else None) for n in names]
        loads = "/".join(f"{segs[n][i]['load']:.1f}" for n in names if i < len(segs[n]))
        lines.append(f"| {first['from']:,}-{first['to']:,} | " + " | ".join(row) + f" | {loads} |")
    lines.append("| all | " + " | ".join(cells(results[n]["ingest"]).replace(
        f"{results[n]['ingest']['trials_per_s']:,}",
        f"{results[n]['ingest']['trials_per_s']:,} ({results[n]['ingest']['seconds']:.0f} s)", 1) for n in names)
        + " | |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--backend", nargs="+", choices=["sqlite", "postgres"], default=["sqlite", "postgres"])
    p.add_argument("--postgres", default=os.environ.get("TEACHD_BENCH_POSTGRES_URL"),
                   help="a PostgreSQL database (a fresh schema is made and dropped)")
    p.add_argument("--quick", action="store_true",
                   help="10^5 trials, 2,000 students, 500 posts (unless given)")
    p.add_argument("--big", type=int, default=None, help="the big student's stored trials (10^6; quick 10^5)")
    p.add_argument("--small", type=int, default=10, help="the small student's stored trials")
    p.add_argument("--students", type=int, default=None,
                   help="other students for part 2 (10^5; quick 2,000; 0: skip part 2)")
    p.add_argument("--posts", type=int, default=None,
                   help="measured single-trial posts per student (2000; quick 500)")
    p.add_argument("--warmup-posts", type=int, default=100)
    p.add_argument("--batch", type=int, default=1000, help="trials per ingest post")
    p.add_argument("--segment", type=int, default=None, help="ingest trials per reported segment (big / 10)")
    p.add_argument("--decide-every", type=int, default=1000)
    p.add_argument("--connections", type=int, default=16, help="concurrent connections creating students")
    p.add_argument("--put-students", type=int, default=1000,
                   help="of --students, how many are created by PUT (the rest are cloned by SQL)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None, help="also write the raw results to this JSON file")
    args = p.parse_args(argv)
    args.big = args.big if args.big is not None else (100_000 if args.quick else 1_000_000)
    args.students = args.students if args.students is not None else (2_000 if args.quick else 100_000)
    args.posts = args.posts if args.posts is not None else (500 if args.quick else 2000)
    args.segment = args.segment or max(args.batch, args.big // 10)

    before = machine()
    results = {}
    for backend in args.backend:
        workdir = Path(tempfile.mkdtemp(prefix="teachd-history-"))
        target = None
        try:
            target = start_backend(backend, args.postgres, 1, workdir, "history.db")
            results[backend] = wire.run(bench_backend(target, args))
        except BaseException:
            if target is not None:
                log = workdir / f"{target.name}.log"
                print(log.read_text()[-3000:] if log.exists() else "", file=sys.stderr)
            raise
        finally:
            if target is not None:
                target.stop()
            shutil.rmtree(workdir, ignore_errors=True)
    finish(args.out, before, tables(results, args), args=vars(args), results=results, targets=TARGETS)
    return 0


if __name__ == "__main__":
    sys.exit(main())
