"""The engine's rule 5 through a real daemon (SQLite and PostgreSQL): a student created with ``count_late``
keeps the outcome of a trial run at the level it just left as evidence (verdict ``late``); replay agrees."""

from __future__ import annotations

import subprocess
import uuid

from clients.testing import teachd_command
from server.teaching.config import StudentConfig, resolve_config
from server.teaching.engine import Engine
from server.teaching.records import TrialObservation

CURRICULUM = {"kind": "discrete", "levels": 5}
TEACHER = {"name": "pomcp", "params": {"simulations": 300, "particles": 300}}


def sid() -> str:
    return f"late-{uuid.uuid4().hex[:8]}"




def drive_a_rig_one_trial_behind(http) -> str:
    """A student with count_late, posted to by a rig that runs the level it left on the first trial after each
    move; checks the verdicts and decisions against the engine in this process. Returns the student id."""
    student = sid()
    put = http.put(f"/v1/students/{student}", json={"curriculum": CURRICULUM, "teacher": TEACHER,
                                                    "decide_every": 3, "seed": 4, "count_late": True})
    assert put.status_code == 201, put.text
    assert put.json()["count_late"] is True
    # A student that succeeds: the planner moves it up; then a rig one trial behind each move.
    sent: list[TrialObservation] = []
    level = put.json()["assignment"]["level"]
    previous = level
    for i in range(30):
        ran = previous if i % 4 == 0 else level
        body = {"trials": [{"trial_id": f"t{i}", "level": ran, "outcome": "success" if i % 5 else "failure"}]}
        answer = http.post(f"/v1/students/{student}/trials", json=body)
        assert answer.status_code == 200, answer.text
        sent.append(TrialObservation(ran, body["trials"][0]["outcome"]))
        new = answer.json()["assignment"]["level"]
        if new != level:
            previous, level = level, new
    trials = http.get(f"/v1/students/{student}/trials", params={"limit": 100}).json()["items"]
    verdicts = [t["verdict"] for t in trials]
    assert "late" in verdicts, verdicts
    # The same transcript replayed in this process: the same verdicts and decisions.
    engine = Engine(resolve_config(StudentConfig(curriculum=CURRICULUM, teacher=TEACHER, decide_every=3, seed=4,
                                                 count_late=True)))
    decisions, expected, _ = engine.replay(sent)
    assert verdicts == [v.verdict for v in expected]
    stored = http.get(f"/v1/students/{student}/decisions", params={"limit": 100}).json()["items"]
    assert [(d["seq"], d["action"], d["level"]) for d in stored] == [(d.seq, d.action, d.level) for d in decisions]
    return student


def test_a_late_trial_is_kept_as_evidence_and_the_decisions_are_the_engines(http):
    drive_a_rig_one_trial_behind(http)


def test_teachd_replay_agrees_with_the_stored_decisions_of_a_student_with_late_trials(http, server):
    student = drive_a_rig_one_trial_behind(http)
    done = subprocess.run([*teachd_command(), "replay", student, "--db", server.db_url], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr


def test_count_late_with_a_teacher_that_cannot_take_it_is_refused_and_writes_nothing(http):
    student = sid()
    put = http.put(f"/v1/students/{student}", json={"curriculum": CURRICULUM, "teacher": {"name": "random"},
                                                    "count_late": True})
    assert put.status_code == 422, put.text
    assert "count_late" in put.text
    assert http.get(f"/v1/students/{student}").status_code == 404


def test_without_count_late_the_same_trial_is_off_level(http):
    student = sid()
    put = http.put(f"/v1/students/{student}", json={"curriculum": CURRICULUM, "teacher": TEACHER, "seed": 4})
    assert put.status_code == 201 and put.json()["count_late"] is False
    level = put.json()["assignment"]["level"]
    while True:  # successes until the planner moves the student
        answer = http.post(f"/v1/students/{student}/trials",
                           json={"trials": [{"trial_id": uuid.uuid4().hex, "level": level, "outcome": "success"}]})
        new = answer.json()["assignment"]["level"]
        if new != level:
            break
    answer = http.post(f"/v1/students/{student}/trials",
                       json={"trials": [{"trial_id": "behind", "level": level, "outcome": "success"}]})
    assert answer.json()["counted"] == 0
    last = http.get(f"/v1/students/{student}/trials", params={"after": 0, "limit": 1000}).json()["items"][-1]
    assert last["trial_id"] == "behind" and last["verdict"] == "off_level"


def test_the_catalogue_says_which_teachers_take_late_outcomes(http):
    teachers = {t["name"]: t for t in http.get("/v1/teachers").json()["teachers"]}
    assert teachers["pomcp"]["takes_late"] is True
    assert teachers["random"]["takes_late"] is False
