"""The dashboard: a demo lab, its screenshots, and the server time of its pages at scale.

    python -m benchmarks.dashboard seed --db sqlite:///demo.db           # a demo lab (tenant "lab")
    python -m benchmarks.dashboard screenshots --db sqlite:///demo.db    # docs/dashboard-*.png (headless chromium)
    python -m benchmarks.dashboard timing --students 10000 --trials 300  # the students page and the grid, timed

``seed`` runs simulated animals through the very use cases the daemon runs (``SyncTeaching``): a learner whose
chance of success at a level grows with practice and falls on a harder level, sessions of 100 trials a day on
a rig per line, a few animals that stopped days ago (idle) or make no progress (stuck), and an override.
``timing`` makes a few such students and clones them by SQL (trials and decisions included) to the count asked,
then times each page on a real ``teachd serve``: the server's mean time per request (its
``teachd_http_request_duration_seconds``, from request to the end of the response) over 5 requests after one
warm-up, and the client's median over loopback.
"""

from __future__ import annotations

import argparse
import math
import statistics
import tempfile
import time
from datetime import UTC, datetime, timedelta
from pathlib import Path

import httpx
from sqlalchemy import create_engine, text

from server.api.schemas.students import StudentCreate
from server.service import SyncTeaching
from server.store import NewTrial, Store
from server.store.models import TABLES

TENANT = "lab"
TEACHERS = [("adaptive", {}), ("incremental", {}), ("pomcp", {"simulations": 300, "particles": 200}),
            ("fixed", {"schedule": [[1, 120], [2, 120], [3, 120], [4, None]]})]


def _learner(seed: int):
    """A chance of success per level: skill grows with practice near the level, and a level above it is hard."""
    import random

    rng = random.Random(seed)
    state = {"skill": 0.5 + rng.random() * 0.6, "rate": 0.012 + rng.random() * 0.02}

    def trial(level: int) -> bool:
        p = 1 / (1 + math.exp(-4 * (state["skill"] - level + 1.5)))
        state["skill"] += state["rate"] * (1.0 if abs(state["skill"] - level) < 1.5 else 0.2)
        return rng.random() < 0.05 + 0.9 * p
    return trial


def seed(db_url: str, students: int = 24, trials: int = 300, days_ago_last: float = 0.0) -> None:
    store = Store(db_url)
    store.migrate()
    tid = store.ensure_tenant(TENANT)
    teaching = SyncTeaching(store)
    try:
        for i in range(students):
            teacher, params = TEACHERS[i % len(TEACHERS)]
            sid = f"mouse-{i + 1:02d}"
            line = "AB"[i % 2]
            body = StudentCreate.model_validate({"curriculum": {"kind": "discrete", "levels": 6},
                                                 "teacher": {"name": teacher, "params": params}})
            teaching.create_student(tid, sid, body.config(sid), {"line": line, "rig": f"rig-{i % 4 + 1}",
                                                                 "cage": f"c{i // 6 + 1}"})
            learner = _learner(i)
            length = trials if i % 7 else trials // 3  # every 7th animal stopped early
            stop = datetime.now(UTC) - timedelta(days=3 if i % 7 == 0 else days_ago_last)
            last_day = (length - 1) // 100
            level = 1
            for n in range(length):  # a session of 100 trials a day, the last one ending at `stop`
                at = stop - timedelta(days=last_day - n // 100, seconds=(99 - n % 100) * 20 + 4)
                posted = teaching.post_trials(tid, sid, [NewTrial(
                    trial_id=f"{sid}-{n}", level=level, outcome="success" if learner(level) else "failure",
                    started_at=at, ended_at=at + timedelta(seconds=4), rig_id=f"rig-{i % 4 + 1}")], False)
                level = posted.assignment.level
                if i == 5 and n == trials // 2:
                    teaching.override(tid, sid, 1, "Ada: back to level 1 after a bias (key demo)")
                    level = 1
    finally:
        teaching.close()
        store.close()


def clone(db_url: str, count: int) -> None:
    """Copy every student of the tenant, with its snapshot, trials and decisions, until there are ``count``."""
    engine = create_engine(db_url)
    cols = {t: [c.name for c in TABLES[t].columns] for t in ("students", "student_states", "trials", "decisions")}
    with engine.begin() as conn:
        templates = [r[0] for r in conn.execute(text("SELECT id FROM students ORDER BY id"))]
        for copy in range(count // len(templates) + 1):
            for n, pk in enumerate(templates):
                if copy == 0 or copy * len(templates) + n >= count:
                    continue
                s = [c for c in cols["students"] if c not in ("id", "student_id")]
                new = conn.execute(text(
                    f"INSERT INTO students (student_id, {', '.join(s)}) SELECT student_id || '-c{copy}', "
                    f"{', '.join(s)} FROM students WHERE id = :pk RETURNING id"), {"pk": pk}).scalar_one()
                for table, key in (("student_states", None), ("trials", "id"), ("decisions", "id")):
                    c = [x for x in cols[table] if x not in ("student_pk", key)]
                    conn.execute(text(f"INSERT INTO {table} (student_pk, {', '.join(c)}) SELECT :new, "
                                      f"{', '.join(c)} FROM {table} WHERE student_pk = :pk"), {"pk": pk, "new": new})


def timing(students: int, trials: int, db_url: str | None = None, repeats: int = 5) -> dict[str, float]:
    from clients.testing import local_server

    with tempfile.TemporaryDirectory() as tmp:
        db_url = db_url or f"sqlite:///{Path(tmp) / 'bench.db'}"
        began = time.monotonic()
        seed(db_url, students=min(students, 12), trials=trials)
        clone(db_url, students)
        print(f"seeded {students} students x {trials} trials in {time.monotonic() - began:.0f} s")
        with local_server(db_url=db_url, tenant=TENANT) as server, httpx.Client(base_url=server.url,
                                                                                  timeout=120) as client:
            page = client.get("/login")
            csrf = page.text.split('name="csrf" value="')[1].split('"')[0]
            client.post("/login", data={"key": server.key, "csrf": csrf})
            out = {}
            print(f"{'page':34s} {'server':>9s} {'client':>9s}")
            for name, path, route in (("students page", "/", "/"),
                                      ("students page sorted by progress", "/?sort=progress&desc=1", "/"),
                                      ("students page, tag filter", "/?tag=line:A", "/"),
                                      ("progress grid", "/grid", "/grid"),
                                      ("progress grid, page 100", "/grid?offset=5000", "/grid"),
                                      ("GET /v1/roster", "/v1/roster", "/v1/roster"),
                                      ("GET /v1/activity", "/v1/activity", "/v1/activity")):
                client.get(path).raise_for_status()
                before = _server_seconds(client, route)
                times = []
                for _ in range(repeats):
                    t0 = time.perf_counter()
                    client.get(path).raise_for_status()
                    times.append(time.perf_counter() - t0)
                server_s = (_server_seconds(client, route) - before) / repeats
                out[name] = server_s
                print(f"{name:34s} {server_s * 1000:6.0f} ms {statistics.median(times) * 1000:6.0f} ms")
            return out


def _server_seconds(client: httpx.Client, route: str) -> float:
    """The server's own time answering GETs of ``route`` so far (its Prometheus histogram's sum)."""
    total = 0.0
    for line in client.get("/metrics").text.splitlines():
        if line.startswith("teachd_http_request_duration_seconds_sum{") and f'route="{route}"' in line \
                and 'method="GET"' in line:
            total += float(line.rsplit(" ", 1)[1])
    return total


def screenshots(db_url: str, out: Path) -> None:
    from clients.testing import local_server
    from tests.dashboard.browser import Browser

    binary = Browser.find()
    if binary is None:
        raise SystemExit("no chromium: apt-get install -y chromium")
    with local_server(db_url=db_url, tenant=TENANT) as server, Browser(binary) as b:
        b.open(f"{server.url}/login")
        b.submit("#login", key=server.key)
        for name, path, height in (("roster", "/?sort=progress&desc=1", 900), ("grid", "/grid?sort=progress&desc=1",
                                                                              800),
                                   ("student", "/students/mouse-06", 1300)):
            b.open(server.url + path)
            b.screenshot(out / f"dashboard-{name}.png", height=height)
            print(out / f"dashboard-{name}.png")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser("seed")
    s.add_argument("--db", required=True)
    s.add_argument("--students", type=int, default=24)
    s.add_argument("--trials", type=int, default=300)
    sh = sub.add_parser("screenshots")
    sh.add_argument("--db", required=True)
    sh.add_argument("--out", type=Path, default=Path("docs"))
    t = sub.add_parser("timing")
    t.add_argument("--students", type=int, default=10_000)
    t.add_argument("--trials", type=int, default=300)
    t.add_argument("--db", default=None, help="default: a temporary SQLite file")
    args = p.parse_args()
    if args.command == "seed":
        seed(args.db, args.students, args.trials)
    elif args.command == "screenshots":
        screenshots(args.db, args.out)
    else:
        timing(args.students, args.trials, args.db)


if __name__ == "__main__":
    main()
