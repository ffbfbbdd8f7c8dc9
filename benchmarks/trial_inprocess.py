"""CPU per trial post in process: teachd's app (``create_app``) driven by bare ASGI calls, no sockets, no uvicorn.

    PYTHONPATH=. .venv/bin/python -m benchmarks.trial_inprocess --db sqlite
    PYTHONPATH=. .venv/bin/python -m benchmarks.trial_inprocess --db postgres --postgres postgresql+psycopg://postgres@127.0.0.1:5432/test
    PYTHONPATH=. .venv/bin/python -m benchmarks.trial_inprocess --bare      # benchmarks.bare_app, the same way

``--clients`` students post concurrently (asyncio tasks), one trial per post, Adaptive teacher, as
``benchmarks.loadgen`` does over HTTP. Reports the process's CPU time per post (every thread: the SQLite writer
included; a PostgreSQL server's own CPU is not), and the event loop thread's alone. ``--profile FILE``: cProfile of
the measured posts (the event loop thread only). A/B two trees by running each with its own PYTHONPATH in turn.
"""

from __future__ import annotations

import argparse
import asyncio
import cProfile
import json
import os
import random
import statistics
import subprocess
import sys
import tempfile
import time
import uuid

STUDENT = {"curriculum": {"kind": "discrete", "levels": 10}, "teacher": {"name": "adaptive"}}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--db", choices=["sqlite", "postgres"], default="sqlite")
    p.add_argument("--postgres", default="postgresql+psycopg://postgres@127.0.0.1:5432/test")
    p.add_argument("--bare", action="store_true", help="benchmarks.bare_app instead of teachd")
    p.add_argument("--clients", type=int, default=8)
    p.add_argument("--posts", type=int, default=3000, help="measured posts per round")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--profile", default=None)
    args = p.parse_args()
    drop = None
    if args.db == "sqlite":
        url = f"sqlite:///{tempfile.mkdtemp()}/bench.db"
    else:
        from .servers import postgres_schema
        url, drop = postgres_schema(args.postgres)
    try:
        import uvloop
        uvloop.run(run(args, url))
    finally:
        if drop is not None:
            drop()


async def run(args, url: str) -> None:
    key = None
    if args.bare:
        from .bare_app import app
    else:
        from server.api.app import create_app
        from server.config import Settings
        env = {k: v for k, v in os.environ.items() if not k.startswith("TEACHD_")}
        cli = [sys.executable, "-m", "server.cli"]
        subprocess.run([*cli, "migrate", "--create", "--db", url], check=True, env=env, capture_output=True)
        key = subprocess.run([*cli, "keys", "create", "--tenant", "bench", "--db", url], check=True, env=env,
                             capture_output=True, text=True).stdout.strip().splitlines()[-1]
        app = create_app(Settings(db_url=url, log_level="warning"))
    life_in: asyncio.Queue = asyncio.Queue()
    life_out: asyncio.Queue = asyncio.Queue()
    await life_in.put({"type": "lifespan.startup"})
    life = asyncio.ensure_future(app({"type": "lifespan", "asgi": {"version": "3.0"}, "state": {}}, life_in.get,
                                     life_out.put))
    assert (await life_out.get())["type"] == "lifespan.startup.complete"

    async def call(method: str, path: str, body: bytes) -> tuple[int, bytes]:
        headers = [(b"host", b"t"), (b"content-type", b"application/json"),
                   (b"content-length", str(len(body)).encode())]
        if key:
            headers.append((b"authorization", f"Bearer {key}".encode()))
        scope = {"type": "http", "asgi": {"version": "3.0"}, "http_version": "1.1", "method": method,
                 "scheme": "http", "path": path, "raw_path": path.encode(), "query_string": b"", "root_path": "",
                 "headers": headers, "client": ("127.0.0.1", 1), "server": ("127.0.0.1", 80), "state": {}}
        sent = False

        async def receive():
            nonlocal sent
            if sent:
                await asyncio.sleep(3600)
            sent = True
            return {"type": "http.request", "body": body, "more_body": False}
        status, chunks = [0], []

        async def send(message):
            if message["type"] == "http.response.start":
                status[0] = message["status"]
            else:
                chunks.append(message.get("body", b""))
        await app(scope, receive, send)
        return status[0], b"".join(chunks)

    async def client(student: str, seed: int, posts: int, tag: str) -> None:
        rng, level = random.Random(seed), 1
        for n in range(posts):
            outcome = "success" if rng.random() < max(0.2, 0.95 - 0.1 * (level - 1)) else "failure"
            body = json.dumps({"trials": [{"trial_id": f"{student}-{tag}{n}", "level": level, "outcome": outcome,
                                           "rig_id": "bench", "response_time_s": 0.4}]}).encode()
            status, answer = await call("POST", f"/v1/students/{student}/trials", body)
            assert status == 200, (status, answer)
            level = json.loads(answer).get("assignment", {}).get("level", level)

    per_post = []
    for r in range(args.rounds):
        students = [f"r{r}-{uuid.uuid4().hex[:6]}-{i}" for i in range(args.clients)]
        if key:
            for s in students:
                status, answer = await call("PUT", f"/v1/students/{s}", json.dumps(STUDENT).encode())
                assert status in (200, 201), (status, answer)
        await asyncio.gather(*(client(s, i, 20, "w") for i, s in enumerate(students)))  # warm-up
        each = args.posts // args.clients
        profile = cProfile.Profile() if args.profile else None
        c0, m0 = time.process_time(), time.thread_time()
        if profile:
            profile.enable()
        await asyncio.gather(*(client(s, 100 + i, each, "m") for i, s in enumerate(students)))
        if profile:
            profile.disable()
            profile.dump_stats(args.profile)
        c1, m1 = time.process_time(), time.thread_time()
        total = each * len(students)
        per_post.append((c1 - c0) / total * 1e6)
        print(f"round {r + 1}: {total} posts, CPU {per_post[-1]:.0f} us/post (event loop thread "
              f"{(m1 - m0) / total * 1e6:.0f})", flush=True)
    name = "bare" if args.bare else args.db
    print(f"{name}: median CPU {statistics.median(per_post):.0f} us/post over {args.rounds} rounds "
          f"({', '.join(f'{x:.0f}' for x in per_post)})")
    await life_in.put({"type": "lifespan.shutdown"})
    await life_out.get()
    await life


if __name__ == "__main__":
    main()
