"""``server.api.hot.HotTrials`` answers exactly as the FastAPI route it stands in front of.

The app runs in-process (Starlette's TestClient) on each backend. The inner
FastAPI app is wrapped with a counter, so each test knows which of the two
served a request: ``Content-Type: application/json`` takes the hot path, and
``application/vnd.teachd+json`` (which FastAPI parses as JSON too) makes the
very same request take FastAPI's route, for comparison.
"""

from __future__ import annotations

import json
import warnings

import pytest

with warnings.catch_warnings():  # Starlette 1.x would rather its TestClient ran on httpx2; httpx still works
    warnings.simplefilter("ignore", UserWarning)  # StarletteDeprecationWarning is a UserWarning
    from starlette.testclient import TestClient

from server.api.app import create_app
from server.config import Settings
from server.store import Store, Unavailable
from tests.store.backends import BACKENDS, database_url

HOT = {"content-type": "application/json"}
VIA_FASTAPI = {"content-type": "application/vnd.teachd+json"}
STUDENT = {"curriculum": {"kind": "discrete", "levels": 4}, "teacher": {"name": "adaptive"}, "seed": 5}


class Daemon:
    def __init__(self, client: TestClient, key: str, store: Store):
        self.client, self.key, self.store = client, key, store
        self.via_fastapi: list[str] = []  # paths of the requests the FastAPI app served

    def headers(self, extra: dict[str, str]) -> dict[str, str]:
        return {"Authorization": f"Bearer {self.key}", **extra}

    def put(self, sid: str, body=STUDENT):
        r = self.client.put(f"/v1/students/{sid}", json=body, headers=self.headers({}))
        assert r.status_code in (200, 201), r.text
        return r

    def post(self, sid: str, body, via=HOT, path_suffix: str = ""):
        content = body if isinstance(body, bytes) else json.dumps(body).encode()
        return self.client.post(f"/v1/students/{sid}/trials{path_suffix}", content=content,
                                headers=self.headers(via))

    def traced(self, method, *args, **kwargs):
        """``method(*args, **kwargs)`` and whether the FastAPI app (not the hot path) served it."""
        before = len(self.via_fastapi)
        result = method(*args, **kwargs)
        return result, len(self.via_fastapi) > before


def trace_fastapi(app) -> list[str]:
    """The paths of the HTTP requests that the FastAPI app (not the hot path) serves from now on."""
    served: list[str] = []
    inner = app._hot.app

    async def counting(scope, receive, send):
        if scope["type"] == "http":
            served.append(scope["path"])
        await inner(scope, receive, send)
    app._hot.app = counting
    return served


def _start(url: str, tmp_settings: dict):
    store = Store(url)
    store.migrate()
    key = store.create_key("lab").key
    app = create_app(Settings(db_url=url, **tmp_settings), store=store)
    return store, key, app


@pytest.fixture(params=BACKENDS)
def daemon(request, tmp_path):
    with database_url(request.param, tmp_path) as url:
        store, key, app = _start(url, {})
        with TestClient(app) as client:
            d = Daemon(client, key, store)
            d.via_fastapi = trace_fastapi(app)
            d.put("warm-up")  # the key is verified once (by FastAPI) and cached from then on
            yield d
        store.close()


def _without_times(doc: dict) -> dict:
    return {**doc, "decisions": [{k: v for k, v in d.items() if k != "created_at"} for d in doc["decisions"]]}


def test_answers_and_transcripts_equal_the_fastapi_route(daemon):
    """Two students with one config get the same trials: one by the hot path, one by FastAPI's route."""
    daemon.put("hot")
    daemon.put("slow")
    levels = {"hot": 1, "slow": 1}
    for n in range(24):
        outcome = "success" if (n * 7) % 10 < 8 else "failure"
        answers = {}
        for sid, via in (("hot", HOT), ("slow", VIA_FASTAPI)):
            body = {"trials": [{"trial_id": f"t{n}", "level": levels[sid], "outcome": outcome,
                                "response_time_s": 0.5, "rig_id": "rig-1", "params": {"n": n}}]}
            r, took_fastapi = daemon.traced(daemon.post, sid, body, via)
            assert took_fastapi == (via is VIA_FASTAPI)
            answers[sid] = r
            assert r.status_code == 200 and r.headers["content-type"] == "application/json"
            assert int(r.headers["content-length"]) == len(r.content)
            levels[sid] = r.json()["assignment"]["level"]
        assert _without_times(answers["hot"].json()) == _without_times(answers["slow"].json())
    assert levels["hot"] > 1, "the student should have been moved up at least once"
    # A repeat is acknowledged by the hot path, not applied again.
    repeat = daemon.post("hot", {"trials": [{"trial_id": "t0", "level": 1, "outcome": "success",
                                             "response_time_s": 0.5, "rig_id": "rig-1", "params": {"n": 0}}]})
    assert repeat.json()["accepted"] == 0 and repeat.json()["duplicates"] == 1
    transcripts = {}
    for sid in ("hot", "slow"):
        items = daemon.client.get(f"/v1/students/{sid}/trials", headers=daemon.headers({})).json()["items"]
        transcripts[sid] = [{k: v for k, v in t.items() if k != "received_at"} for t in items]
    assert len(transcripts["hot"]) == 24 and transcripts["hot"] == transcripts["slow"]


@pytest.mark.parametrize("case", ["unknown-student", "trial-id-reused", "level-out-of-range", "archived"])
def test_store_refusals_equal_the_fastapi_route(daemon, case):
    sid = f"r-{case}"
    daemon.put(sid)
    trial = {"trial_id": "a", "level": 1, "outcome": "success"}
    if case == "unknown-student":
        sid, body = "nobody", {"trials": [trial]}
    elif case == "trial-id-reused":
        assert daemon.post(sid, {"trials": [trial]}).status_code == 200
        body = {"trials": [{**trial, "outcome": "failure"}]}
    elif case == "level-out-of-range":
        body = {"trials": [{**trial, "level": 9}]}
    else:
        assert daemon.client.delete(f"/v1/students/{sid}", headers=daemon.headers({})).status_code == 200
        body = {"trials": [trial]}
    hot, took = daemon.traced(daemon.post, sid, body, HOT)
    assert not took
    slow, took = daemon.traced(daemon.post, sid, body, VIA_FASTAPI)
    assert took
    assert hot.status_code == slow.status_code and hot.status_code in (404, 409, 422)
    assert hot.headers["content-type"] == slow.headers["content-type"] == "application/problem+json"
    assert hot.json() == slow.json()


@pytest.mark.parametrize("case,status", [
    ("malformed-json", 422), ("schema", 422), ("query", 422), ("unknown-key", 401), ("no-key", 401),
    ("too-large", 413), ("bad-student-id", 422), ("not-json", 422)])
def test_anything_unusual_is_fastapis_to_answer(daemon, case, status):
    daemon.put("u")
    trial = {"trials": [{"trial_id": "a", "level": 1, "outcome": "success"}]}
    headers = daemon.headers(HOT)
    path = "/v1/students/u/trials"
    content = json.dumps(trial).encode()
    if case == "malformed-json":
        content = b'{"trials": ['
    elif case == "schema":
        content = json.dumps({"trials": [{"trial_id": "a", "level": 1, "outcome": "maybe"}]}).encode()
    elif case == "query":
        path += "?limt=5"
    elif case == "unknown-key":
        headers["Authorization"] = "Bearer tdk_000000000000_nope"
    elif case == "no-key":
        del headers["Authorization"]
    elif case == "too-large":
        content = json.dumps({"trials": [{"trial_id": "a", "level": 1, "outcome": "success",
                                          "params": {"pad": "x" * 1_100_000}}]}).encode()
    elif case == "bad-student-id":
        path = "/v1/students/-u/trials"
    elif case == "not-json":
        headers["content-type"] = "text/plain"
    r, took = daemon.traced(daemon.client.post, path, content=content, headers=headers)
    assert took
    assert r.status_code == status, r.text
    assert r.headers["content-type"] == "application/problem+json"
    # Nothing was written by any of them.
    assert daemon.client.get("/v1/students/u", headers=daemon.headers({})).json()["trial_count"] == 0


def test_unavailable_is_503_with_retry_after(daemon, monkeypatch):
    daemon.put("busy")

    async def unavailable(tx):
        raise Unavailable("the database is busy or unreachable; nothing was written: retry shortly")
    monkeypatch.setattr(daemon.store, "write_async", unavailable)
    r = daemon.post("busy", {"trials": [{"trial_id": "a", "level": 1, "outcome": "success"}]})
    assert r.status_code == 503 and r.headers["retry-after"] == "1" and r.json()["code"] == "database-unavailable"


def test_a_bug_is_a_logged_500_problem(daemon, monkeypatch, caplog):
    daemon.put("bug")

    def broken(*args, **kwargs):
        raise RuntimeError("boom")
    monkeypatch.setattr(daemon.store, "post_trials_tx", broken)
    r = daemon.post("bug", {"trials": [{"trial_id": "a", "level": 1, "outcome": "success"}]})
    assert r.status_code == 500 and r.json()["code"] == "internal-error"
    assert any(rec.exc_info and "boom" in str(rec.exc_info[1]) for rec in caplog.records)


def test_hot_posts_are_counted_in_metrics_under_the_route(daemon):
    daemon.put("m")

    def count() -> float:
        text = daemon.client.get("/metrics").text
        line = next((ln for ln in text.splitlines() if ln.startswith("teachd_http_requests_total{") and
                     'route="/v1/students/{student_id}/trials"' in ln and 'status="200"' in ln
                     and 'method="POST"' in ln), None)
        return float(line.rsplit(" ", 1)[1]) if line else 0.0
    before = count()
    for n in range(5):
        assert daemon.post("m", {"trials": [{"trial_id": f"m{n}", "level": 1, "outcome": "success"}]}).status_code \
            == 200
    assert count() - before == 5


@pytest.mark.parametrize("backend", BACKENDS)
def test_without_a_key_cache_each_post_checks_its_key(backend, tmp_path):
    """key_cache_s=0: the hot path looks the key up every time, so a revoked key is refused at once."""
    with database_url(backend, tmp_path) as url:
        store, key, app = _start(url, {"key_cache_s": 0})
        try:
            with TestClient(app) as client:
                auth = {"Authorization": f"Bearer {key}"}
                assert client.put("/v1/students/k", json=STUDENT, headers=auth).status_code == 201
                served = trace_fastapi(app)
                r = client.post("/v1/students/k/trials", json={"trials": [{"trial_id": "a", "level": 1,
                                                                            "outcome": "success"}]}, headers=auth)
                assert r.status_code == 200 and served == []
                store.revoke_key(key.split("_")[1])
                r = client.post("/v1/students/k/trials", json={"trials": [{"trial_id": "b", "level": 1,
                                                                            "outcome": "success"}]}, headers=auth)
                assert r.status_code == 401 and served == ["/v1/students/k/trials"]
                assert client.get("/v1/students/k", headers={"Authorization": f"Bearer {store.create_key('lab').key}"}
                                  ).json()["trial_count"] == 1
        finally:
            store.close()


@pytest.mark.parametrize("backend", BACKENDS)
def test_concurrent_lookups_of_one_key_share_one_query(backend, tmp_path, monkeypatch):
    """When a key's cache entry expires under load, the requests holding it cost one query, not one each."""
    import asyncio
    import threading
    import time

    from server.api.auth import Authenticator

    with database_url(backend, tmp_path) as url:
        store = Store(url)
        store.migrate()
        try:
            key = store.create_key("lab").key
            calls = []
            real = store.authenticate

            def slow_authenticate(k):
                calls.append(threading.get_ident())
                time.sleep(0.05)  # every request below arrives while the first query runs
                return real(k)
            monkeypatch.setattr(store, "authenticate", slow_authenticate)
            auth = Authenticator(store, ttl_s=5)

            async def herd():
                return await asyncio.gather(*[auth.principal(key) for _ in range(32)],
                                            auth.principal("tdk_000000000000_nope"))
            *found, unknown = asyncio.run(herd())
            assert len(calls) == 2  # one for the valid key, one for the unknown one
            assert unknown is None and all(p is not None and p.tenant == "lab" for p in found)
            assert auth.cached(key) == found[0]
        finally:
            store.close()


@pytest.mark.parametrize("backend", BACKENDS)
def test_dev_mode_takes_the_hot_path(backend, tmp_path):
    with database_url(backend, tmp_path) as url:
        store = Store(url)
        store.migrate()
        app = create_app(Settings(db_url=url, dev=True), store=store)
        try:
            with TestClient(app) as client:
                assert client.put("/v1/students/d", json=STUDENT).status_code == 201
                served = trace_fastapi(app)
                r = client.post("/v1/students/d/trials", json={"trials": [{"trial_id": "a", "level": 1,
                                                                            "outcome": "success"}]})
                assert r.status_code == 200 and r.json()["accepted"] == 1 and served == []
        finally:
            store.close()


def test_startup_objects_are_frozen_out_of_the_collector(daemon):
    """A full collection over the ~150,000 objects of startup paused every request for ~75 ms."""
    import gc
    assert gc.get_freeze_count() > 10_000


def test_a_block_end_decides_now_and_its_retry_decides_nothing(daemon):
    """``block_end`` through the hot path: the decision comes at once, with its reason; a retry is a repeat."""
    daemon.put("b")  # decide_every 3
    body = {"trials": [{"trial_id": "a", "level": 1, "outcome": "success"},
                       {"trial_id": "b", "level": 1, "outcome": "success"}], "block_end": True}
    r, took_fastapi = daemon.traced(daemon.post, "b", body)
    assert r.status_code == 200 and not took_fastapi
    doc = r.json()
    assert [(d["trial_count"], d["reason"]) for d in doc["decisions"]] == [(2, "block end")]
    again = daemon.post("b", body).json()
    assert (again["accepted"], again["duplicates"], again["decisions"]) == (0, 2, [])
    decisions = daemon.client.get("/v1/students/b/decisions", headers=daemon.headers({})).json()["items"]
    assert [d["reason"] for d in decisions] == [None, "block end"]


def test_a_block_end_alone_decides_on_what_is_pending_once_per_id(daemon):
    daemon.put("e")
    assert daemon.post("e", {"trials": [{"trial_id": "a", "level": 1, "outcome": "success"}]}).json()["decisions"] \
        == []

    def end(block_end_id):
        r = daemon.client.post("/v1/students/e/block-end", json={"block_end_id": block_end_id},
                               headers=daemon.headers({}))
        assert r.status_code == 200, r.text
        return r.json()
    first = end("rollout-1")
    assert (first["seq"], first["reason"], first["trial_count"]) == (1, "block end", 1)
    assert end("rollout-1") == first  # a retry: applied once
    assert end("rollout-2") == first  # nothing pending: nothing changes
    decisions = daemon.client.get("/v1/students/e/decisions", headers=daemon.headers({})).json()["items"]
    assert [d["reason"] for d in decisions] == [None, "block end"]
    report = daemon.store.replay(daemon.store.ensure_tenant("lab"), "e")
    assert report.ok, report.mismatches
    missing = daemon.client.post("/v1/students/nobody/block-end", json={}, headers=daemon.headers({}))
    assert missing.status_code == 404
