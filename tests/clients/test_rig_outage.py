"""A rig that runs three sessions while the daemon is down, then sends the backlog (``Rig`` against a real daemon):
every trial of the backlog counts, and the level after it is the teacher's one decision on all of it."""

from __future__ import annotations

import random
import uuid

import httpx

from clients.lab_rig import Rig, Spool, SubjectConfig
from clients.lab_rig import daemon as rig_daemon
from clients.testing import local_server

SESSIONS, PER_SESSION = 3, 50


def test_a_backlog_of_three_offline_sessions_counts_and_ends_in_one_decision(tmp_path):
    config = SubjectConfig.discrete(6, teacher="adaptive", seed=3)
    subject = f"m-{uuid.uuid4().hex[:6]}"
    rnd = random.Random(8)
    with local_server() as server, Rig(rig_daemon.make_client(server.url, server.key, timeout_s=2.0),
                                       Spool(tmp_path / "spool.sqlite"), config) as rig:
        level = rig.start(subject).level
        for i in range(20):  # online, in lockstep
            level = rig.report({"subject_id": subject, "session_id": "online", "trial_index": i,
                                "outcome": "success" if rnd.random() < 0.7 else "failure", "level": level}).level
        online = rig.current(subject)
        server.kill()
        for s in range(SESSIONS):  # the rig runs on at the level it was last given
            for i in range(PER_SESSION):
                a = rig.report({"subject_id": subject, "session_id": f"offline-{s}", "trial_index": i,
                                "outcome": "success" if rnd.random() < 0.8 else "failure", "level": level})
                assert a.level == online.level and a.stale
        server.start()
        delivered = rig.deliver([subject], force=True)
        assert delivered.unavailable is None and delivered.sent == SESSIONS * PER_SESSION
        with httpx.Client(base_url=server.url, headers={"Authorization": f"Bearer {server.key}"}) as http:
            trials = http.get(f"/v1/students/{subject}/trials", params={"limit": 1000}).json()["items"]
            decisions = http.get(f"/v1/students/{subject}/decisions", params={"limit": 1000}).json()["items"]
        after = rig.current(subject)
    backlog = trials[20:]
    assert len(backlog) == SESSIONS * PER_SESSION
    assert all(t["assignment_seq"] == online.seq for t in backlog)
    kept = sum(t["verdict"] in ("counted", "late") for t in backlog)
    assert kept >= 0.99 * len(backlog), [t["verdict"] for t in backlog]
    since = [d for d in decisions if d["trial_count"] > 20]
    assert len(since) == 1 and since[0]["trial_count"] == 20 + SESSIONS * PER_SESSION  # one decision on it all
    assert (after.level, after.seq) == (since[0]["level"], since[0]["seq"]) and not after.stale
