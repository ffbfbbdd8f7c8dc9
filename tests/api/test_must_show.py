"""Issue 4, "Must show" 1, through a real daemon on SQLite and on PostgreSQL."""

from __future__ import annotations

import asyncio
import random
import subprocess
import uuid
from contextlib import contextmanager

import pytest

from clients.http import NO_RETRY, AsyncTeachdClient, NotFound, TeachdClient, Trial
from clients.testing import teachd_command
from server.service import SyncTeaching
from server.store import Store

from ..store.helpers import next_trial, student_body, teacher_names
from .conftest import serve


@contextmanager
def replaying(db_url: str):
    """The store of a server's database and the use cases over it (for replay)."""
    store = Store(db_url)
    teaching = SyncTeaching(store)
    try:
        yield store, teaching
    finally:
        teaching.close()
        store.close()

ADAPTIVE = {"curriculum": {"kind": "discrete", "levels": 6}, "teacher": {"name": "adaptive"}, "seed": 11}


def new_id(prefix: str) -> str:
    return f"{prefix}-{uuid.uuid4().hex[:8]}"


def test_posting_the_same_batch_three_times_stores_it_once(client):
    sid = new_id("same")
    client.put_student(sid, **ADAPTIVE)
    batch = [Trial(level=1, outcome="success", response_time_s=0.5, rig_id="rig-1", params={"contrast": 0.25})
             for _ in range(4)]
    answers = [client.post_trials(sid, batch) for _ in range(3)]
    assert [(a.accepted, a.duplicates) for a in answers] == [(4, 0), (0, 4), (0, 4)]
    assert answers[0].assignment == answers[2].assignment
    stored = list(client.iter_trials(sid))
    assert [t.trial_id for t in stored] == [t.trial_id for t in batch]
    assert client.get_student(sid).trial_count == 4


def test_fifty_concurrent_clients_lose_no_trial_and_match_a_serial_replay(server, client):
    sid = new_id("crowd")
    # Adaptive's estimate (an EMA of every outcome, in order) and a decision per trial, on one level (a tree
    # whose leaves all stay, so no trial is off-level): any lost or reordered update shows in the estimates.
    config = dict(ADAPTIVE, teacher={"name": "adaptive", "params": {"leaves": ["stay"] * 4}}, decide_every=1)
    client.put_student(sid, **config)
    sent: list[str] = []
    latest = {"level": 1}  # what the clients last heard; stale for some of them, as on real rigs

    async def one_client(c: int):
        rng = random.Random(c)
        async with AsyncTeachdClient(server.url, server.key) as ac:
            for i in range(4):
                trials = [Trial(trial_id=f"c{c}-{i}-{j}", level=latest["level"],
                                outcome="success" if rng.random() < 0.8 else "failure") for j in range(2)]
                answer = await ac.post_trials(sid, trials)
                assert answer.accepted == 2
                sent.extend(t.trial_id for t in trials)
                latest["level"] = answer.assignment.level

    async def crowd():
        await asyncio.gather(*(one_client(c) for c in range(50)))

    asyncio.run(crowd())
    stored = list(client.iter_trials(sid))
    assert sorted(t.trial_id for t in stored) == sorted(sent) and len(stored) == 400
    assert [t.seq for t in stored] == list(range(1, 401))

    # The stored transcript replayed from the start (in the store) gives every stored decision ...
    with replaying(server.db_url) as (store, teaching):
        report = teaching.replay(store.find_student(sid)[0][0], sid)
        assert report.ok, report.mismatches[:5]
    # ... and so does posting it again, one trial at a time (each under the assignment it was stored with), to a
    # new student with the same config: the decisions in force do not depend on how the trials were posted.
    twin = new_id("serial")
    client.put_student(twin, **config)
    for t in stored:
        client.post_trials(twin, [Trial(trial_id=t.trial_id, level=t.level, outcome=t.outcome,
                                        assignment_seq=t.assignment_seq)])
    crowd_decisions = [(d.action, d.level, d.estimate, d.trial_count) for d in client.iter_decisions(sid)]
    serial_decisions = [(d.action, d.level, d.estimate, d.trial_count) for d in client.iter_decisions(twin)]
    assert crowd_decisions == serial_decisions
    assert len(crowd_decisions) > 1 and {t.verdict for t in stored} <= {"counted", "late"}


def test_another_tenants_key_gets_404(server, client):
    sid = new_id("mine")
    client.put_student(sid, **ADAPTIVE)
    client.post_trial(sid, 1, "success")
    other_key = server.create_key(new_id("tenant"))
    with TeachdClient(server.url, other_key, retry=NO_RETRY) as other:
        calls = [lambda: other.get_student(sid), lambda: other.get_assignment(sid),
                 lambda: other.post_trial(sid, 1, "success"), lambda: other.override(sid, 2, "not mine"),
                 lambda: other.list_trials(sid), lambda: other.list_decisions(sid),
                 lambda: other.export(sid, "trials", "csv"), lambda: other.archive_student(sid)]
        for call in calls:
            with pytest.raises(NotFound):
                call()
        assert sid not in [s.student_id for s in other.iter_students(archived=True)]
    assert client.get_student(sid).trial_count == 1 and not client.get_student(sid).archived


# A server killed with SIGKILL under load: tests/chaos/test_process_faults.py (16 clients, 3 kills, exact
# accounting by trial id, replay).


def test_replay_equals_the_snapshot_for_every_teacher(server, client):
    tenant = new_id("replay")
    key = server.create_key(tenant)
    with TeachdClient(server.url, key) as c:
        for name in teacher_names():
            body = student_body(name)
            c.put_student(name, body.pop("curriculum"), body.pop("teacher"), **body)
            rng = random.Random(name)
            levels = 50 if "cont" in name else 5
            assigned = 1 if "cont" not in name else c.get_assignment(name).level
            for i in range(0, 36, 3):
                trials = [next_trial(rng, "t", i + j, assigned, levels) for j in range(3)]
                assigned = c.post_trials(name, trials).assignment.level
                if i == 18:
                    assigned = c.override(name, 2, "trainer").level
    done = subprocess.run([*teachd_command(), "replay", "--all", "--tenant", tenant, "--db", server.db_url],
                          capture_output=True, text=True, timeout=300, check=False)
    assert done.returncode == 0, done.stdout + done.stderr
    lines = done.stdout.strip().splitlines()
    assert len(lines) == len(teacher_names()) and all(": ok:" in line for line in lines), done.stdout


@pytest.mark.postgres
def test_many_worker_processes_on_postgresql_serialise_one_student():
    """Four uvicorn workers, 24 clients, one student: the row lock orders the writers across processes."""
    with serve("postgres", workers=4) as server:
        sid = new_id("workers")
        config = dict(ADAPTIVE, teacher={"name": "adaptive", "params": {"leaves": ["stay"] * 4}}, decide_every=1)
        with TeachdClient(server.url, server.key) as c:
            c.put_student(sid, **config)

        async def one_client(k: int):
            async with AsyncTeachdClient(server.url, server.key) as ac:
                for i in range(5):
                    await ac.post_trials(sid, [Trial(trial_id=f"w{k}-{i}", level=1, outcome="success" if (k + i) % 3
                                                     else "failure")])

        async def crowd():
            await asyncio.gather(*(one_client(k) for k in range(24)))

        asyncio.run(crowd())
        with TeachdClient(server.url, server.key) as c:
            assert c.get_student(sid).trial_count == 120
            stored = list(c.iter_trials(sid))
            decisions = list(c.iter_decisions(sid))
        # Each client says the assignment it last heard of: stale ones join their assignment's block or count as
        # evidence, never off-level.
        assert {t.verdict for t in stored} <= {"counted", "late"}
        with replaying(server.db_url) as (store, teaching):
            report = teaching.replay(store.find_student(sid)[0][0], sid)
            assert report.ok and report.decisions == len(decisions) > 1, report.mismatches[:5]
