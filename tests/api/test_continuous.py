"""Issue 6 part 3: a continuous curriculum end to end through a real daemon (SQLite and PostgreSQL).

A student PUT with ``{"kind": "continuous", ...}`` and teacher ``adaptive-cont``
is driven by a simulated continuous learner whose trials report only the
difficulty delivered. Its assignments carry difficulty and increment, its
decisions are an in-process run of the same teacher with the same seed, and its
stored trials echo the difficulty reported. Then the refusals: a trial with
neither level nor difficulty, a difficulty out of range, level and difficulty
that disagree, a difficulty for a discrete student; each a 422 that writes nothing.
"""

from __future__ import annotations

import csv
import io
import json
import uuid

import httpx
import pytest

from clients.http import Trial
from server.teaching.curriculum import ContinuousCurriculum
from server.teaching.teachers import Teacher, make_teacher
from sim.sequence import SequenceStudents

CURRICULUM = {"kind": "continuous", "high": 3, "resolution": 0.01, "increment": 1}
SEED, EPS, BLOCKS = 11, 1.0, 40
PROBLEM = "application/problem+json"


def sid() -> str:
    return f"c-{uuid.uuid4().hex[:8]}"


#: The timeout of the ``http`` fixture (tests/api/conftest.py).
HTTP_TIMEOUT_S = 10


def in_process(blocks: int) -> list[tuple[str, int, float, float]]:
    """(action, level, difficulty, increment) of every teacher step, with no daemon."""
    teacher = make_teacher("adaptive-cont")
    state = teacher.init(ContinuousCurriculum(**CURRICULUM), SEED)
    student = SequenceStudents.continuous([EPS], 3, [SEED], resolution=0.01)
    out = []
    for _ in range(blocks):
        outcomes = student.train([Teacher.level(state)])[0].tolist()
        decision, state = teacher.step(state, outcomes)
        out.append((decision.action, decision.level, decision.difficulty, decision.increment))
    return out


def test_a_continuous_curriculum_end_to_end_through_the_daemon(client):
    s = sid()
    student = client.put_student(s, CURRICULUM, "adaptive-cont", seed=SEED)
    assert student.curriculum["kind"] == "continuous"
    a = student.assignment
    assert a.decision == "init" and a.increment == 1.0 and a.difficulty == pytest.approx(a.level * 0.01)
    learner = SequenceStudents.continuous([EPS], 3, [SEED], resolution=0.01)
    reported, served = [], []
    for b in range(BLOCKS):
        outcomes = learner.train([a.level])[0].tolist()
        trials = [Trial(level=None, difficulty=a.difficulty, outcome="success" if o else "failure",
                        trial_id=f"b{b}.{i}") for i, o in enumerate(outcomes)]
        reported += [a.difficulty] * len(trials)
        posted = client.post_trials(s, trials)
        assert posted.accepted == 3 and posted.counted == 3 and len(posted.decisions) == 1
        a = posted.assignment
        assert a.difficulty is not None and a.increment is not None
        assert a.difficulty == pytest.approx(a.level * 0.01)
        served.append((a.decision, a.level, a.difficulty, a.increment))
    assert served == in_process(BLOCKS)
    assert len({d for _, _, d, _ in served}) > 3  # it really moved along the range
    decisions = client.list_decisions(s, limit=1000).items
    assert [(d.action, d.level, d.difficulty, d.increment) for d in decisions[1:]] == served
    assert all(d.difficulty is not None and d.increment is not None for d in decisions)
    stored = list(client.iter_trials(s))
    assert [t.difficulty for t in stored] == reported
    assert all(t.verdict == "counted" and t.level == round(t.difficulty / 0.01) for t in stored)
    # The exports carry the reported difficulty too.
    lines = [json.loads(x) for x in client.export(s, "trials", "jsonl").splitlines()]
    assert [x["difficulty"] for x in lines] == reported
    rows = list(csv.DictReader(io.StringIO(client.export(s, "trials", "csv"))))
    assert [float(r["difficulty"]) for r in rows] == reported
    # A retry of the same difficulty-only trial is a duplicate, not a new trial.
    again = client.post_trials(s, [Trial(level=None, difficulty=reported[0], outcome=stored[0].outcome,
                                         trial_id="b0.0")])
    assert (again.accepted, again.duplicates) == (0, 1)


def problem(r: httpx.Response) -> str:
    assert r.status_code == 422, r.text
    assert r.headers["content-type"].startswith(PROBLEM)
    return r.json()["detail"]


def test_trials_of_a_continuous_student_are_refused_when_their_difficulty_is_unusable(http):
    s = sid()
    assert http.put(f"/v1/students/{s}", json={"curriculum": CURRICULUM, "teacher": {"name": "adaptive-cont"},
                                                 "seed": 1}).status_code == 201

    def post(*trials):
        return http.post(f"/v1/students/{s}/trials", json={"trials": list(trials)})

    ok = {"trial_id": "a", "difficulty": 1.0, "outcome": "success"}
    detail = problem(post(ok, {"trial_id": "b", "outcome": "success"}))
    assert "body.trials.1" in detail and "level or difficulty" in detail
    detail = problem(post(ok, {"trial_id": "b", "difficulty": 3.2, "outcome": "success"}))
    assert "trials[1].difficulty: 3.2 is outside" in detail and "(0, 3]" in detail
    assert "outside" in problem(post({"trial_id": "b", "difficulty": 0.001, "outcome": "success"}))
    assert "outside" in problem(post({"trial_id": "b", "difficulty": 1e308, "outcome": "success"}))
    detail = problem(post(ok, {"trial_id": "b", "level": 50, "difficulty": 1.0, "outcome": "success"}))
    assert "trials[1]" in detail and "disagree" in detail
    problem(http.post(f"/v1/students/{s}/trials", content=b'{"trials": [{"trial_id": "b", "difficulty": NaN, '
                      b'"outcome": "success"}]}', headers={"content-type": "application/json"}))
    assert http.get(f"/v1/students/{s}").json()["trial_count"] == 0
    # Within half a grid step of the range, and level and difficulty of one grid point, are taken.
    r = post({"trial_id": "a", "difficulty": 3.004, "outcome": "success"},
             {"trial_id": "b", "level": 100, "difficulty": 1.0001, "outcome": "failure"},
             {"trial_id": "c", "level": 7, "outcome": "failure"})
    assert r.status_code == 200, r.text
    items = http.get(f"/v1/students/{s}/trials").json()["items"]
    assert [(t["level"], t["difficulty"]) for t in items] == [(300, 3.004), (100, 1.0001), (7, None)]


def test_a_discrete_student_refuses_a_difficulty(http):
    s = sid()
    http.put(f"/v1/students/{s}", json={"curriculum": {"kind": "discrete", "levels": 4},
                                        "teacher": {"name": "adaptive"}, "seed": 1})
    r = http.post(f"/v1/students/{s}/trials", json={"trials": [{"trial_id": "a", "level": 1, "outcome": "success"},
                                                                {"trial_id": "b", "difficulty": 0.5,
                                                                 "outcome": "success"}]})
    detail = problem(r)
    assert "trials[1].difficulty" in detail and "discrete: report level" in detail
    assert http.get(f"/v1/students/{s}").json()["trial_count"] == 0


def test_an_override_may_set_a_difficulty(client, http):
    """A trainer on a continuous curriculum sets a difficulty; it is taken at its grid level, as a trial's."""
    s = sid()
    client.put_student(s, CURRICULUM, "adaptive-cont", seed=SEED)
    a = client.override(s, None, "make it easier", difficulty=0.5)
    assert (a.decision, a.level, a.reason) == ("override", 50, "make it easier")
    assert a.difficulty == pytest.approx(0.5) and a.increment == 1.0
    assert client.override(s, 120, "both, agreeing", difficulty=1.2).level == 120
    decisions = client.list_decisions(s).items
    assert [(d.action, d.level) for d in decisions] == [("init", decisions[0].level), ("override", 50),
                                                        ("override", 120)]

    def refused(body) -> str:
        return problem(http.post(f"/v1/students/{s}/override", json={"reason": "r", **body}))
    detail = refused({"difficulty": 3.5})
    assert "difficulty: 3.5 is outside" in detail and "(0, 3]" in detail and "set a difficulty" in detail
    assert "disagree" in refused({"level": 10, "difficulty": 0.5})
    assert "level or difficulty" in refused({})
    problem(http.post(f"/v1/students/{s}/override", content=b'{"reason": "r", "difficulty": NaN}',
                      headers={"content-type": "application/json"}))
    assert len(client.list_decisions(s).items) == 3  # the refusals wrote nothing
    d = sid()
    http.put(f"/v1/students/{d}", json={"curriculum": {"kind": "discrete", "levels": 4},
                                        "teacher": {"name": "adaptive"}, "seed": 1})
    assert "discrete: set level" in problem(http.post(f"/v1/students/{d}/override",
                                                      json={"reason": "r", "difficulty": 0.5}))
