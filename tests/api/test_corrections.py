"""Corrections over HTTP, through a real daemon on SQLite and on PostgreSQL: void a trial, unarchive a student."""

from __future__ import annotations

import json
import random
import subprocess
import threading
import time
import uuid
from datetime import datetime

import httpx

from clients.testing import teachd_command
from server.teaching.engine import Engine, Override, StudentConfig, TrialObservation, resolve_config

from ..store.helpers import next_trial
from .conftest import http_client

STUDENT = {"curriculum": {"kind": "discrete", "levels": 5}, "teacher": {"name": "adaptive"}, "decide_every": 3,
           "count_omission": True, "seed": 7}
ENGINE_FIELDS = ("seq", "action", "level", "previous_level", "estimate", "graduated", "trial_count", "reason")


#: The timeout of the ``http`` fixture (tests/api/conftest.py).
HTTP_TIMEOUT_S = 60


def new_student(http, body=STUDENT) -> str:
    sid = f"m-{uuid.uuid4().hex[:8]}"
    assert http.put(f"/v1/students/{sid}", json=body).status_code == 201
    return sid


def post(http, sid, trials, block_end=False) -> dict:
    r = http.post(f"/v1/students/{sid}/trials", json={"trials": trials, "block_end": block_end})
    assert r.status_code == 200, r.text
    return r.json()


def drive(http, sid, n, seed=1, start=0, override_at=None) -> None:
    rng = random.Random(seed)
    level = http.get(f"/v1/students/{sid}/assignment").json()["level"]
    for i in range(start, start + n):
        level = post(http, sid, [next_trial(rng, sid, i, level, 5)], block_end=i % 8 == 7)["assignment"]["level"]
        if i == override_at:
            r = http.post(f"/v1/students/{sid}/override", json={"level": 2, "reason": "trainer"})
            level = r.json()["level"]


def void(http, sid, trial_id, reason="entered twice", **body) -> httpx.Response:
    return http.post(f"/v1/students/{sid}/trials/{trial_id}/void", json={"reason": reason, **body})


def listed(http, path: str) -> list[dict]:
    return http.get(path, params={"limit": 1000}).json()["items"]


def expected_replay(sid: str, trials: list[dict], decisions: list[dict]):
    """The engine's replay of the transcript as a client reads it (voided trials marked, overrides and block
    ends where the decisions put them)."""
    engine = Engine(resolve_config(StudentConfig.model_validate({**STUDENT})))
    obs = [TrialObservation(t["level"], t["outcome"], voided=t["voided_at"] is not None) for t in trials]
    overrides = [Override(d["trial_count"], d["level"], d["reason"]) for d in decisions if d["action"] == "override"]
    ends = [i + 1 for i in range(len(trials)) if i % 8 == 7]
    return engine.replay(obs, overrides, ends)


def engine_fields(decisions) -> list[tuple]:
    return [tuple(d[f] if isinstance(d, dict) else getattr(d, f) for f in ENGINE_FIELDS) for d in decisions]


def test_a_void_answers_and_stores_the_replay_of_the_corrected_transcript(http, server):
    sid = new_student(http)
    drive(http, sid, 40, override_at=20)
    before = listed(http, f"/v1/students/{sid}/decisions")
    victim = listed(http, f"/v1/students/{sid}/trials")[5]["trial_id"]

    r = void(http, sid, victim)
    assert r.status_code == 200, r.text
    answer = r.json()
    key_id = server.key.split("_")[1]
    assert answer["void"] | {"voided_at": None} == {"trial_id": victim, "seq": 6, "voided_at": None,
                                                    "reason": "entered twice", "by": key_id}
    trials = listed(http, f"/v1/students/{sid}/trials")
    current = listed(http, f"/v1/students/{sid}/decisions")
    decisions, verdicts, _ = expected_replay(sid, trials, current)
    assert engine_fields(current) == engine_fields(decisions)
    assert [t["verdict"] for t in trials] == [v.verdict for v in verdicts]
    assert trials[5] | {"voided_at": None} == trials[5] | {
        "verdict": "voided", "void_reason": "entered twice", "voided_by": key_id, "voided_at": None}
    assert trials[5]["voided_at"] == answer["void"]["voided_at"] and len(trials) == 40
    # The exports carry the void as the trial list does.
    rows = [json.loads(line) for line in
            http.get(f"/v1/students/{sid}/trials", params={"format": "jsonl"}).text.splitlines()]
    assert [(r["verdict"], r["void_reason"], r["voided_by"], r["voided_at"] is not None) for r in rows] == [
        (t["verdict"], t["void_reason"], t["voided_by"], t["voided_at"] is not None) for t in trials]
    assert datetime.fromisoformat(rows[5]["voided_at"]) == datetime.fromisoformat(trials[5]["voided_at"])
    # The answer's decisions are the recomputed ones; the superseded are the old ones after the trial.
    first = next(i for i, (old, new) in enumerate(zip(engine_fields(before), engine_fields(decisions),
                                                       strict=False)) if old != new)
    assert all(d["trial_count"] >= 6 for d in before[first:]) and answer["superseded"]
    assert engine_fields(answer["decisions"]) == engine_fields(decisions[first:])
    assert answer["superseded"] == [d | {"superseded_at": answer["void"]["voided_at"], "superseded_by": victim}
                                    for d in before[first:]]
    assert answer["assignment"]["seq"] == decisions[-1].seq and answer["assignment"]["level"] == decisions[-1].level
    assert http.get(f"/v1/students/{sid}/assignment").json()["seq"] == decisions[-1].seq
    # By default only the decisions in force; with ?superseded=true every decision ever stored, marked.
    assert all(d["superseded_at"] is None for d in current)
    history = http.get(f"/v1/students/{sid}/decisions", params={"superseded": "true", "limit": 7}).json()
    items = history["items"]
    while history["next_after"] is not None:
        history = http.get(f"/v1/students/{sid}/decisions",
                           params={"superseded": "true", "limit": 7, "after": history["next_after"]}).json()
        items += history["items"]
    assert len(items) == history["count"] == len(before) + len(answer["decisions"])
    assert [d for d in items if d["superseded_at"] is not None] == answer["superseded"]
    exported = http.get(f"/v1/students/{sid}/decisions", params={"superseded": "true", "format": "csv"}).text
    assert len(exported.strip().splitlines()) == 1 + len(items) and "superseded_by" in exported.splitlines()[0]
    # teachd replay agrees with what is stored.
    done = subprocess.run([*teachd_command(), "replay", sid, "--db", server.db_url], capture_output=True,
                          text=True, timeout=120, check=False)
    assert done.returncode == 0 and ": ok:" in done.stdout, done.stdout + done.stderr


def test_a_void_is_idempotent_and_refuses_clearly(http):
    sid = new_student(http)
    drive(http, sid, 9)
    tid = f"{sid}-2"
    first = void(http, sid, tid, by="alice")
    assert first.status_code == 200 and first.json()["void"]["by"] == "alice"
    again = void(http, sid, tid, by="alice")
    assert again.status_code == 200 and again.json() == first.json()
    other = void(http, sid, tid, "another reason")
    assert (other.status_code, other.json()["code"]) == (409, "already-voided")
    assert void(http, sid, "no-such-trial").status_code == 404
    assert void(http, "no-such-student", tid).status_code == 404
    assert http.post(f"/v1/students/{sid}/trials/{tid}/void", json={}).status_code == 422
    assert http.post(f"/v1/students/{sid}/trials/{tid}/void", json={"reason": ""}).status_code == 422
    assert http.post(f"/v1/students/{sid}/trials/{tid}/void", json={"reason": "x", "extra": 1}).status_code == 422
    history = http.get(f"/v1/students/{sid}/decisions", params={"superseded": "true"}).json()["count"]
    assert http.post(f"/v1/students/{sid}/archive").status_code == 200
    archived = void(http, sid, f"{sid}-4")
    assert (archived.status_code, archived.json()["code"]) == (409, "archived")
    assert "unarchive" in archived.json()["detail"]
    assert http.get(f"/v1/students/{sid}/decisions", params={"superseded": "true"}).json()["count"] == history
    assert [t["trial_id"] for t in listed(http, f"/v1/students/{sid}/trials") if t["voided_at"]] == [tid]


def test_unarchive_then_post_works_and_the_audit_stays(http):
    sid = new_student(http)
    drive(http, sid, 3)
    archived = http.post(f"/v1/students/{sid}/archive").json()
    assert archived["archived"] and archived["last_archived_at"] == archived["archived_at"]
    refused = http.post(f"/v1/students/{sid}/trials", json={"trials": [{"trial_id": "x", "level": 1,
                                                                         "outcome": "success"}]})
    assert refused.status_code == 409
    r = http.post(f"/v1/students/{sid}/unarchive")
    assert r.status_code == 200, r.text
    back = r.json()
    assert not back["archived"] and back["archived_at"] is None
    assert back["last_archived_at"] == archived["archived_at"] and back["unarchived_at"] >= archived["archived_at"]
    assert http.post(f"/v1/students/{sid}/unarchive").json() == back  # idempotent
    assert post(http, sid, [{"trial_id": "x", "level": back["assignment"]["level"], "outcome": "success"}])[
        "accepted"] == 1
    assert http.get(f"/v1/students/{sid}").json()["trial_count"] == 4
    assert http.post("/v1/students/no-such-student/unarchive").status_code == 404
    assert http.delete(f"/v1/students/{sid}").status_code == 405


def test_voids_racing_posts_end_as_a_serial_replay_and_lose_no_trial(http, server):
    """8 threads post trials (each its own ids, at the assignment they last saw) while voids of trials already
    acknowledged happen: every acknowledged trial is stored once, and the stored decisions and snapshot are
    those of a serial replay of the corrected transcript (teachd replay)."""
    sid = new_student(http)
    drive(http, sid, 12)
    acknowledged: list[str] = [f"{sid}-{i}" for i in range(12)]
    lock = threading.Lock()
    errors: list[str] = []
    posting = threading.Event()
    posting.set()

    def poster(k: int) -> None:
        rng = random.Random(k)
        level, i = 1, 0
        with http_client(server, 60) as c:
            while posting.is_set() and i < 200:
                t = next_trial(rng, f"p{k}", i, level, 5)
                r = c.post(f"/v1/students/{sid}/trials", json={"trials": [t]})
                if r.status_code != 200:
                    errors.append(r.text)
                    return
                level = r.json()["assignment"]["level"]
                with lock:
                    acknowledged.append(t["trial_id"])
                i += 1

    threads = [threading.Thread(target=poster, args=(k,)) for k in range(8)]
    for t in threads:
        t.start()
    voided = []
    try:
        deadline = time.monotonic() + 60
        while len(acknowledged) < 60 and not errors and time.monotonic() < deadline:  # the posters are going
            time.sleep(0.01)
        rng = random.Random(0)
        for _ in range(6):
            with lock:
                tid = rng.choice(acknowledged)
            if tid in voided:
                continue
            r = void(http, sid, tid, "race")
            assert r.status_code == 200, r.text
            voided.append(tid)
        with lock:
            when_voided = len(acknowledged)
        deadline = time.monotonic() + 60
        while len(acknowledged) < when_voided + 8 and not errors and time.monotonic() < deadline:
            time.sleep(0.01)  # and still going after the voids: they raced
    finally:
        posting.clear()
        for t in threads:
            t.join(timeout=120)
    assert not errors, errors[:3]
    assert len(voided) >= 3 and 60 <= when_voided < len(acknowledged) - 8 + 1
    http.get(f"/v1/students/{sid}/assignment", params={"wait": 30})
    trials = listed(http, f"/v1/students/{sid}/trials")
    while len(trials) % 1000 == 0 and trials:  # pragma: no cover - more than a page
        trials += listed(http, f"/v1/students/{sid}/trials?after={trials[-1]['seq']}")
    ids = [t["trial_id"] for t in trials]
    assert sorted(ids) == sorted(acknowledged) and len(set(ids)) == len(ids)
    assert sorted(t["trial_id"] for t in trials if t["voided_at"]) == sorted(voided)
    assert all(t["verdict"] == "voided" for t in trials if t["voided_at"])
    done = subprocess.run([*teachd_command(), "replay", sid, "--db", server.db_url], capture_output=True,
                          text=True, timeout=120, check=False)
    assert done.returncode == 0 and ": ok:" in done.stdout, done.stdout + done.stderr


def test_the_python_client_voids_and_unarchives(client, http):
    sid = new_student(http)
    drive(http, sid, 12)
    voided = client.void_trial(sid, f"{sid}-1", "mistyped", by="carol")
    assert (voided.trial_id, voided.seq, voided.reason, voided.by) == (f"{sid}-1", 2, "mistyped", "carol")
    assert voided.superseded and all(d.superseded_by == f"{sid}-1" for d in voided.superseded)
    assert client.void_trial(sid, f"{sid}-1", "mistyped", by="carol") == voided
    assert client.list_trials(sid).items[1].voided_at == voided.voided_at
    current = client.list_decisions(sid, limit=1000).items
    assert [d.seq for d in current] == list(range(len(current)))
    everything = client.list_decisions(sid, limit=1000, superseded=True)
    assert everything.count == len(current) + len(voided.superseded)
    assert client.get_assignment(sid).seq == voided.assignment.seq
    client.archive_student(sid)
    back = client.unarchive_student(sid)
    assert not back.archived and back.last_archived_at is not None and back.unarchived_at is not None


def test_session_summaries_count_a_voided_trial_in_no_outcome_and_superseded_decisions_not_at_all(http):
    sid = new_student(http)
    level = http.get(f"/v1/students/{sid}/assignment").json()["level"]
    trials = [{"trial_id": f"s{i}", "session_id": "day-1", "level": level, "outcome": "success"} for i in range(6)]
    post(http, sid, trials)
    (before,) = http.get(f"/v1/students/{sid}/sessions").json()["items"]
    assert (before["trials"], before["successes"]) == (6, 6)
    assert before["decisions"] == len(listed(http, f"/v1/students/{sid}/decisions")) - 1 == 2
    assert void(http, sid, "s0").status_code == 200
    (after,) = http.get(f"/v1/students/{sid}/sessions").json()["items"]
    assert (after["trials"], after["successes"]) == (6, 5)
    # Five counted trials make one decision now; the two superseded ones are not counted.
    assert after["decisions"] == len(listed(http, f"/v1/students/{sid}/decisions")) - 1 == 1


def test_the_roster_view_after_a_void_lists_the_student_once_with_its_current_decisions(http):
    sid = new_student(http)
    level = http.get(f"/v1/students/{sid}/assignment").json()["level"]
    post(http, sid, [{"trial_id": f"c{i}", "level": level, "outcome": "success"} for i in range(6)])
    assert void(http, sid, "c0").status_code == 200  # supersedes decisions 1 and 2, stores one in their place
    current = listed(http, f"/v1/students/{sid}/decisions")
    entries = [e for e in http.get("/v1/roster", params={"q": sid, "block": 5}).json()["items"]
               if e["student_id"] == sid]
    assert len(entries) == 1
    (entry,) = entries
    assert entry["level"] == current[-1]["level"] and entry["decisions"] == len(current)  # the first included
