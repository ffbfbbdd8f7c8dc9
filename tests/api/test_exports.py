"""Exports a lab analyses (issue 14 §6): session columns, a tenant's trials since a cursor, per-session summaries,
read back with pandas as an analyst would. The server's page budget is the smallest allowed, so every export
here runs over many pages."""

from __future__ import annotations

import io
import json
import os
import time
import uuid
from datetime import UTC, datetime

import httpx
import pandas as pd
import pytest

from clients.http import TeachdClient, Trial
from clients.testing import local_server
from server.teaching.engine import VERDICTS
from tests.store.backends import BACKENDS

from .conftest import serve

COLUMNS = ["student_id", "seq", "trial_id", "session_id", "trial_index", "level", "difficulty", "outcome",
           "verdict", "assigned_level", "started_at", "ended_at", "response_time_s", "rig_id", "params",
           "received_at", "voided_at", "void_reason", "voided_by", "assignment_seq",
           "assignment_local"]
PARAMS = {"stimulus": {"contrast": 0.25, "side": "L"}, "note": 'a, "quoted"\nnote', "list": [1, 2]}


@pytest.fixture(scope="module", params=BACKENDS)
def lab(request):
    with serve(request.param, env={"TEACHD_MAX_PAGE_BYTES": "1024"}) as s:
        yield s


def http_for(server, key: str) -> httpx.Client:
    return httpx.Client(base_url=server.url, headers={"Authorization": f"Bearer {key}"}, timeout=30)


def new_tenant(server) -> str:
    return server.create_key(f"lab-{uuid.uuid4().hex[:8]}")


def post(http: httpx.Client, student: str, trials: list[dict]) -> dict:
    r = http.post(f"/v1/students/{student}/trials", json={"trials": trials})
    assert r.status_code == 200, r.text
    return r.json()


def create(http: httpx.Client, student: str, **kw) -> None:
    body = {"curriculum": {"kind": "discrete", "levels": 4}, "teacher": {"name": "adaptive"}, "decide_every": 2,
            **kw}
    assert http.put(f"/v1/students/{student}", json=body).status_code == 201


# seq:           1     2     3     4     5     6     7     8
SESSIONS = ["d1", "d1", "d1", "d2", "d2", "d1", None, None]
INDEX = [1, 2, 3, 1, 2, 4, 1, 2]


def test_a_students_export_has_session_columns_and_pandas_reads_it(lab):
    with http_for(lab, new_tenant(lab)) as http:
        create(http, "m1")
        trials = []
        for i, session in enumerate(SESSIONS):
            t = {"trial_id": f"t{i}", "level": 1, "outcome": ["success", "failure", "omission"][i % 3],
                 "params": PARAMS}
            if session:
                t["session_id"] = session
            if i == 0:
                t.update(started_at="2026-01-05T09:00:00Z", response_time_s=0.5, rig_id="rig-3")
            trials.append(t)
        post(http, "m1", trials[:5])
        post(http, "m1", trials[5:])
        with TeachdClient(lab.url, http.headers["Authorization"].split()[1]) as client:
            stored = list(client.iter_trials("m1"))  # page by page: the JSON pages are small here too

        df = pd.read_csv(io.StringIO(http.get("/v1/students/m1/trials", params={"format": "csv"}).text))
        assert list(df.columns) == COLUMNS
        assert df["seq"].tolist() == list(range(1, 9)) and df["trial_index"].tolist() == INDEX
        assert [None if pd.isna(v) else v for v in df["session_id"]] == SESSIONS
        assert df["verdict"].tolist() == [t.verdict for t in stored] and set(df["verdict"]) <= set(VERDICTS)
        assert (df["student_id"] == "m1").all()
        # Nulls are empty cells, times ISO 8601, params one quoted JSON text per cell.
        assert pd.isna(df["started_at"][1]) and pd.isna(df["rig_id"][1]) and pd.isna(df["difficulty"]).all()
        assert pd.to_datetime(df["started_at"][0]) == pd.Timestamp("2026-01-05T09:00:00Z")
        assert pd.to_datetime(df["received_at"], utc=True, format="ISO8601").notna().all()
        assert [json.loads(p) for p in df["params"]] == [PARAMS] * 8

        # Started in the middle (and over pages): each session's count goes on from where it stood.
        tail = pd.read_csv(io.StringIO(http.get("/v1/students/m1/trials", params={"format": "csv", "after": 4}).text))
        assert tail["seq"].tolist() == [5, 6, 7, 8] and tail["trial_index"].tolist() == INDEX[4:]

        jsonl = http.get("/v1/students/m1/trials", params={"format": "jsonl"}).text
        lines = [json.loads(x) for x in jsonl.splitlines()]
        assert [x["trial_index"] for x in lines] == INDEX and [x["session_id"] for x in lines] == SESSIONS
        assert lines[1]["started_at"] is None and lines[0]["params"] == PARAMS and list(lines[0]) == COLUMNS


def test_session_id_is_checked_and_part_of_the_trials_body(lab):
    with http_for(lab, new_tenant(lab)) as http:
        create(http, "m1")
        for bad in (5, "", "x" * 129, "a\x00b"):
            r = http.post("/v1/students/m1/trials", json={"trials": [{"trial_id": "a", "level": 1,
                                                                       "outcome": "success", "session_id": bad}]})
            assert r.status_code == 422 and "session_id" in r.text, r.text
        post(http, "m1", [{"trial_id": "a", "level": 1, "outcome": "success", "session_id": "d1"}])
        assert post(http, "m1", [{"trial_id": "a", "level": 1, "outcome": "success", "session_id": "d1"}]
                    )["duplicates"] == 1
        r = http.post("/v1/students/m1/trials", json={"trials": [{"trial_id": "a", "level": 1, "outcome": "success",
                                                                   "session_id": "d2"}]})
        assert r.status_code == 409
        assert http.get("/v1/students/m1/trials").json()["items"][0]["session_id"] == "d1"


def test_a_tenants_export_has_every_student_and_no_other_tenants(lab):
    key, other = new_tenant(lab), new_tenant(lab)
    with http_for(lab, key) as http, http_for(lab, other) as theirs:
        for student in ("m1", "m2"):
            create(http, student)
        create(theirs, "m1")  # the same student id, in another tenant
        post(theirs, "m1", [{"trial_id": "theirs", "level": 1, "outcome": "success", "session_id": "d1"}])
        post(http, "m1", [{"trial_id": "a0", "level": 1, "outcome": "success", "session_id": "d1"}])
        post(http, "m2", [{"trial_id": "b0", "level": 1, "outcome": "failure", "session_id": "d1"},
                          {"trial_id": "b1", "level": 1, "outcome": "success", "session_id": "d1"}])
        post(http, "m1", [{"trial_id": "a1", "level": 1, "outcome": "success", "session_id": "d1"},
                          {"trial_id": "a2", "level": 1, "outcome": "success"}])
        time.sleep(0.01)
        between = datetime.now(UTC)
        time.sleep(0.01)
        post(http, "m2", [{"trial_id": "b2", "level": 1, "outcome": "success", "session_id": "d2"}])

        r = http.get("/v1/trials", params={"format": "csv"})
        assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
        df = pd.read_csv(io.StringIO(r.text))
        assert list(df.columns) == ["cursor", *COLUMNS]
        assert df["trial_id"].tolist() == ["a0", "b0", "b1", "a1", "a2", "b2"]  # in the order stored
        assert df["student_id"].tolist() == ["m1", "m2", "m2", "m1", "m1", "m2"]
        assert df["trial_index"].tolist() == [1, 1, 2, 2, 1, 1]
        assert df["cursor"].is_monotonic_increasing and df["cursor"].is_unique

        def ids(**params) -> list[str]:
            r = http.get("/v1/trials", params=params)
            assert r.status_code == 200, r.text
            return [json.loads(x)["trial_id"] for x in r.text.splitlines()]
        assert ids(since=str(df["cursor"][2])) == ["a1", "a2", "b2"]
        assert ids(since=between.isoformat()) == ["b2"]
        assert ids(since=between.replace(tzinfo=None).isoformat()) == ["b2"]  # no zone: UTC
        assert ids(since="9" * 18) == []
        for bad in ("yesterday", "-1", "1.5", "9" * 19):
            r = http.get("/v1/trials", params={"since": bad})
            assert r.status_code == 422 and "since" in r.text, r.text

        theirs_rows = [json.loads(x) for x in theirs.get("/v1/trials").text.splitlines()]
        assert [(x["student_id"], x["trial_id"]) for x in theirs_rows] == [("m1", "theirs")]

        parquet = http.get("/v1/trials", params={"format": "parquet"})
        assert parquet.status_code == 200
        table = pd.read_parquet(io.BytesIO(parquet.content))
        assert table["trial_id"].tolist() == df["trial_id"].tolist()
        assert table["trial_index"].tolist() == df["trial_index"].tolist()
        assert str(table["received_at"].dtype).startswith("datetime64") and table["started_at"].isna().all()
        assert table["params"].isna().all() and table["session_id"].tolist()[-1] == "d2"
        one = pd.read_parquet(io.BytesIO(http.get("/v1/students/m1/trials", params={"format": "parquet"}).content))
        assert one["trial_id"].tolist() == ["a0", "a1", "a2"] and "cursor" not in one.columns


def test_sessions_are_summarised(lab):
    with http_for(lab, new_tenant(lab)) as http:
        create(http, "m1")
        plan = [("d1", "success"), ("d1", "success"), ("d1", "omission"), ("d2", "failure"), ("d2", "success"),
                ("d2", "success"), (None, "success"), (None, "failure")]
        levels: dict[str | None, list[int]] = {}
        for i, (session, outcome) in enumerate(plan):
            level = http.get("/v1/students/m1/assignment").json()["level"]
            levels.setdefault(session, []).append(level)
            t = {"trial_id": f"t{i}", "level": level, "outcome": outcome}
            if session:
                t["session_id"] = session
            if session == "d1":
                t.update(started_at=f"2026-01-05T09:00:0{i}Z", ended_at=f"2026-01-05T09:00:0{i + 1}Z")
            post(http, "m1", [t])
            if i == 5:  # an override, after a trial of d2
                assert http.post("/v1/students/m1/override", json={"level": 2, "reason": "check"}).status_code == 200
        before = datetime.now(UTC)

        doc = http.get("/v1/students/m1/sessions").json()
        assert doc["count"] == 3
        d1, d2, none = doc["items"]
        assert [s["session_id"] for s in doc["items"]] == ["d1", "d2", None]  # in the order they began
        # decide_every 2 over counted trials (the omission does not count; the override starts a new block):
        # decisions after seq 2, 5 and 8.
        assert {k: d1[k] for k in ("trials", "successes", "failures", "omissions", "aborts", "decisions",
                                   "overrides", "first_seq", "last_seq")} == {
            "trials": 3, "successes": 2, "failures": 0, "omissions": 1, "aborts": 0, "decisions": 1,
            "overrides": 0, "first_seq": 1, "last_seq": 3}
        assert (d2["trials"], d2["successes"], d2["failures"], d2["decisions"], d2["overrides"]) == (3, 2, 1, 1, 1)
        assert (none["trials"], none["successes"], none["failures"], none["decisions"]) == (2, 1, 1, 1)
        assert (none["first_seq"], none["last_seq"]) == (7, 8)
        for summary in doc["items"]:
            assert (summary["level_min"], summary["level_max"]) == (min(levels[summary["session_id"]]),
                                                                   max(levels[summary["session_id"]]))
        assert (d1["first_trial_at"], d1["last_trial_at"]) == ("2026-01-05T09:00:00Z", "2026-01-05T09:00:03Z")
        assert datetime.fromisoformat(d2["first_trial_at"]) <= datetime.fromisoformat(d2["last_trial_at"]) <= before

        df = pd.read_csv(io.StringIO(http.get("/v1/students/m1/sessions", params={"format": "csv"}).text))
        assert df["trials"].tolist() == [3, 3, 2] and pd.isna(df["session_id"][2])
        assert pd.to_datetime(df["first_trial_at"], utc=True, format="ISO8601").notna().all()
        assert http.get("/v1/students/nobody/sessions").status_code == 404


def test_session_summaries_count_the_counted_off_level_decrements_and_rigs(lab):
    with http_for(lab, new_tenant(lab)) as http:
        create(http, "m1")
        assert http.post("/v1/students/m1/override", json={"level": 3, "reason": "start high"}).status_code == 200
        sent = []
        for i, (session, outcome, rig) in enumerate([("a", "failure", "r1"), ("a", "failure", "r1"),
                                                     ("a", "failure", "r1"), ("a", "failure", "r1"),
                                                     ("b", "success", "r2"), ("b", "success", "r1"),
                                                     ("b", "success", None), (None, "failure", None)]):
            level = http.get("/v1/students/m1/assignment").json()["level"]
            t = {"trial_id": f"t{i}", "level": 4 if i == 6 else level, "outcome": outcome}  # t6: off-level
            t.update({k: v for k, v in (("session_id", session), ("rig_id", rig)) if v})
            sent.append(t)
            post(http, "m1", [t])
        trials, decisions = ([json.loads(line) for line in http.get(f"/v1/students/m1/{what}",
                                                                    params={"format": "jsonl"}).text.splitlines()]
                             for what in ("trials", "decisions"))
        assert len(trials) == len(sent)
        doc = http.get("/v1/students/m1/sessions").json()
        assert [s["session_id"] for s in doc["items"]] == ["a", "b", None]
        for summary in doc["items"]:
            mine = [t for t in trials if t["session_id"] == summary["session_id"]]
            seqs = {t["seq"] for t in mine}
            counted = [t for t in mine if t["verdict"] == "counted"]
            assert summary["counted"] == len(counted)
            assert summary["success_rate"] == (sum(t["outcome"] == "success" for t in counted) / len(counted)
                                               if counted else None)
            assert summary["off_level"] == sum(t["verdict"] == "off_level" for t in mine)
            assert summary["decrements"] == sum(d["action"] == "decrement" and d["trial_count"] in seqs
                                                for d in decisions)
            assert summary["decrements"] <= summary["decisions"]
        a, b, none = doc["items"]
        assert a["decrements"] >= 1 and a["success_rate"] == 0.0 and a["rigs"] == ["r1"]
        assert b["off_level"] == 1 and b["counted"] == 2 and b["rigs"] == ["r1", "r2"]
        assert none["rigs"] == [] and none["off_level"] == 0

        df = pd.read_csv(io.StringIO(http.get("/v1/students/m1/sessions", params={"format": "csv"}).text))
        for column in ("counted", "success_rate", "off_level", "decrements", "rigs"):
            assert column in df.columns, column
        assert df["off_level"].tolist() == [0, 1, 0] and json.loads(df["rigs"][1]) == ["r1", "r2"]
        assert df["decrements"].tolist() == [a["decrements"], b["decrements"], none["decrements"]]


def test_parquet_without_pyarrow_is_a_clear_422(tmp_path):
    shadow = tmp_path / "pyarrow"
    shadow.mkdir()
    (shadow / "__init__.py").write_text("raise ImportError('No module named pyarrow')\n")
    path = os.pathsep.join(p for p in (str(tmp_path), os.environ.get("PYTHONPATH", "")) if p)
    with local_server(env={"PYTHONPATH": path}) as s, TeachdClient(s.url, s.key) as client:
        client.put_student("m1", 3, "adaptive")
        client.post_trials("m1", [Trial(trial_id="a", level=1, outcome="success", session_id="d1")])
        with http_for(s, s.key) as http:
            for url in ("/v1/trials", "/v1/students/m1/trials"):
                r = http.get(url, params={"format": "parquet"})
                assert r.status_code == 422 and "pyarrow" in r.json()["detail"], r.text
            assert "d1" in http.get("/v1/trials", params={"format": "csv"}).text
