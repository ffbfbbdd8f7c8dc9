"""A JSON body says one thing: a key twice in one object is a 422 that names it (never "the last one wins"), on
every route, and a body in another charset than UTF-8 is 415."""

from __future__ import annotations

import json

import httpx
import pytest

JSON = {"Content-Type": "application/json"}
TRIAL = b'"level": 1, "outcome": "success"'


def _refused_for(r: httpx.Response, loc: list[str]) -> None:
    assert r.status_code == 422, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    problem = r.json()
    assert problem["code"] == "invalid-input"
    assert problem["errors"][0]["loc"] == loc and problem["errors"][0]["type"] == "duplicate_key"
    assert f"duplicate key {loc[-1]!r}" in problem["detail"] and ".".join(loc) in problem["detail"]


@pytest.fixture(scope="module")
def student(server):
    with httpx.Client(base_url=server.url, headers={"Authorization": f"Bearer {server.key}"}, timeout=30) as c:
        assert c.put("/v1/students/dup", json={"curriculum": {"kind": "discrete", "levels": 5},
                                               "teacher": {"name": "incremental"}}).status_code in (200, 201)
    return "dup"


def test_a_trial_with_a_key_twice_is_refused_naming_it_and_nothing_is_stored(http, student):
    body = b'{"trials": [{"trial_id": "dupA", "trial_id": "dupB", ' + TRIAL + b"}]}"
    _refused_for(http.post(f"/v1/students/{student}/trials", content=body, headers=JSON),
                 ["body", "trials", "0", "trial_id"])
    stored = [t["trial_id"] for t in http.get(f"/v1/students/{student}/trials").json()["items"]]
    assert "dupA" not in stored and "dupB" not in stored


@pytest.mark.parametrize("body, loc", [
    (b'{"trials": [], "trials": [{"trial_id": "t1", ' + TRIAL + b"}]}", ["body", "trials"]),
    (b'{"trials": [{"trial_id": "t2", ' + TRIAL + b'}, {"trial_id": "t3", "params": {"a": {"b": 1, "b": 2}}, '
     + TRIAL + b"}]}", ["body", "trials", "1", "params", "a", "b"]),
    (b'{"trials": [{"trial_id": "t4", "outcome": "failure", ' + TRIAL + b"}]}", ["body", "trials", "0", "outcome"]),
])
def test_a_key_twice_anywhere_in_the_body_is_refused(http, student, body, loc):
    before = http.get(f"/v1/students/{student}/trials").json()["count"]
    _refused_for(http.post(f"/v1/students/{student}/trials", content=body, headers=JSON), loc)
    assert http.get(f"/v1/students/{student}/trials").json()["count"] == before


def test_the_same_key_in_different_objects_is_fine(http, student):
    body = b'{"trials": [{"trial_id": "u1", ' + TRIAL + b'}, {"trial_id": "u2", ' + TRIAL + b"}]}"
    r = http.post(f"/v1/students/{student}/trials", content=body, headers=JSON)
    assert r.status_code == 200 and r.json()["accepted"] == 2, r.text


def test_every_route_refuses_a_key_twice(http, student):
    _refused_for(http.put("/v1/students/dup2", headers=JSON, content=b'{"curriculum": {"kind": "discrete", '
                          b'"levels": 5}, "teacher": {"name": "incremental"}, "teacher": {"name": "adaptive"}}'),
                 ["body", "teacher"])
    assert http.get("/v1/students/dup2").status_code == 404  # nothing was created
    _refused_for(http.post(f"/v1/students/{student}/override", headers=JSON,
                           content=b'{"level": 2, "reason": "x", "level": 3}'), ["body", "level"])
    _refused_for(http.post(f"/v1/students/{student}/block-end", headers=JSON,
                           content=b'{"block_end_id": "e1", "block_end_id": "e2"}'), ["body", "block_end_id"])
    _refused_for(http.put("/v1/cohorts/c1", headers=JSON, content=b'{"curriculum": {"kind": "discrete", '
                          b'"levels": 5, "levels": 6}, "teacher": {"name": "adaptive"}}'),
                 ["body", "curriculum", "levels"])
    assert [d["action"] for d in http.get(f"/v1/students/{student}/decisions").json()["items"]
            if d["action"] == "override"] == []


@pytest.mark.parametrize("charset", ["latin-1", "iso-8859-1", "utf-16", "ascii", "windows-1252"])
def test_a_body_in_another_charset_is_415(http, student, charset):
    before = http.get(f"/v1/students/{student}/trials").json()["count"]
    r = http.post(f"/v1/students/{student}/trials", content='{"trials": [{"trial_id": "é1", "level": 1, '
                  '"outcome": "success"}]}'.encode("latin-1"),
                  headers={"Content-Type": f"application/json; charset={charset}"})
    assert r.status_code == 415 and r.json()["code"] == "unsupported-media-type", r.text
    assert "UTF-8" in r.json()["detail"] and charset in r.json()["detail"]
    assert http.get(f"/v1/students/{student}/trials").json()["count"] == before


@pytest.mark.parametrize("content_type", ["application/json; charset=utf-8", "application/json; charset=UTF-8",
                                          'application/json;charset="utf-8"', "application/json; Charset=utf8",
                                          "application/json"])
def test_utf8_with_or_without_a_charset_is_taken(http, student, content_type):
    trial_id = f"ok-{abs(hash(content_type))}"
    r = http.post(f"/v1/students/{student}/trials", headers={"Content-Type": content_type},
                  content=json.dumps({"trials": [{"trial_id": trial_id, "session_id": "é", "level": 1,
                                                  "outcome": "success"}]}, ensure_ascii=False).encode())
    assert r.status_code == 200, r.text
