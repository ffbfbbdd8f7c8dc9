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


def _lockstep_decisions(config: SubjectConfig, trials: list[dict]) -> list[tuple[int, int, str]]:
    """The decisions the same engine makes over the same trials, one at a time, in this process."""
    from server.teaching.config import StudentConfig, resolve_config
    from server.teaching.engine import Engine
    from server.teaching.records import TrialObservation

    body = config.body()
    engine = Engine(resolve_config(StudentConfig(curriculum=body["curriculum"], teacher=body["teacher"],
                                                 seed=body["seed"])))
    decisions, _, _ = engine.replay([TrialObservation(t["level"], t["outcome"]) for t in trials])
    return [(d.seq, d.level, d.action) for d in decisions]


def test_with_its_own_engine_the_rig_teaches_through_the_outage_and_the_daemon_agrees(tmp_path):
    config = SubjectConfig.discrete(6, teacher="adaptive", seed=3)
    subject = f"m-{uuid.uuid4().hex[:6]}"
    rnd = random.Random(9)
    ran: list[dict] = []
    with local_server() as server, Rig(rig_daemon.make_client(server.url, server.key, timeout_s=2.0),
                                       Spool(tmp_path / "spool.sqlite"), config, local_engine=True) as rig:
        level = rig.start(subject).level
        for i in range(20 + SESSIONS * PER_SESSION):
            if i == 20:
                server.kill()
            outcome = "success" if rnd.random() < 0.8 else "failure"
            ran.append({"level": level, "outcome": outcome})
            a = rig.report({"subject_id": subject, "session_id": "s", "trial_index": i, "outcome": outcome,
                            "level": level})
            assert a.local == (i >= 20 and a.seq is not None and a.seq > 0 and a.stale) or i < 20
            level = a.level
        offline_levels = {t["level"] for t in ran[20:]}
        assert len(offline_levels) > 1  # the rig's engine moved the subject on by itself
        server.start()
        assert rig.deliver([subject], force=True).unavailable is None
        with httpx.Client(base_url=server.url, headers={"Authorization": f"Bearer {server.key}"}) as http:
            trials = http.get(f"/v1/students/{subject}/trials", params={"limit": 1000}).json()["items"]
            decisions = http.get(f"/v1/students/{subject}/decisions", params={"limit": 1000}).json()["items"]
        after = rig.current(subject)
    assert len(trials) == len(ran) and all(t["verdict"] == "counted" for t in trials)
    # Exactly the decisions of the same engine taught in lockstep over the same trials: the outage cost nothing.
    assert [(d["seq"], d["level"], d["action"]) for d in decisions] == _lockstep_decisions(config, ran)
    made_at_rig = [d for d in decisions if d["trial_count"] >= 20 and d["action"] != "init"]
    assert made_at_rig and all(d["reason"] == "decided at the rig" for d in made_at_rig)
    assert (after.level, after.seq, after.local) == (decisions[-1]["level"], decisions[-1]["seq"], False)


def test_a_trainers_override_during_the_outage_wins_over_the_rigs_engine(tmp_path, caplog):
    config = SubjectConfig.discrete(6, teacher="adaptive", seed=3)
    subject = f"m-{uuid.uuid4().hex[:6]}"
    rnd = random.Random(10)
    with local_server() as server, Rig(rig_daemon.make_client(server.url, server.key, timeout_s=2.0),
                                       Spool(tmp_path / "spool.sqlite"), config, local_engine=True) as rig:
        online = rig.link
        level = rig.start(subject).level
        for i in range(40):
            if i == 10:  # the rig's network goes; the daemon stays up for the trainer
                rig.link = rig_daemon.Link(rig_daemon.make_client("http://127.0.0.1:9", None, timeout_s=0.5))
            if i == 25:
                with httpx.Client(base_url=server.url, headers={"Authorization": f"Bearer {server.key}"}) as http:
                    assert http.post(f"/v1/students/{subject}/override",
                                     json={"level": 6, "reason": "moved by hand"}).status_code == 200
            level = rig.report({"subject_id": subject, "session_id": "s", "trial_index": i,
                                "outcome": "success" if rnd.random() < 0.8 else "failure", "level": level}).level
        rig.link = online
        with caplog.at_level("WARNING", logger="clients.lab_rig.local"):
            assert rig.deliver([subject], force=True).unavailable is None
        with httpx.Client(base_url=server.url, headers={"Authorization": f"Bearer {server.key}"}) as http:
            trials = http.get(f"/v1/students/{subject}/trials", params={"limit": 1000}).json()["items"]
        after = rig.current(subject)
    assert after.level == 6 and after.decision == "override" and not after.local  # the trainer's word stands
    assert "override" in caplog.text
    assert len(trials) == 40 and not [t for t in trials if t["verdict"] == "off_level"]  # nothing lost, all kept
