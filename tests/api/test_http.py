"""The HTTP contract beyond Must show 1: problems, limits, exports, health, CLI refusals."""

from __future__ import annotations

import csv
import io
import json
import subprocess
import uuid

import httpx

from clients.http import Trial
from clients.testing import local_server, teachd_command

PROBLEM = "application/problem+json"
BODY = {"curriculum": {"kind": "discrete", "levels": 4}, "teacher": {"name": "adaptive"}, "seed": 3}


#: The timeout of the ``http`` fixture (tests/api/conftest.py).
HTTP_TIMEOUT_S = 10


def sid() -> str:
    return f"h-{uuid.uuid4().hex[:8]}"


def problem(r: httpx.Response, status: int, code: str | None = None) -> dict:
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith(PROBLEM)
    doc = r.json()
    assert doc["status"] == status and doc["detail"] and doc["type"].startswith("/problems/")
    if code:
        assert doc["code"] == code
    return doc


def test_missing_or_bad_key_is_401(server):
    assert problem(httpx.get(f"{server.url}/v1/students"), 401, "missing-key")
    r = httpx.get(f"{server.url}/v1/students", headers={"Authorization": "Bearer tdk_000000000000_nope"})
    assert problem(r, 401, "invalid-key") and r.headers["www-authenticate"] == "Bearer"


def test_put_student_201_then_200_then_409(http):
    s = sid()
    assert http.put(f"/v1/students/{s}", json=BODY).status_code == 201
    again = http.put(f"/v1/students/{s}", json=BODY)
    assert again.status_code == 200 and again.json()["version"] == 1
    assert "seed" in problem(http.put(f"/v1/students/{s}", json={**BODY, "seed": 4}), 409, "student-exists")["detail"]


def test_validation_errors_name_the_field_and_write_nothing(http):
    s = sid()
    http.put(f"/v1/students/{s}", json=BODY)
    doc = problem(http.post(f"/v1/students/{s}/trials", json={"trials": [{"trial_id": "a", "level": 1,
                                                                            "outcome": "maybe"}]}), 422)
    assert "body.trials.0.outcome" in doc["detail"] and doc["errors"][0]["loc"][-1] == "outcome"
    doc = problem(http.post(f"/v1/students/{s}/trials", json={"trials": [{"trial_id": "a", "level": 9,
                                                                            "outcome": "success"}]}), 422)
    assert "trials[0].level: 9" in doc["detail"]
    doc = problem(http.put(f"/v1/students/{sid()}", json={**BODY, "teacher": {"name": "adaptive",
                                                                               "params": {"splits": [1]}}}), 422)
    assert "teacher.params" in doc["detail"]
    problem(http.post(f"/v1/students/{s}/trials", content=b"{not json", headers={"content-type":
                                                                                   "application/json"}), 422)
    problem(http.post(f"/v1/students/{s}/trials", json={"trials": [{"trial_id": "a", "level": 1,
                                                                     "outcome": "success", "extra": 1}]}), 422)
    problem(http.post(f"/v1/students/{s}/trials", json={"trials": []}), 422)
    problem(http.get("/v1/students/bad%20id"), 422)
    assert http.get(f"/v1/students/{s}").json()["trial_count"] == 0


def test_a_reused_trial_id_with_another_body_is_409_and_the_batch_writes_nothing(http):
    s = sid()
    http.put(f"/v1/students/{s}", json=BODY)
    http.post(f"/v1/students/{s}/trials", json={"trials": [{"trial_id": "a", "level": 1, "outcome": "success"}]})
    r = http.post(f"/v1/students/{s}/trials", json={"trials": [{"trial_id": "b", "level": 1, "outcome": "success"},
                                                                {"trial_id": "a", "level": 1, "outcome": "failure"}]})
    assert "'a'" in problem(r, 409, "trial-id-reused")["detail"]
    assert http.get(f"/v1/students/{s}").json()["trial_count"] == 1


def test_unknown_student_and_route_are_404(http):
    assert "PUT /v1/students/nobody" in problem(http.get("/v1/students/nobody/assignment"), 404, "not-found")["detail"]
    problem(http.get("/v2/nothing"), 404)


def test_a_client_gone_mid_body_writes_nothing_and_the_server_goes_on(server, http):
    """A rig that dies while sending a trial (its key is cached, so the body is read at once)."""
    import socket
    from urllib.parse import urlsplit

    s = sid()
    http.put(f"/v1/students/{s}", json=BODY)
    assert http.post(f"/v1/students/{s}/trials", json={"trials": [{"trial_id": "warm", "level": 1,
                                                                    "outcome": "success"}]}).status_code == 200
    body = json.dumps({"trials": [{"trial_id": "cut", "level": 1, "outcome": "success"}]}).encode()
    u = urlsplit(server.url)
    for sent in (0, len(body) // 2, len(body) - 1):
        with socket.create_connection((u.hostname, u.port), timeout=5) as sock:
            sock.sendall(f"POST /v1/students/{s}/trials HTTP/1.1\r\nHost: {u.netloc}\r\n"
                         f"Authorization: Bearer {server.key}\r\nContent-Type: application/json\r\n"
                         f"Content-Length: {len(body)}\r\n\r\n".encode() + body[:sent])
    ids = [t["trial_id"] for t in http.get(f"/v1/students/{s}/trials").json()["items"]]
    assert ids == ["warm"]
    again = http.post(f"/v1/students/{s}/trials", content=body, headers={"content-type": "application/json"})
    assert again.status_code == 200 and again.json()["accepted"] == 1


def test_bodies_over_the_limit_are_413(http):
    s = sid()
    http.put(f"/v1/students/{s}", json=BODY)
    big = {"trials": [{"trial_id": f"t{i}", "level": 1, "outcome": "success", "params": {"pad": "x" * 2000}}
                      for i in range(600)]}
    problem(http.post(f"/v1/students/{s}/trials", json=big), 413, "body-too-large")
    too_many = {"trials": [{"trial_id": f"t{i}", "level": 1, "outcome": "success"} for i in range(1001)]}
    problem(http.post(f"/v1/students/{s}/trials", json=too_many), 422)
    assert http.get(f"/v1/students/{s}").json()["trial_count"] == 0


def test_non_json_values_are_refused(http):
    s = sid()
    r = http.put(f"/v1/students/{s}", content=b'{"curriculum": {"kind": "discrete", "levels": 3}, '
                 b'"teacher": {"name": "adaptive"}, "metadata": {"x": NaN}}', headers={"content-type":
                                                                                      "application/json"})
    problem(r, 422)
    r = http.put(f"/v1/students/{s}", content=b'{"curriculum": {"kind": "discrete", "levels": 3}, '
                 b'"teacher": {"name": "adaptive"}, "metadata": {"x": "\\ud800"}}', headers={"content-type":
                                                                                            "application/json"})
    problem(r, 422)


def test_exports_stream_every_row(client):
    s = sid()
    client.put_student(s, 4, "adaptive", decide_every=1)
    for i in range(7):  # one post each: a decision after each (trials posted together are one block)
        client.post_trials(s, [Trial(trial_id=f"t{i}", level=1, outcome="success", params={"i": i})])
    lines = client.export(s, "trials", "jsonl").splitlines()
    assert [json.loads(x)["trial_id"] for x in lines] == [f"t{i}" for i in range(7)]
    rows = list(csv.DictReader(io.StringIO(client.export(s, "decisions", "csv"))))
    assert [int(r["seq"]) for r in rows] == list(range(8)) and json.loads(rows[1]["estimate"])["success"] > 0


def test_pagination_is_oldest_first(client):
    s = sid()
    client.put_student(s, 4, "adaptive")
    client.post_trials(s, [Trial(trial_id=f"t{i}", level=1, outcome="failure") for i in range(5)])
    page = client.list_trials(s, limit=2)
    assert [t.seq for t in page.items] == [1, 2] and page.next_after == 2 and page.count == 5
    assert [t.seq for t in client.list_trials(s, after=4, limit=2).items] == [5]


def test_health_and_metrics(server, http):
    assert httpx.get(f"{server.url}/livez").json() == {"status": "alive"}
    ready = httpx.get(f"{server.url}/readyz").json()
    assert ready["status"] == "ready" and ready["schema_revision"]
    metrics = httpx.get(f"{server.url}/metrics").text
    assert "teachd_http_requests_total" in metrics and "teachd_trials_total" in metrics


def test_teachers_lists_every_teacher_and_estimator(client):
    from tests.store.helpers import teacher_names

    catalogue = client.teachers()
    names = {t["name"] for t in catalogue["teachers"]}
    assert set(teacher_names()) <= names
    adaptive = next(t for t in catalogue["teachers"] if t["name"] == "adaptive")
    assert adaptive["defaults"]["splits"] == [0.8, 0.0] and adaptive["estimator"] == "ema"
    assert {e["name"] for e in catalogue["estimators"]} >= {"ema", "beta", "particle"}
    # A recommendation per curriculum kind, naming a teacher of that kind that says when to use it.
    by_name = {t["name"]: t for t in catalogue["teachers"]}
    assert set(catalogue["recommended"]) == {"discrete", "continuous"}
    for kind, name in catalogue["recommended"].items():
        assert by_name[name]["curriculum"] == kind and by_name[name]["use_when"]


def test_the_plugin_fixtures_work(teachd_client):
    student = teachd_client.put_student("plugin", 3, "incremental")
    assert student.assignment.level == 1 and teachd_client.ready()


def _teachd(*args, timeout=120):
    return subprocess.run([*teachd_command(), *args], capture_output=True, text=True, timeout=timeout, check=False)


def test_serve_refuses_a_database_it_cannot_serve_and_says_what_to_do(tmp_path):
    import sqlite3

    unmigrated = tmp_path / "unmigrated.db"  # not empty, not ours: serve must not touch it
    with sqlite3.connect(unmigrated) as conn:
        conn.execute("CREATE TABLE something_else (x)")
    done = _teachd("serve", "--db", f"sqlite:///{unmigrated}", "--port", "0")
    assert done.returncode == 2 and "run `teachd migrate --db" in done.stderr, done.stderr
    newer = tmp_path / "newer.db"
    assert _teachd("migrate", "--create", "--db", f"sqlite:///{newer}").returncode == 0
    with sqlite3.connect(newer) as conn:
        conn.execute("UPDATE alembic_version SET version_num = 'ffff'")
    done = _teachd("serve", "--db", f"sqlite:///{newer}", "--port", "0")
    assert done.returncode == 2 and "newer than this teachd" in done.stderr, done.stderr


def test_dev_mode_is_loopback_only():
    done = _teachd("serve", "--dev", "--host", "0.0.0.0", "--db", "sqlite:////tmp/never-created.db")
    assert done.returncode == 2 and "loopback" in done.stderr


def test_dev_mode_serves_without_keys_and_says_so():
    with local_server(dev=True) as server:
        r = httpx.put(f"{server.url}/v1/students/d1", json=BODY)
        assert r.status_code == 201
        assert "NO AUTHENTICATION" in server.log_tail(200)
