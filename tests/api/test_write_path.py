"""The write path: one trial route in the normal stack, decisions off the lock, pending decisions, budgets.

The app runs in-process (Starlette's TestClient) on each backend.
"""

from __future__ import annotations

import threading
import time
import warnings
from contextlib import contextmanager

import pytest

with warnings.catch_warnings():  # Starlette 1.x would rather its TestClient ran on httpx2; httpx still works
    warnings.simplefilter("ignore", UserWarning)  # StarletteDeprecationWarning is a UserWarning
    from starlette.testclient import TestClient

from server.api.app import create_app
from server.config import Settings
from server.service import SyncTeaching
from server.store import NewTrial, Store, Unavailable
from server.teaching.engine import Engine
from tests.store.backends import BACKENDS, database_url
from tests.store.test_contract import config

STUDENT = {"curriculum": {"kind": "discrete", "levels": 4}, "teacher": {"name": "adaptive"}, "seed": 5}


class Daemon:
    def __init__(self, client: TestClient, key: str, store: Store, app):
        self.client, self.key, self.store, self.app = client, key, store, app

    def headers(self, extra: dict[str, str] | None = None) -> dict[str, str]:
        return {"Authorization": f"Bearer {self.key}", **(extra or {})}

    def put(self, sid: str, body=STUDENT):
        r = self.client.put(f"/v1/students/{sid}", json=body, headers=self.headers())
        assert r.status_code in (200, 201), r.text
        return r

    def post(self, sid: str, body):
        return self.client.post(f"/v1/students/{sid}/trials", json=body, headers=self.headers())

    def get(self, path: str):
        r = self.client.get(path, headers=self.headers())
        assert r.status_code == 200, r.text
        return r.json()


def _start(url: str, settings: dict):
    store = Store(url)
    store.migrate()
    key = store.create_key("lab").key
    app = create_app(Settings(db_url=url, **settings), store=store)
    return store, key, app


@pytest.fixture(params=BACKENDS)
def daemon(request, tmp_path):
    settings = getattr(request, "param_settings", {})
    with database_url(request.param, tmp_path) as url:
        store, key, app = _start(url, settings)
        # A bug is answered 500, as in production; the client is on loopback, as /metrics wants.
        with TestClient(app, raise_server_exceptions=False, client=("127.0.0.1", 50000)) as client:
            yield Daemon(client, key, store, app)
        store.close()


def trial(tid: str, level: int = 1, outcome: str = "success") -> dict:
    return {"trial_id": tid, "level": level, "outcome": outcome}


# -- one route, one stack ------------------------------------------------------------------
@pytest.mark.parametrize("backend", BACKENDS)
def test_a_middleware_added_to_the_app_sees_every_trial_post(backend, tmp_path):
    """There is no path around the middleware stack: what a later middleware (scopes, rate limits, audit)
    checks, it checks on the busiest route too."""
    with database_url(backend, tmp_path) as url:
        store, key, app = _start(url, {})
        seen: list[tuple[str, str]] = []

        class Audit:
            def __init__(self, inner):
                self.inner = inner

            async def __call__(self, scope, receive, send):
                if scope["type"] == "http":
                    seen.append((scope["method"], scope["path"]))
                await self.inner(scope, receive, send)
        app.add_middleware(Audit)
        try:
            with TestClient(app) as client:
                auth = {"Authorization": f"Bearer {key}"}
                assert client.put("/v1/students/a", json=STUDENT, headers=auth).status_code == 201
                r = client.post("/v1/students/a/trials", json={"trials": [trial("t1")]}, headers=auth)
                assert r.status_code == 200 and r.json()["accepted"] == 1
                assert ("POST", "/v1/students/a/trials") in seen
        finally:
            store.close()


def test_the_trial_post_refuses_as_every_route_does(daemon):
    daemon.put("u")
    missing = daemon.client.post("/v1/students/u/trials", json={"trials": [trial("a")]})
    assert missing.status_code == 401 and missing.json()["code"] == "missing-key"
    bad = daemon.client.post("/v1/students/u/trials", json={"trials": [trial("a")]},
                             headers={"Authorization": "Bearer tdk_000000000000_nope"})
    assert bad.status_code == 401 and bad.json()["code"] == "invalid-key"
    invalid = daemon.post("u", {"trials": [{"trial_id": "a", "level": 1, "outcome": "maybe"}]})
    assert invalid.status_code == 422 and invalid.json()["errors"][0]["loc"][:3] == ["body", "trials", "0"]
    broken = daemon.client.post("/v1/students/u/trials", content=b"{not json",
                                headers={**daemon.headers(), "content-type": "application/json"})
    assert broken.status_code == 422 and broken.headers["content-type"] == "application/problem+json"
    query = daemon.client.post("/v1/students/u/trials?x=1", json={"trials": [trial("a")]}, headers=daemon.headers())
    assert query.status_code == 422 and "unknown query parameter" in query.json()["detail"]
    assert daemon.get("/v1/students/u")["trial_count"] == 0  # nothing was written by any of them


def test_unavailable_is_503_with_retry_after(daemon, monkeypatch):
    daemon.put("busy")

    async def unavailable(*args):
        raise Unavailable("the database is busy or unreachable; nothing was written: retry shortly")
    monkeypatch.setattr(daemon.store, "append_commit", unavailable)
    r = daemon.post("busy", {"trials": [trial("a")]})
    assert r.status_code == 503 and r.headers["retry-after"] == "1" and r.json()["code"] == "database-unavailable"


def test_a_bug_is_a_logged_500_problem(daemon, monkeypatch, caplog):
    daemon.put("bug")

    def broken(*args, **kwargs):
        raise RuntimeError("boom")
    monkeypatch.setattr(daemon.store, "append_commit", broken)
    r = daemon.post("bug", {"trials": [trial("a")]})
    assert r.status_code == 500 and r.json()["code"] == "internal-error"
    assert any(rec.exc_info and "boom" in str(rec.exc_info[1]) for rec in caplog.records)


def test_trial_posts_are_counted_in_metrics_under_the_route(daemon):
    daemon.put("m")

    def count() -> float:
        text = daemon.client.get("/metrics").text
        line = next((ln for ln in text.splitlines() if ln.startswith("teachd_http_requests_total{") and
                     'route="/v1/students/{student_id}/trials"' in ln and 'status="200"' in ln
                     and 'method="POST"' in ln), None)
        return float(line.rsplit(" ", 1)[1]) if line else 0.0
    before = count()
    for n in range(5):
        assert daemon.post("m", {"trials": [trial(f"m{n}")]}).status_code == 200
    assert count() - before == 5


@pytest.mark.parametrize("backend", BACKENDS)
def test_without_a_key_cache_a_revoked_key_is_refused_at_once(backend, tmp_path):
    with database_url(backend, tmp_path) as url:
        store, key, app = _start(url, {"key_cache_s": 0})
        try:
            with TestClient(app) as client:
                auth = {"Authorization": f"Bearer {key}"}
                assert client.put("/v1/students/k", json=STUDENT, headers=auth).status_code == 201
                assert client.post("/v1/students/k/trials", json={"trials": [trial("a")]}, headers=auth
                                   ).status_code == 200
                store.revoke_key(key.split("_")[1])
                assert client.post("/v1/students/k/trials", json={"trials": [trial("b")]}, headers=auth
                                   ).status_code == 401
                other = {"Authorization": f"Bearer {store.create_key('lab').key}"}
                assert client.get("/v1/students/k", headers=other).json()["trial_count"] == 1
        finally:
            store.close()


@pytest.mark.parametrize("backend", BACKENDS)
def test_concurrent_lookups_of_one_key_share_one_query(backend, tmp_path, monkeypatch):
    """When a key's cache entry expires under load, the requests holding it cost one query, not one each."""
    import asyncio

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
def test_dev_mode_needs_no_key(backend, tmp_path):
    with database_url(backend, tmp_path) as url:
        store = Store(url)
        store.migrate()
        app = create_app(Settings(db_url=url, dev=True), store=store)
        try:
            with TestClient(app) as client:
                assert client.put("/v1/students/d", json=STUDENT).status_code == 201
                r = client.post("/v1/students/d/trials", json={"trials": [trial("a")]})
                assert r.status_code == 200 and r.json()["accepted"] == 1
        finally:
            store.close()


def test_startup_objects_are_frozen_out_of_the_collector(daemon):
    """A full collection over the ~150,000 objects of startup paused every request for ~75 ms."""
    import gc
    assert gc.get_freeze_count() > 10_000


def test_a_block_end_decides_now_and_its_retry_decides_nothing(daemon):
    daemon.put("b")  # decide_every 3
    body = {"trials": [trial("a"), trial("b")], "block_end": True}
    r = daemon.post("b", body)
    assert r.status_code == 200
    doc = r.json()
    assert [(d["trial_count"], d["reason"]) for d in doc["decisions"]] == [(2, "block end")]
    again = daemon.post("b", body).json()
    assert (again["accepted"], again["duplicates"], again["decisions"]) == (0, 2, [])
    decisions = daemon.get("/v1/students/b/decisions")["items"]
    assert [d["reason"] for d in decisions] == [None, "block end"]


def test_a_block_end_alone_decides_on_what_is_pending_once_per_id(daemon):
    daemon.put("e")
    assert daemon.post("e", {"trials": [trial("a")]}).json()["decisions"] == []

    def end(block_end_id):
        r = daemon.client.post("/v1/students/e/block-end", json={"block_end_id": block_end_id},
                               headers=daemon.headers())
        assert r.status_code == 200, r.text
        return r.json()
    first = end("rollout-1")
    assert (first["seq"], first["reason"], first["trial_count"]) == (1, "block end", 1)
    assert end("rollout-1") == first  # a retry: applied once
    assert end("rollout-2") == first  # nothing pending: nothing changes
    decisions = daemon.get("/v1/students/e/decisions")["items"]
    assert [d["reason"] for d in decisions] == [None, "block end"]
    teaching = SyncTeaching(daemon.store)
    try:
        report = teaching.replay(daemon.store.ensure_tenant("lab"), "e")
    finally:
        teaching.close()
    assert report.ok, report.mismatches
    missing = daemon.client.post("/v1/students/nobody/block-end", json={}, headers=daemon.headers())
    assert missing.status_code == 404


# -- decisions off the lock ----------------------------------------------------------------------
@contextmanager
def teaching_on(backend: str, tmp_path, wait_s: float):
    """A migrated store on ``backend``, the use cases over it with this wait budget, and a tenant."""
    with database_url(backend, tmp_path) as url:
        store = Store(url)
        store.migrate()
        teaching = SyncTeaching(store)
        teaching.service.wait_s = wait_s
        try:
            yield store, teaching, store.ensure_tenant("lab")
        finally:
            teaching.close()
            store.close()


class Gate:
    """Makes the engine's first ``observe`` on a student of ``levels`` levels wait until released."""

    def __init__(self, monkeypatch, levels: int):
        self.entered, self.release = threading.Event(), threading.Event()
        self.calls = 0
        real = Engine.observe
        gate = self

        def observe(engine, state, trials, block_end=False):
            if engine.config.curriculum.size == levels:
                gate.calls += 1
                if gate.calls == 1:
                    gate.entered.set()
                    assert gate.release.wait(30)
            return real(engine, state, trials, block_end)
        monkeypatch.setattr(Engine, "observe", observe)


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_slow_decision_answers_pending_and_the_client_picks_it_up(backend, tmp_path, monkeypatch):
    """Past the wait budget the post answers at once, trials acknowledged and stored; the assignment that
    stands is marked decision_pending; GET .../assignment?wait=S returns the decision once it is made; and
    the transcript replays to exactly what was stored."""
    gate = Gate(monkeypatch, levels=7)
    with database_url(backend, tmp_path) as url:
        store, key, app = _start(url, {"decision_wait_s": 0.2})
        auth = {"Authorization": f"Bearer {key}"}
        try:
            with TestClient(app) as client:
                body = {**STUDENT, "curriculum": {"kind": "discrete", "levels": 7}}
                assert client.put("/v1/students/slow", json=body, headers=auth).status_code == 201
                t0 = time.monotonic()
                r = client.post("/v1/students/slow/trials", json={"trials": [trial(f"t{i}") for i in range(3)]},
                                headers=auth)
                assert r.status_code == 200 and time.monotonic() - t0 < 5
                doc = r.json()
                assert doc["decision_pending"] and doc["accepted"] == 3 and doc["decisions"] == []
                assert doc["assignment"]["seq"] == 0 and doc["assignment"]["decision_pending"]
                stored = client.get("/v1/students/slow/trials", headers=auth).json()
                assert stored["count"] == 3 and [t["verdict"] for t in stored["items"]] == [None] * 3
                now = client.get("/v1/students/slow/assignment", headers=auth).json()
                assert now["decision_pending"] and now["seq"] == 0
                gate.release.set()
                waited = client.get("/v1/students/slow/assignment?wait=10", headers=auth).json()
                assert not waited["decision_pending"] and waited["seq"] == 1 and waited["trial_count"] == 3
                stored = client.get("/v1/students/slow/trials", headers=auth).json()
                assert [t["verdict"] for t in stored["items"]] == ["counted"] * 3
                # A retry of the same post is acknowledged, never applied twice.
                again = client.post("/v1/students/slow/trials",
                                    json={"trials": [trial(f"t{i}") for i in range(3)]}, headers=auth).json()
                assert (again["accepted"], again["duplicates"], again["decision_pending"]) == (0, 3, False)
            assert gate.calls == 1  # the work under way was used, not done again
            teaching = SyncTeaching(store)
            try:
                report = teaching.replay(store.ensure_tenant("lab"), "slow")
            finally:
                teaching.close()
            assert report.ok and report.trials == 3, report.mismatches
        finally:
            gate.release.set()
            store.close()


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_decision_racing_a_newer_trial_is_stored_as_a_serial_replay_gives_it(backend, tmp_path, monkeypatch):
    """While one post's decision computes (no lock held), another post of the same student is stored; every
    trial is kept once, in order, and the decisions are exactly those of a serial replay."""
    gate = Gate(monkeypatch, levels=6)
    with teaching_on(backend, tmp_path, wait_s=30) as (store, teaching, tenant):
        try:
            teaching.create_student(tenant, "race", config(levels=6, decide_every=2), {})
            results = {}
            first = threading.Thread(target=lambda: results.setdefault("first", teaching.post_trials(
                tenant, "race", [NewTrial("a", 1, "success"), NewTrial("b", 1, "success")])))
            first.start()
            assert gate.entered.wait(10)
            # The first post computes; this one reads the same head, stores nothing until then.
            second = threading.Thread(target=lambda: results.setdefault("second", teaching.post_trials(
                tenant, "race", [NewTrial("c", 1, "success"), NewTrial("d", 1, "failure")])))
            second.start()
            second.join(10)
            gate.release.set()
            first.join(10)
            second.join(10)
            assert not first.is_alive() and not second.is_alive()
            assert results["first"].accepted == 2 and results["second"].accepted == 2
            trials = store.list_trials(tenant, "race").items
            assert [t.trial_id for t in trials] in (["a", "b", "c", "d"], ["c", "d", "a", "b"])
            assert all(t.verdict is not None for t in trials)
            report = teaching.replay(tenant, "race")
            assert report.ok and report.trials == 4 and report.decisions == 3, report.mismatches
        finally:
            gate.release.set()


def test_a_configuration_over_the_compute_budget_is_refused(daemon):
    body = {"curriculum": {"kind": "discrete", "levels": 5}, "seed": 1,
            "teacher": {"name": "pomcp", "params": {"simulations": 1_000_000}}}
    r = daemon.client.put("/v1/students/big", json=body, headers=daemon.headers())
    assert r.status_code == 422, r.text
    problem = r.json()
    assert problem["code"] == "over-budget" and "teacher.params.simulations" in problem["detail"]
    assert "200000" in problem["detail"] and "TEACHD_MAX_SIMULATIONS" in problem["detail"]
    assert daemon.client.get("/v1/students/big", headers=daemon.headers()).status_code == 404
    # The lookahead planner runs three rollouts a belief sample: 100,000 samples are 300,000 simulations.
    body["teacher"] = {"name": "pomcp-robust", "params": {"lookahead_samples": 100_000}}
    r = daemon.client.put("/v1/students/big", json=body, headers=daemon.headers())
    assert r.status_code == 422 and r.json()["code"] == "over-budget", r.text
    assert "teacher.params.lookahead_samples: 300000 simulations" in r.json()["detail"]
    body["teacher"]["params"] = {"lookahead_samples": 60_000}
    assert daemon.client.put("/v1/students/big", json=body, headers=daemon.headers()).status_code == 201


@pytest.mark.parametrize("backend", BACKENDS)
def test_work_over_a_repeat_is_not_reused_for_the_trials_actually_stored(backend, tmp_path, monkeypatch):
    """A post from a cached head assumes its trials new; when its slow work outruns the wait budget and one
    trial turns out stored already, the work (over both) is dropped and the one new trial is judged alone."""
    slow = threading.Event()
    real = Engine.observe

    def observe(engine, state, trials, block_end=False):
        if slow.is_set():
            time.sleep(0.6)
        return real(engine, state, trials, block_end)
    monkeypatch.setattr(Engine, "observe", observe)
    with teaching_on(backend, tmp_path, wait_s=0.2) as (store, teaching, tenant):
        try:
            teaching.create_student(tenant, "rep", config(levels=8, decide_every=2), {})
            assert teaching.post_trials(tenant, "rep", [NewTrial("a", 1, "success")]).accepted == 1
            slow.set()
            posted = teaching.post_trials(tenant, "rep", [NewTrial("a", 1, "success"), NewTrial("b", 1, "success")])
            assert (posted.accepted, posted.duplicates, posted.decision_pending) == (1, 1, True)
            slow.clear()
            decision, pending = teaching.assignment(tenant, "rep", 10)
            assert not pending and decision.seq == 1 and decision.trial_count == 2
            assert [t.trial_id for t in store.list_trials(tenant, "rep").items] == ["a", "b"]
            report = teaching.replay(tenant, "rep")
            assert report.ok and report.trials == 2, report.mismatches
        finally:
            slow.clear()


@pytest.mark.parametrize("backend", BACKENDS)
def test_trials_stored_before_a_failure_are_answered_pending_never_nothing_written(backend, tmp_path, monkeypatch):
    """On the durable-first path the trials are committed first; if the database fails after that (reading the
    settle's result, here), the answer is decision_pending with the trials accepted, not a 503 saying nothing
    was written (which would make a client think them lost)."""
    with teaching_on(backend, tmp_path, wait_s=10) as (store, teaching, tenant):
        teaching.create_student(tenant, "late", config(levels=5, decide_every=3), {})
        # A trial stored but not yet judged (a worker stopped before judging it): the next post takes the
        # durable-first path.
        store.write(store.append_tx(tenant, "late", [(NewTrial("a", 1, "success"), NewTrial("a", 1, "success")
                                                      .body_sha256())], False))

        def down(*args, **kwargs):
            raise Unavailable("the database is unavailable (test)")
        monkeypatch.setattr(store, "judged", down)
        posted = teaching.post_trials(tenant, "late", [NewTrial("b", 1, "success")])
        assert (posted.accepted, posted.decision_pending) == (1, True)
        monkeypatch.undo()
        assert [t.trial_id for t in store.list_trials(tenant, "late").items] == ["a", "b"]
        _, pending = teaching.assignment(tenant, "late", 10)
        assert not pending and store.get_student(tenant, "late").judged == 2  # judged once the database answers
