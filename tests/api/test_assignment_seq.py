"""The engine's rule 7 through a real daemon (SQLite and PostgreSQL): trials that say which assignment they ran
under (``assignment_seq``) are judged against it; a backlog posted in parts ends in one decision; the reopened
versions are kept, superseded; ``teachd replay`` agrees with what was stored."""

from __future__ import annotations

import random
import subprocess
import uuid

from clients.testing import teachd_command

CURRICULUM = {"kind": "discrete", "levels": 6}


def create(http, teacher: dict, decide_every: int = 3) -> tuple[str, dict]:
    student = f"seq-{uuid.uuid4().hex[:8]}"
    put = http.put(f"/v1/students/{student}", json={"curriculum": CURRICULUM, "teacher": teacher,
                                                    "decide_every": decide_every, "seed": 5})
    assert put.status_code == 201, put.text
    return student, put.json()["assignment"]


def trial(level: int, seq: int, outcome: str = "success") -> dict:
    return {"trial_id": uuid.uuid4().hex, "level": level, "outcome": outcome, "assignment_seq": seq}


def post(http, student: str, trials: list[dict]) -> dict:
    answer = http.post(f"/v1/students/{student}/trials", json={"trials": trials})
    assert answer.status_code == 200, answer.text
    return answer.json()


def test_a_rollout_posted_in_one_request_is_one_block_and_every_outcome_counts(http):
    student, first = create(http, {"name": "adaptive"})
    rnd = random.Random(1)
    answer = post(http, student, [trial(first["level"], first["seq"], "success" if rnd.random() < 0.8 else "failure")
                                  for _ in range(32)])
    assert answer["counted"] == 32 and len(answer["decisions"]) == 1
    assert answer["decisions"][0]["trial_count"] == 32
    assert {t["verdict"] for t in answer["trials"]} == {"counted"}


def test_a_session_posted_in_parts_is_decided_once_and_the_earlier_versions_are_kept(http, server):
    student, first = create(http, {"name": "adaptive"})
    rnd = random.Random(2)
    session = [trial(first["level"], first["seq"], "success" if rnd.random() < 0.75 else "failure")
               for _ in range(40)]
    answers = [post(http, student, session[i:i + 8]) for i in range(0, 40, 8)]
    assert all(a["counted"] == 8 for a in answers)
    assert [a["assignment"]["seq"] for a in answers] == [1] * 5  # one decision, decided again as the session grew
    decisions = http.get(f"/v1/students/{student}/decisions").json()["items"]
    assert [(d["seq"], d["trial_count"]) for d in decisions] == [(0, 0), (1, 40)]
    history = http.get(f"/v1/students/{student}/decisions", params={"superseded": "true"}).json()["items"]
    reopened = [d for d in history if d["superseded_at"] is not None]
    assert [d["trial_count"] for d in reopened] == [8, 16, 24, 32] and all(d["seq"] == 1 for d in reopened)
    assert all(d["superseded_by"] is None for d in reopened)
    # The student now runs under the decision; a late trial of the old assignment is evidence, not off-level.
    now = answers[-1]["assignment"]
    answer = post(http, student, [trial(now["level"], now["seq"]), trial(first["level"], first["seq"])])
    assert [t["verdict"] for t in answer["trials"]] == ["counted", "late"]
    done = subprocess.run([*teachd_command(), "replay", student, "--db", server.db_url], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr


def test_a_planner_reopened_by_a_backlog_replays_exactly(http, server):
    student, first = create(http, {"name": "pomcp", "params": {"simulations": 300, "particles": 300}})
    level, seq = first["level"], first["seq"]
    for i in range(4):
        answer = post(http, student, [trial(level, seq) for _ in range(2 + i)])
    assert answer["assignment"]["seq"] == 1
    current = answer["assignment"]
    post(http, student, [trial(current["level"], current["seq"], "failure") for _ in range(3)])
    post(http, student, [trial(level, seq)])  # the first assignment's, after a trial ran under the second: evidence
    trials = http.get(f"/v1/students/{student}/trials", params={"limit": 100}).json()["items"]
    assert [t["verdict"] for t in trials][-1] == "late" and all(t["assignment_seq"] is not None for t in trials)
    done = subprocess.run([*teachd_command(), "replay", student, "--db", server.db_url], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr


def test_a_level_its_assignment_never_named_is_off_level_with_the_reason(http):
    student, first = create(http, {"name": "adaptive"})
    answer = post(http, student, [trial(first["level"] + 2, first["seq"]), trial(first["level"], first["seq"] + 9)])
    assert [t["verdict"] for t in answer["trials"]] == ["off_level", "off_level"]
    assert all("not counted" in t["reason"] for t in answer["trials"])


def test_a_repeat_with_another_assignment_seq_is_a_duplicate_and_the_stored_one_stands(http):
    student, first = create(http, {"name": "adaptive"})
    sent = trial(first["level"], first["seq"])
    post(http, student, [sent])
    again = post(http, student, [{**sent, "assignment_seq": 7}])
    assert again["duplicates"] == 1 and again["accepted"] == 0
    stored = http.get(f"/v1/students/{student}/trials").json()["items"]
    assert [t["assignment_seq"] for t in stored] == [first["seq"]]
