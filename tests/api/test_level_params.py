"""What rigs need from a level, over HTTP: the level's task parameters and `applies` with every assignment, and the
fixed teacher's schedule (issue 14 §8). Both backends."""

from __future__ import annotations

import uuid

import httpx
import pytest

from server.store.records import sha256_of

PROBLEM = "application/problem+json"
LEVEL_PARAMS = [{"contrast": 1.0, "reward_ul": 3.0}, {"contrast": 0.5, "reward_ul": 2.5},
                {"contrast": 0.25, "reward_ul": 2.0}]
WITH_PARAMS = {"curriculum": {"kind": "discrete", "levels": 3, "params": LEVEL_PARAMS},
               "teacher": {"name": "incremental"}, "decide_every": 1, "seed": 3}
DEEP: list = [1]
for _ in range(32):
    DEEP = [DEEP]
FIXED = {"curriculum": {"kind": "discrete", "levels": 3, "params": LEVEL_PARAMS},
         "teacher": {"name": "fixed", "params": {"schedule": [[1, 4], [2, 6], [3, None]]}}, "decide_every": 2,
         "seed": 3, "applies": "next_session"}




def sid() -> str:
    return f"lp-{uuid.uuid4().hex[:8]}"


def trial(level: int, outcome: str = "success") -> dict:
    return {"trial_id": uuid.uuid4().hex, "level": level, "outcome": outcome,
            "started_at": "2026-01-05T10:00:00+00:00", "ended_at": "2026-01-05T10:00:04+00:00"}


def refused(r: httpx.Response, field: str) -> str:
    assert r.status_code == 422, r.text
    assert r.headers["content-type"].startswith(PROBLEM)
    assert field in r.text, r.text
    return r.text


def test_every_assignment_carries_its_levels_params(http):
    s = sid()
    created = http.put(f"/v1/students/{s}", json=WITH_PARAMS)
    assert created.status_code == 201, created.text
    doc = created.json()
    assert doc["curriculum"]["params"] == LEVEL_PARAMS and doc["applies"] == "next_trial"
    assert doc["assignment"]["params"] == LEVEL_PARAMS[0] and doc["assignment"]["applies"] == "next_trial"
    posted = http.post(f"/v1/students/{s}/trials", json={"trials": [trial(1) for _ in range(20)]}).json()
    level = posted["assignment"]["level"]
    assert level > 1 and posted["assignment"]["params"] == LEVEL_PARAMS[level - 1]
    assert http.get(f"/v1/students/{s}/assignment").json()["params"] == LEVEL_PARAMS[level - 1]
    overridden = http.post(f"/v1/students/{s}/override", json={"level": 1, "reason": "back to the start"}).json()
    assert overridden["params"] == LEVEL_PARAMS[0]
    http.post(f"/v1/students/{s}/trials", json={"trials": [trial(1)]})
    ended = http.post(f"/v1/students/{s}/block-end", json={}).json()
    assert ended["params"] == LEVEL_PARAMS[ended["level"] - 1]
    listed = http.get("/v1/students", params={"limit": 1000}).json()["items"]
    assert [x["assignment"]["params"] for x in listed if x["student_id"] == s] == [LEVEL_PARAMS[ended["level"] - 1]]
    # The same body again confirms the student; other params are another config (409).
    assert http.put(f"/v1/students/{s}", json=WITH_PARAMS).status_code == 200
    other = {**WITH_PARAMS, "curriculum": {**WITH_PARAMS["curriculum"], "params": LEVEL_PARAMS[::-1]}}
    assert http.put(f"/v1/students/{s}", json=other).status_code == 409


def test_a_student_without_level_params_hashes_as_before(http):
    s = sid()
    body = {"curriculum": {"kind": "discrete", "levels": 3}, "teacher": {"name": "final"}, "seed": 3}
    doc = http.put(f"/v1/students/{s}", json=body).json()
    assert doc["assignment"]["params"] is None and doc["applies"] == "next_trial"
    # The config as it was serialised before levels had params and students a setting `applies`.
    before = {"curriculum": {"kind": "discrete", "levels": 3}, "teacher": {"name": "final", "params": {
        "graduate_tau": 0.95}}, "estimator": None, "decide_every": 3, "count_omission": False,
        "count_abort": False, "seed": 3}
    assert doc["config_sha256"] == sha256_of(before)
    assert http.put(f"/v1/students/{s}", json={**body, "applies": "next_trial"}).status_code == 200
    assert http.put(f"/v1/students/{s}", json={**body, "applies": "now"}).status_code == 409


@pytest.mark.parametrize(("params", "field"), [
    (LEVEL_PARAMS[:2], "2 objects for 3 levels"),
    ([{"contrast": 1}, 0.5, {}], "params.1"),
    ([{"a": "x" * 70_000}, {}, {}], "curriculum.params: 70"),
    ([{"a": DEEP}, {}, {}], "curriculum.params: nested 35 deep"),
])
def test_bad_level_params_are_refused_and_nothing_is_written(http, params, field):
    s = sid()
    body = {**WITH_PARAMS, "curriculum": {"kind": "discrete", "levels": 3, "params": params}}
    refused(http.put(f"/v1/students/{s}", json=body), field)
    assert http.get(f"/v1/students/{s}").status_code == 404


def test_applies_is_one_of_three_words(http):
    s = sid()
    refused(http.put(f"/v1/students/{s}", json={**WITH_PARAMS, "applies": "tomorrow"}), "applies")
    assert http.get(f"/v1/students/{s}").status_code == 404


def test_the_fixed_teacher_follows_its_schedule_over_http(http):
    s = sid()
    doc = http.put(f"/v1/students/{s}", json=FIXED).json()
    assert doc["assignment"]["level"] == 1 and doc["assignment"]["applies"] == "next_session"
    levels = []
    for i in range(16):
        level = http.get(f"/v1/students/{s}/assignment").json()["level"]
        levels.append(level)
        # Failures, omissions (not counted) and a trial at another level (not counted) do not move the schedule.
        extra = [trial(level, "omission"), trial(level % 3 + 1)] if i % 4 == 0 else []
        answer = http.post(f"/v1/students/{s}/trials",
                           json={"trials": [*extra, trial(level, "failure" if i % 2 else "success")]}).json()
        assert answer["assignment"]["params"] == LEVEL_PARAMS[answer["assignment"]["level"] - 1]
    assert levels == [1] * 4 + [2] * 6 + [3] * 6
    decisions = http.get(f"/v1/students/{s}/decisions").json()["items"]
    assert [d["estimate"]["rule"] for d in decisions[1:4]] == [
        "schedule step 1 of 3: level 1 for 4 counted trials (2 done)",
        "schedule step 2 of 3: level 2 for 6 counted trials (0 done)",
        "schedule step 2 of 3: level 2 for 6 counted trials (2 done)"]
    assert not any(d["graduated"] for d in decisions)


@pytest.mark.parametrize(("schedule", "field"), [
    ([[1, 5], [3, None]], "teacher.params.schedule[0]: 5 trials is not a whole number of blocks"),
    ([[1, 4], [3, 4]], "teacher.params.schedule[1]: the last step runs until the end"),
    ([[4, 4], [3, None]], "teacher.params.schedule[0]: level 4 is outside"),
    ([], "teacher.params.schedule: give the schedule"),
    ([[1, "4"], [3, None]], "teacher.params: schedule.0.1"),
])
def test_a_bad_schedule_is_a_422_that_names_it(http, schedule, field):
    s = sid()
    body = {**FIXED, "teacher": {"name": "fixed", "params": {"schedule": schedule}}}
    refused(http.put(f"/v1/students/{s}", json=body), field)
    assert http.get(f"/v1/students/{s}").status_code == 404


def test_the_teachers_list_has_the_fixed_teacher(http):
    teachers = {t["name"]: t for t in http.get("/v1/teachers").json()["teachers"]}
    assert "control" in teachers["fixed"]["use_when"]
    assert teachers["fixed"]["defaults"]["schedule"] == []
