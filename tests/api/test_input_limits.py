"""Issue 13, the input side, on real servers (SQLite and PostgreSQL): free-form JSON is bounded before anything
is written (A), what is stored can always be read back (A), answers are bounded by bytes as well as by count (F),
and types are strict on the wire (G)."""

from __future__ import annotations

import csv
import io
import json
import uuid
from pathlib import Path

import httpx
import pytest
import yaml
from sqlalchemy import create_engine, text

from tests.store.backends import BACKENDS

from .conftest import serve

PROBLEM = "application/problem+json"
PAGE_BYTES = 64 * 1024  # the servers' page budget here (TEACHD_MAX_PAGE_BYTES): small, so a few items spend it
BODY = {"curriculum": {"kind": "discrete", "levels": 4}, "teacher": {"name": "adaptive"}, "seed": 3}
CONTINUOUS = {"curriculum": {"kind": "continuous", "high": 10, "resolution": 0.5, "increment": 1},
              "teacher": {"name": "incremental-cont"}}
OPENAPI = Path(__file__).resolve().parents[2] / "openapi.yaml"


@pytest.fixture(scope="module", params=BACKENDS)
def server(request):
    with serve(request.param, env={"TEACHD_MAX_PAGE_BYTES": str(PAGE_BYTES)}) as s:
        yield s




def sid() -> str:
    return f"l-{uuid.uuid4().hex[:8]}"


def nest(depth: int) -> dict:
    """``{"a": [[...[1]...]]}``: an object, then ``depth - 1`` arrays, ``depth`` levels in all."""
    value: object = 1
    for _ in range(depth - 1):
        value = [value]
    return {"a": value}


def trial(i: int, **extra) -> dict:
    return {"trial_id": f"t{i}", "level": 1, "outcome": "success", **extra}


def refused(r: httpx.Response, *words: str) -> dict:
    """A 422 problem whose detail (or one of its errors) says every word."""
    assert r.status_code == 422, r.text
    assert r.headers["content-type"].startswith(PROBLEM)
    doc = r.json()
    said = " ".join([doc["detail"], *(".".join(e["loc"]) + " " + e["msg"] for e in doc.get("errors") or [])])
    for word in words:
        assert word in said, (word, said)
    return doc


def stored_trials(http: httpx.Client, s: str) -> int:
    r = http.get(f"/v1/students/{s}/trials")
    assert r.status_code == 200, r.text
    return r.json()["count"]


# -- A: limits on free-form JSON, checked before anything is written -------------------------------------------

@pytest.mark.parametrize("depth", [33, 150, 256])
def test_deep_params_are_refused_naming_the_trial_and_the_limit(http, depth):
    s = sid()
    assert http.put(f"/v1/students/{s}", json=BODY).status_code == 201
    batch = {"trials": [trial(0), trial(1), trial(2), trial(3, params=nest(depth))]}
    refused(http.post(f"/v1/students/{s}/trials", json=batch), "trials.3.params", "at most 32 levels")
    assert stored_trials(http, s) == 0  # nothing of the batch written
    ok = {"trials": [trial(0, params=nest(32))]}  # the limit itself is accepted
    assert http.post(f"/v1/students/{s}/trials", json=ok).status_code == 200
    assert http.get(f"/v1/students/{s}/trials").json()["items"][0]["params"] == nest(32)


def test_large_or_wide_free_form_fields_are_refused_naming_the_limit(http):
    s = sid()
    refused(http.put(f"/v1/students/{s}", json={**BODY, "metadata": nest(256)}), "metadata", "nested 256 deep",
            "at most 32 levels")
    refused(http.put(f"/v1/students/{s}", json={**BODY, "metadata": {"x": "y" * 70_000}}), "metadata",
            "at most 65536")
    refused(http.put(f"/v1/students/{s}", json={**BODY, "metadata": {f"k{i}": i for i in range(10_001)}}),
            "metadata", "at most 10000")
    refused(http.put(f"/v1/students/{s}", json={**BODY, "teacher": {"name": "adaptive", "params": nest(40)}}),
            "teacher.params", "at most 32 levels")
    assert http.get(f"/v1/students/{s}").status_code == 404  # nothing written
    assert http.put(f"/v1/students/{s}", json=BODY).status_code == 201
    big = {"trials": [trial(0, params={"x": "y" * 70_000})]}
    refused(http.post(f"/v1/students/{s}/trials", json=big), "trials.0.params", "at most 65536")
    assert stored_trials(http, s) == 0


OF_STUDENT = "student_pk = (SELECT id FROM students WHERE student_id = :s)"  # ids are unique across tenants here


def _store(server, sql: str, **params) -> None:
    """Write straight into the server's database, as an older teachd without the limits could have."""
    engine = create_engine(server.db_url)
    try:
        with engine.begin() as conn:
            json_cast = "CAST(:v AS json)" if engine.dialect.name == "postgresql" else ":v"
            conn.execute(text(sql.replace(":v", json_cast)), params)
    finally:
        engine.dispose()


def test_stored_values_an_answer_cannot_carry_never_fail_a_read(http, server):
    s = sid()
    assert http.put(f"/v1/students/{s}", json={**BODY, "metadata": {"rig": 1}}).status_code == 201
    posted = http.post(f"/v1/students/{s}/trials", json={"trials": [trial(i, params={"n": i}) for i in range(3)]})
    assert posted.status_code == 200, posted.text
    deep = nest(300)  # past the serialiser's depth (and the parser's): what no answer can carry as it is
    _store(server, "UPDATE students SET metadata = :v WHERE student_id = :s", v=json.dumps(deep), s=s)
    _store(server, f"UPDATE trials SET params = :v WHERE trial_id = 't1' AND {OF_STUDENT}", v=json.dumps(deep), s=s)

    def shown(value):
        assert value["$unshown"] and json.loads(value["json"]) == deep
        return True

    got = http.get(f"/v1/students/{s}")
    assert got.status_code == 200, got.text
    assert shown(got.json()["metadata"])
    listed = http.get("/v1/students", params={"limit": 1000})
    assert listed.status_code == 200 and any(i["student_id"] == s for i in listed.json()["items"])
    items = http.get(f"/v1/students/{s}/trials").json()["items"]
    assert [i["params"].get("n") for i in items] == [0, None, 2] and shown(items[1]["params"])
    lines = http.get(f"/v1/students/{s}/trials", params={"format": "jsonl"}).text.splitlines()
    rows = [json.loads(line) for line in lines]  # every row whole; an export's encoder carries this one as it is
    assert [r["seq"] for r in rows] == [1, 2, 3] and rows[1]["params"] == deep
    csv_text = http.get(f"/v1/students/{s}/trials", params={"format": "csv"}).text
    assert [r["seq"] for r in csv.DictReader(io.StringIO(csv_text))] == ["1", "2", "3"]  # every row whole
    archived = http.post(f"/v1/students/{s}/archive")
    assert archived.status_code == 200 and archived.json()["archived"] and shown(archived.json()["metadata"])


def test_a_stored_lone_surrogate_is_shown_as_text(http, server):
    s = sid()
    assert http.put(f"/v1/students/{s}", json=BODY).status_code == 201
    assert http.post(f"/v1/students/{s}/trials", json={"trials": [trial(0, params={"n": 0})]}).status_code == 200
    _store(server, f"UPDATE trials SET params = :v WHERE {OF_STUDENT}", v='{"s": "\\ud800"}', s=s)
    r = http.get(f"/v1/students/{s}/trials")
    assert r.status_code == 200, r.text
    assert json.loads(r.json()["items"][0]["params"]["json"]) == {"s": "\ud800"}


# -- F: answers bounded by bytes ---------------------------------------------------------------------------------

def _pages(http: httpx.Client, path: str, after: str | int | None = None) -> list[httpx.Response]:
    pages = []
    while True:
        r = http.get(path, params={"limit": 1000, **({"after": after} if after is not None else {})})
        assert r.status_code == 200, r.text
        pages.append(r)
        after = r.json()["next_after"]
        if after is None:
            return pages
        assert len(pages) < 50, "the cursor does not advance"


def test_student_lists_end_at_the_byte_budget(http):
    prefix = f"zz{uuid.uuid4().hex[:8]}-"  # after every other student of the module: the pages from it are ours
    ids = [f"{prefix}{i:02d}" for i in range(10)]
    for s in ids:
        assert http.put(f"/v1/students/{s}", json={**BODY, "metadata": {"blob": "x" * 20_000}}).status_code == 201
    pages = _pages(http, "/v1/students", after=prefix)
    assert len(pages) > 1
    for page in pages:
        assert len(page.content) <= PAGE_BYTES + 25_000  # the budget, and the one item that spends it
    assert [i["student_id"] for p in pages for i in p.json()["items"]] == ids  # each once, in order


def test_trial_lists_and_exports_end_pages_at_the_byte_budget(http):
    s = sid()
    assert http.put(f"/v1/students/{s}", json=BODY).status_code == 201
    batch = {"trials": [trial(i, params={"blob": "y" * 20_000}) for i in range(10)]}
    assert http.post(f"/v1/students/{s}/trials", json=batch).status_code == 200
    pages = _pages(http, f"/v1/students/{s}/trials")
    assert len(pages) > 1 and all(len(p.content) <= PAGE_BYTES + 25_000 for p in pages)
    assert [i["seq"] for p in pages for i in p.json()["items"]] == list(range(1, 11))
    lines = http.get(f"/v1/students/{s}/trials", params={"format": "jsonl"}).text.splitlines()
    assert [json.loads(line)["seq"] for line in lines] == list(range(1, 11))  # an export spans the pages


# -- G: strict types on the wire ---------------------------------------------------------------------------------

LOOSE_TRIALS = [
    ({"trials": [trial(0, level="1")]}, "trials.0.level"),
    ({"trials": [trial(0, level=True)]}, "trials.0.level"),
    ({"trials": [trial(0, started_at=0)]}, "trials.0.started_at"),
    ({"trials": [trial(0, response_time_s="1.5")]}, "trials.0.response_time_s"),
    ({"trials": [trial(0)], "block_end": "yes"}, "block_end"),
    ({"trials": [trial(0)], "block_end": 1}, "block_end"),
]


@pytest.mark.parametrize(("batch", "field"), LOOSE_TRIALS, ids=[f for _, f in LOOSE_TRIALS])
def test_loose_trial_types_are_refused_naming_the_field(http, batch, field):
    s = sid()
    assert http.put(f"/v1/students/{s}", json=BODY).status_code == 201
    refused(http.post(f"/v1/students/{s}/trials", json=batch), field)
    assert stored_trials(http, s) == 0


LOOSE_STUDENTS = [
    ({**BODY, "decide_every": True}, "decide_every"),
    ({**BODY, "decide_every": "3"}, "decide_every"),
    ({**BODY, "count_omission": "true"}, "count_omission"),
    ({**BODY, "seed": "7"}, "seed"),
    ({**BODY, "curriculum": {"kind": "discrete", "levels": "4"}}, "curriculum.discrete.levels"),
    ({**CONTINUOUS, "curriculum": {**CONTINUOUS["curriculum"], "high": "10"}}, "curriculum.continuous.high"),
    ({**BODY, "teacher": {"name": "adaptive", "params": {"graduate_tau": "0.9"}}}, "teacher.params: graduate_tau"),
    ({**BODY, "estimator": {"name": "ema", "params": {"discount": "0.8"}}}, "estimator.params: discount"),
]


@pytest.mark.parametrize(("body", "field"), LOOSE_STUDENTS, ids=[f for _, f in LOOSE_STUDENTS])
def test_loose_student_types_are_refused_naming_the_field(http, body, field):
    s = sid()
    refused(http.put(f"/v1/students/{s}", json=body), field)
    assert http.get(f"/v1/students/{s}").status_code == 404


def test_loose_override_and_block_end_types_are_refused(http):
    s = sid()
    assert http.put(f"/v1/students/{s}", json=BODY).status_code == 201
    refused(http.post(f"/v1/students/{s}/override", json={"level": "2", "reason": "r"}), "level")
    refused(http.post(f"/v1/students/{s}/override", json={"level": True, "reason": "r"}), "level")
    refused(http.post(f"/v1/students/{s}/block-end", json={"block_end_id": 5}), "block_end_id")
    assert http.get(f"/v1/students/{s}").json()["version"] == 1  # nothing applied


def test_iso_times_and_whole_numbers_for_floats_are_accepted(http):
    s = sid()
    assert http.put(f"/v1/students/{s}", json=CONTINUOUS).status_code == 201  # high 10, increment 1: ints
    batch = {"trials": [trial(0, started_at="2024-05-01T10:00:00Z", ended_at="2024-05-01T10:00:02+00:00",
                              response_time_s=2, level=2, difficulty=1)]}  # grid level 2: 1 / 0.5
    r = http.post(f"/v1/students/{s}/trials", json=batch)
    assert r.status_code == 200, r.text
    stored = http.get(f"/v1/students/{s}/trials").json()["items"][0]
    assert stored["started_at"].startswith("2024-05-01T10:00:00") and stored["response_time_s"] == 2.0
    assert http.post(f"/v1/students/{s}/override", json={"difficulty": 3, "reason": "r"}).status_code == 200


def test_the_openapi_schema_is_as_strict_as_the_server():
    schemas = yaml.safe_load(OPENAPI.read_text())["components"]["schemas"]
    for name in ("TrialCreate", "OverrideCreate"):  # level, difficulty or both, not null
        rule = {branch["required"][0]: branch["properties"] for branch in schemas[name]["anyOf"]}
        assert rule["level"]["level"]["type"] == "integer" and rule["difficulty"]["difficulty"]["type"] == "number"
    for name in ("DiscreteCurriculum", "ContinuousCurriculum"):  # the union's tag: required, no default
        assert "kind" in schemas[name]["required"] and "default" not in schemas[name]["properties"]["kind"], name
