"""Chaos: the server process killed (SIGKILL) or stopped (SIGTERM) under load, on SQLite and PostgreSQL.

16 clients post one new trial id at a time (``load.TrialLoad``) while the
server is killed or stopped 3 times and started again on the same database
and port. Exact accounting by trial id afterwards (``load.Accounting``): every
acknowledged trial stored, none twice, every answer a 200 or a documented 503
(``shutting-down``, with Retry-After) or a lost connection, never a 500. A
graceful stop ends within ``shutdown_timeout_s`` (5 s) plus slack, and the
transcripts replay to the stored decisions.

The figures are in docs/benchmarks.md, "Reliability (issue 13)" (run with -s:
each test prints its row).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import pytest

from server.service import SyncTeaching
from server.store import Store

from ..api.conftest import serve
from ..store.backends import BACKENDS
from .load import Accounting, TrialLoad

CLIENTS, FAULTS = 16, 3
POSTS_BETWEEN = 60  # acknowledged trials between two faults (and after the last)


def acknowledged(load: TrialLoad) -> int:
    return sum(a.status == 200 for a in load.answers)


def wait_for_acks(load: TrialLoad, n: int, timeout_s: float = 60) -> None:
    deadline, target = time.monotonic() + timeout_s, acknowledged(load) + n
    while acknowledged(load) < target:
        assert time.monotonic() < deadline, f"fewer than {n} trials acknowledged in {timeout_s} s: {load.answers[-3:]}"
        time.sleep(0.05)


def under_faults(backend: str, fault: Callable) -> tuple[Accounting, list[float], list[float], object]:
    """Run the load through ``FAULTS`` faults (``fault(server)`` stops the process and returns how long that
    took); the accounting, the faults' durations, the recovery times (from the process gone to the first 200 of
    the one started after it: mostly the start-up of ``teachd serve``), the load."""
    with serve(backend) as server:
        load = TrialLoad(server.url, server.key, clients=CLIENTS, timeout_s=10, pause_after_503_s=0.5)
        load.create_students()
        load.start()
        took, recovery = [], []
        try:
            for _ in range(FAULTS):
                wait_for_acks(load, POSTS_BETWEEN)
                took.append(fault(server))
                ended = time.monotonic()  # the process is gone
                server.start()  # the same database and port; returns once /readyz answers
                wait_for_acks(load, 1)
                recovery.append(load.first_200_after(ended) or float("nan"))
            wait_for_acks(load, POSTS_BETWEEN)
        finally:
            load.stop()
        accounting = Accounting.of(load, server.db_url)
        replay_matches(server.db_url)
    return accounting, took, recovery, load


def replay_matches(db_url: str) -> None:
    """Every student's transcript replays to its stored decisions (nothing half written by the faults)."""
    store = Store(db_url)
    teaching = SyncTeaching(store)
    try:
        students = store.all_students()
        assert len(students) == CLIENTS
        for tenant_id, student_id in students:
            report = teaching.replay(tenant_id, student_id)
            assert report.ok, (student_id, report.mismatches[:5])
    finally:
        teaching.close()
        store.close()


def row(fault: str, backend: str, a: Accounting, recovery: list[float]) -> str:
    fivexx = sum(n for name, n in a.by_answer.items() if name.startswith("5")
                 and not name.startswith("503 shutting-down"))
    return (f"| {fault} | {backend} | {a.clients} | {a.acknowledged} | {a.stored} | {a.lost} | {a.doubled} | "
            f"{fivexx} | {a.longest_s:.2f} s | {max(recovery):.1f} s (slowest of {len(recovery)}) | "
            f"`pytest -s tests/chaos/test_process_faults.py` |  answers: {a.by_answer}")


@pytest.mark.parametrize("backend", BACKENDS)
def test_sigkill_under_load_loses_and_doubles_nothing(backend):
    def kill(server) -> float:
        began = time.monotonic()
        server.kill()
        return time.monotonic() - began

    a, _, recovery, _ = under_faults(backend, kill)
    print("\n" + row(f"SIGKILL x{FAULTS}, restart", backend, a, recovery))
    a.check()
    assert set(a.by_answer) <= {"200", "connection-lost", "timeout"}, a.by_answer


@pytest.mark.parametrize("backend", BACKENDS)
def test_sigterm_under_load_ends_promptly_and_answers_no_500(backend):
    def stop(server) -> float:
        began = time.monotonic()
        server.stop(grace_s=30)
        assert server.process.returncode is not None
        if time.monotonic() - began > 2:
            print(server.log_tail(25))
        return time.monotonic() - began

    a, took, recovery, _ = under_faults(backend, stop)
    print("\n" + row(f"SIGTERM x{FAULTS}, restart", backend, a, recovery) + f" stops took {took}")
    a.check()
    assert set(a.by_answer) <= {"200", "503 shutting-down", "connection-lost"}, a.by_answer
    # shutdown_timeout_s is 5 s; the posts here finish far sooner, so a stop waits for little.
    assert max(took) < 5 + 3, f"graceful stops took {took}"
