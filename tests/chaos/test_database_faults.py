"""Chaos: database faults under load, against real ``teachd serve`` processes on 127.0.0.1 (issue 13).

PostgreSQL is reached through ``FaultProxy``, which refuses (the database gone), then holds packets (a
partition), then restores; on SQLite another process holds the write lock. Clients post new trial ids
throughout; afterwards ``Accounting`` checks every id against the database (see ``load``). The figures of a
run are printed (``pytest -s``) in the shape of docs/benchmarks.md's "Reliability (issue 13)" table.
"""

from __future__ import annotations

import subprocess
import sys
import time

import httpx
import pytest
from sqlalchemy.engine import make_url

from clients.testing import local_server, teachd_command
from tests.store.backends import postgres_schema_url
from tests.store.helpers import HOLD_SQLITE_LOCK

from .load import Accounting, TrialLoad, mark
from .proxy import FaultProxy

CLIENTS = 8
# A statement timeout of 1 s: a call with no answer gives up 3 s after it started (the store's deadline).
PG_ENV = {"TEACHD_DB_STATEMENT_TIMEOUT_S": "1", "TEACHD_DB_CONNECT_TIMEOUT_S": "2"}
# No answer may take longer. The worst case is a pooled connection in the partition: its ping (2 s, the connect
# timeout), a new connection (2 s), then the transaction's deadline (3 s); and a margin for a loaded machine.
ANSWER_BOUND_S = 10.0


def report(fault: str, backend: str, acc: Accounting, recovery_s: float | None) -> None:
    print(f"\n| {fault} | {backend} | {acc.clients} | {acc.acknowledged} | {acc.stored} | {acc.lost} | {acc.doubled} "
          f"| {acc.undocumented} | {acc.longest_s:.1f} s | "
          f"{'-' if recovery_s is None else f'{recovery_s:.2f} s'} | answers: {acc.by_answer} |")


@pytest.fixture(scope="module")
def proxied_server():
    """(server, proxy, direct database URL): a teachd on PostgreSQL through a ``FaultProxy``; one for the module
    (starting one costs tens of seconds here), and each test restores the proxy when it ends."""
    with postgres_schema_url() as url, FaultProxy(make_url(url).port or 5432) as proxy:
        via_proxy = make_url(url).set(host="127.0.0.1", port=proxy.port).render_as_string(False)
        with local_server(db_url=via_proxy, env=PG_ENV) as server:
            yield server, proxy, url


@pytest.mark.postgres
def test_postgres_refused_then_partitioned_then_restored_under_load(proxied_server):
    server, proxy, direct_url = proxied_server
    load = TrialLoad(server.url, server.key, clients=CLIENTS)
    load.create_students()
    load.start()
    try:
        # One write cut off after it ran (outcome-unknown, and stored): a post of client 0's a little ahead.
        sent = load.wait_for_answers("c0-", 1, timeout_s=20)
        proxy.cut_reply_to(mark(f"c0-{sent + 2}").encode())
        time.sleep(2)
        proxy.refuse()
        time.sleep(3)
        proxy.restore()
        refused_end = time.monotonic()
        time.sleep(3)
        proxy.hold()
        time.sleep(5)  # past the store's deadline: calls held in the partition give up
        proxy.restore()
        held_end = time.monotonic()
        time.sleep(4)
    finally:
        proxy.restore()
        load.stop()
    acc = Accounting.of(load, direct_url)
    after_refusal, after_partition = load.first_200_after(refused_end), load.first_200_after(held_end)
    report("a write cut off, refuse 3 s, then hold 5 s", "postgresql", acc, after_partition)
    print(f"recovery after the refusal: {after_refusal} s; after the partition: {after_partition} s")
    acc.check()
    assert acc.by_answer.get("timeout", 0) == 0 and acc.longest_s < ANSWER_BOUND_S, acc
    assert acc.by_answer.get("503 database-unavailable", 0) > 0, "the faults were not felt"
    assert proxy.cuts == 1 and acc.by_answer.get("503 outcome-unknown", 0) >= 1, acc
    assert after_refusal is not None and after_refusal < 3.0, after_refusal
    assert after_partition is not None and after_partition < 3.0, after_partition


@pytest.mark.postgres
def test_readyz_answers_within_a_second_during_a_partition(proxied_server):
    server, proxy, _ = proxied_server
    with httpx.Client(base_url=server.url, timeout=5) as probe:
        assert probe.get("/readyz").status_code == 200
        proxy.hold()
        try:
            for _ in range(3):  # the first probe starts the check; the next ones find it in flight
                t0 = time.monotonic()
                r = probe.get("/readyz")
                assert r.status_code == 503 and r.json()["code"] == "not-ready", r.text
                assert time.monotonic() - t0 < 1.0
        finally:
            proxy.restore()
        deadline = time.monotonic() + 10
        while probe.get("/readyz").status_code != 200:
            assert time.monotonic() < deadline, "not ready again 10 s after the partition healed"
            time.sleep(0.2)


@pytest.mark.postgres
def test_serve_started_during_a_partition_gives_up_with_a_clear_message(tmp_path):
    with postgres_schema_url() as url, FaultProxy(make_url(url).port or 5432) as proxy:
        proxy.hold()
        via_proxy = make_url(url).set(host="127.0.0.1", port=proxy.port).render_as_string(False)
        t0 = time.monotonic()
        try:
            done = subprocess.run([*teachd_command(), "serve", "--port", "0", "--db", via_proxy],
                                  env={**_env(), **PG_ENV}, capture_output=True,
                                  text=True, timeout=45, cwd=tmp_path)
        except subprocess.TimeoutExpired:
            pytest.fail("teachd serve was still starting 45 s into a partition")
        # Bounded: the command's start (imports: seconds on a loaded machine) and the 2 s connect timeout.
        assert done.returncode != 0 and time.monotonic() - t0 < 45
        assert "cannot reach the database" in done.stderr and f":{proxy.port}/" in done.stderr, done.stderr


def _env() -> dict[str, str]:
    import os
    return {k: v for k, v in os.environ.items() if not k.startswith("TEACHD_") or k == "TEACHD_EXECUTABLE"}




def test_sqlite_write_lock_held_by_another_process_under_load():
    with local_server(env={"TEACHD_SQLITE_BUSY_TIMEOUT_S": "1"}) as server:
        load = TrialLoad(server.url, server.key, clients=CLIENTS)
        load.create_students()
        load.start()
        try:
            time.sleep(2)
            holder = subprocess.Popen([sys.executable, "-c", HOLD_SQLITE_LOCK, server.db_url.removeprefix("sqlite:///"),
                                       "4"], stdout=subprocess.PIPE, text=True)
            assert holder.stdout is not None and holder.stdout.readline().strip() == "locked"
            locked_at = time.monotonic()
            assert holder.stdout.readline().strip() == "released"
            released = time.monotonic()
            holder.wait(10)
            time.sleep(3)
        finally:
            load.stop()
        acc = Accounting.of(load, server.db_url)
        # Answered while the lock was held (a post waits one busy timeout, or two behind a batch that failed).
        during = [a for a in load.answers if locked_at <= a.started and a.started + a.seconds <= released]
        recovery = load.first_200_after(released)
        report("write lock held 4 s", "sqlite", acc, recovery)
        acc.check()
        assert during and all(a.status == 503 and a.retry_after for a in during)
        assert acc.by_answer.get("timeout", 0) == 0 and acc.longest_s < ANSWER_BOUND_S, acc
        assert recovery is not None and recovery < 2.0, recovery
