"""Every answer says what happened (a verdict and a reason per trial); the usual mistakes get refusals that name
the fix and write nothing. Over HTTP, against real local servers."""

from __future__ import annotations

import re
import uuid

import httpx
import pytest

from server.api.schemas.trials import OUTCOME_SCHEMA
from server.teaching.records import OUTCOME_ALIASES, OUTCOMES, outcome_word
from tests.api.conftest import http_client, serve

PROBLEM = "application/problem+json"
STUDENT = {"curriculum": {"kind": "discrete", "levels": 4}, "teacher": {"name": "adaptive"}, "seed": 3,
           "decide_every": 3}
# POMCP with this many simulations takes far longer than a 10 ms wait budget, on any machine.
SLOW = {**STUDENT, "teacher": {"name": "pomcp", "params": {"simulations": 20000, "particles": 200}}}


def sid() -> str:
    return f"a-{uuid.uuid4().hex[:8]}"


def refused(r: httpx.Response, status: int, code: str | None = None) -> str:
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith(PROBLEM)
    doc = r.json()
    if code:
        assert doc["code"] == code
    return doc["detail"]


@pytest.fixture(scope="module")
def sqlite_server():
    with serve("sqlite") as s:
        yield s



@pytest.fixture
def plain(sqlite_server):
    """Pure validation: SQLite is enough."""
    with http_client(sqlite_server) as c:
        yield c


def student(http: httpx.Client, body: dict = STUDENT) -> str:
    s = sid()
    assert http.put(f"/v1/students/{s}", json=body).status_code == 201
    return s


def stored(http: httpx.Client, s: str) -> list[dict]:
    r = http.get(f"/v1/students/{s}/trials")
    assert r.status_code == 200, r.text
    return r.json()["items"]


# -- every answer says what happened -----------------------------------------------------------------------------

def test_each_trial_gets_its_verdict_and_the_reason_in_words(http):
    s = student(http)
    first = {"trial_id": "a", "level": 1, "outcome": "success"}
    r = http.post(f"/v1/students/{s}/trials", json={"trials": [
        first, {"trial_id": "b", "level": 3, "outcome": "success"},
        {"trial_id": "c", "level": 1, "outcome": "omission"}, first]})
    assert r.status_code == 200, r.text
    doc = r.json()
    assert (doc["accepted"], doc["duplicates"], doc["counted"]) == (3, 1, 1)  # the old fields, as before
    trials = doc["trials"]
    assert [(t["trial_id"], t["seq"], t["verdict"], t["assigned_level"]) for t in trials] == [
        ("a", 1, "counted", 1), ("b", 2, "off_level", 1), ("c", 3, "not_counted", 1), ("a", None, "duplicate", None)]
    assert trials[0]["reason"] is None
    assert "delivered level 3, assigned level 1" in trials[1]["reason"] and "override" in trials[1]["reason"]
    assert "omission" in trials[2]["reason"] and "count_omission" in trials[2]["reason"]
    assert "already stored" in trials[3]["reason"]
    # The transcript says the same, trial by trial.
    assert [(t["verdict"], t["reason"]) for t in stored(http, s)] == [(t["verdict"], t["reason"]) for t in trials[:3]]
    # A retry of the whole batch: every trial a duplicate, nothing applied again.
    again = http.post(f"/v1/students/{s}/trials", json={"trials": [first]}).json()
    assert again["accepted"] == 0 and [t["verdict"] for t in again["trials"]] == ["duplicate"]


def test_a_pending_decision_says_the_verdicts_are_not_known_yet(server):
    backend = "sqlite" if server.db_url.startswith("sqlite") else "postgres"
    with serve(backend, env={"TEACHD_DECISION_WAIT_S": "0.01"}) as slow, http_client(slow) as http:
        s = student(http, SLOW)
        r = http.post(f"/v1/students/{s}/trials", json={"trials": [
            {"trial_id": f"p{i}", "level": 1, "outcome": "success"} for i in range(3)]})
        assert r.status_code == 200, r.text
        doc = r.json()
        assert doc["decision_pending"] and doc["accepted"] == 3
        assert [(t["seq"], t["verdict"]) for t in doc["trials"]] == [(1, None), (2, None), (3, None)]
        assert all("awaiting the teacher" in t["reason"] for t in doc["trials"])
        assert not http.get(f"/v1/students/{s}/assignment", params={"wait": 30}).json()["decision_pending"]
        assert [(t["verdict"], t["reason"]) for t in stored(http, s)] == [("counted", None)] * 3


# -- refusals: the body's media type -------------------------------------------------------------------------------

@pytest.mark.parametrize("content_type", [None, "application/x-www-form-urlencoded", "text/plain"])
def test_a_body_not_sent_as_json_is_415_naming_the_header_and_writes_nothing(plain, content_type):
    s = student(plain)
    body = b'{"trials": [{"trial_id": "a", "level": 1, "outcome": "success"}]}'
    headers = {} if content_type is None else {"content-type": content_type}
    detail = refused(plain.post(f"/v1/students/{s}/trials", content=body, headers=headers), 415,
                     "unsupported-media-type")
    assert "Content-Type: application/json" in detail and "nothing was written" in detail
    if content_type and "form" in content_type:
        assert "curl" in detail
    # Every route that takes a JSON body, through the same check.
    other = sid()
    refused(plain.put(f"/v1/students/{other}", content=b'{"curriculum": {"kind": "discrete", "levels": 4}, '
                      b'"teacher": {"name": "adaptive"}}', headers=headers), 415)
    refused(plain.post(f"/v1/students/{s}/override", content=b'{"level": 2, "reason": "x"}', headers=headers), 415)
    refused(plain.post(f"/v1/students/{s}/block-end", content=b'{"block_end_id": "e1"}', headers=headers), 415)
    assert plain.get(f"/v1/students/{other}").status_code == 404
    assert stored(plain, s) == [] and plain.get(f"/v1/students/{s}").json()["assignment"]["seq"] == 0


def test_json_with_a_charset_or_a_json_suffix_is_taken(plain):
    s = student(plain)
    for i, kind in enumerate(("application/json; charset=utf-8", "application/vnd.teachd+json")):
        body = b'{"trials": [{"trial_id": "t%d", "level": 1, "outcome": "success"}]}' % i
        assert plain.post(f"/v1/students/{s}/trials", content=body, headers={"content-type": kind}).status_code == 200


# -- refusals: the batch's shape -----------------------------------------------------------------------------------

@pytest.mark.parametrize(("body", "said"), [
    ({"trial_id": "a", "level": 1, "outcome": "success"}, "one trial"),
    ([{"trial_id": "a", "level": 1, "outcome": "success"}], "a bare list"),
    ({"trials": {"trial_id": "a", "level": 1, "outcome": "success"}}, "one object where a list is expected"),
])
def test_a_misshapen_batch_says_what_is_expected(plain, body, said):
    s = student(plain)
    detail = refused(plain.post(f"/v1/students/{s}/trials", json=body), 422, "invalid-input")
    assert said in detail and 'expected {"trials": [ ... ]}' in detail
    assert stored(plain, s) == []


def test_a_missing_trial_id_is_named_with_why_it_is_required(plain):
    s = student(plain)
    detail = refused(plain.post(f"/v1/students/{s}/trials", json={"trials": [{"level": 1, "outcome": "success"}]}),
                     422)
    assert "body.trials.0.trial_id" in detail and "retry" in detail and "never counted twice" in detail


# -- outcomes: one table ---------------------------------------------------------------------------------------

@pytest.mark.parametrize(("sent", "kept"), [
    ("success", "success"), ("correct", "success"), ("HIT", "success"), (True, "success"), (1, "success"),
    ("TRUE", "success"), ("Incorrect", "failure"), (False, "failure"), (0, "failure"), ("0", "failure"),
    ("false alarm", "failure"), ("no response", "omission"), ("No-Response", "omission"), ("timeout", "omission"),
    ("premature", "abort"), ("Bailed", "abort"),
])
def test_outcome_words_are_stored_as_the_canonical_four(plain, sent, kept):
    s = student(plain)
    r = plain.post(f"/v1/students/{s}/trials", json={"trials": [{"trial_id": "a", "level": 1, "outcome": sent}]})
    assert r.status_code == 200, r.text
    assert [t["outcome"] for t in stored(plain, s)] == [kept]


@pytest.mark.parametrize("sent", ["maybe", "miss", 2, -1, "succes", "", None, ["success"], "correct\u00e9"])
def test_any_other_outcome_is_refused_with_the_words_accepted(plain, sent):
    s = student(plain)
    detail = refused(plain.post(f"/v1/students/{s}/trials",
                                json={"trials": [{"trial_id": "a", "level": 1, "outcome": sent}]}), 422)
    assert "body.trials.0.outcome" in detail
    assert "success, failure, omission, abort" in detail and "no_response" in detail and "true / false" in detail
    assert stored(plain, s) == []


def test_the_documented_outcome_schema_takes_exactly_the_words_the_server_takes():
    pattern = re.compile(OUTCOME_SCHEMA["anyOf"][0]["pattern"])
    variants = [w for word in OUTCOME_ALIASES for w in (word, word.upper(), word.title(), word.replace("_", " "),
                                                        word.replace("_", "-"))]
    for w in variants:
        assert bool(pattern.fullmatch(w)) == (outcome_word(w) is not None), w
    for w in ("maybe", "miss", "success ", " success", "no__response", "no -response", "2", "x_success"):
        assert bool(pattern.fullmatch(w)) == (outcome_word(w) is not None), w
    assert set(OUTCOME_ALIASES.values()) == set(OUTCOMES)


# -- times ---------------------------------------------------------------------------------------------------

@pytest.mark.parametrize(("times", "said"), [
    ({"started_at": "2026-12-16T14:03:12"}, "has no time zone: add one (Z for UTC, or the offset, such as +01:00)"),
    ({"started_at": "16-Dec-2026 14:03:12"}, "ISO 8601 with a zone: 2026-12-16T14:03:12Z"),
    ({"ended_at": "yesterday"}, "ISO 8601 with a zone"),
    ({"started_at": "2026-12-16T14:03:12Z", "ended_at": "2026-12-16T14:03:11Z"}, "is before started_at"),
])
def test_times_without_a_zone_in_another_format_or_out_of_order_are_refused(plain, times, said):
    s = student(plain)
    detail = refused(plain.post(f"/v1/students/{s}/trials", json={"trials": [
        {"trial_id": "a", "level": 1, "outcome": "success", **times}]}), 422)
    assert said in detail and "body.trials.0" in detail
    assert stored(plain, s) == []


def test_a_time_with_a_zone_is_stored_in_utc(plain):
    s = student(plain)
    assert plain.post(f"/v1/students/{s}/trials", json={"trials": [
        {"trial_id": "a", "level": 1, "outcome": "success", "started_at": "2026-12-16T14:03:12+01:00",
         "ended_at": "2026-12-16T13:03:12Z"}]}).status_code == 200
    (t,) = stored(plain, s)
    assert t["started_at"].startswith("2026-12-16T13:03:12") and t["ended_at"].startswith("2026-12-16T13:03:12")
