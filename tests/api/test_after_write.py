"""An answer after a write tells the truth: a read that fails after the trials are stored never turns the answer
into "nothing was written"; and the student's two reads agree on ``decision_pending``. In-process, each backend."""

from __future__ import annotations

import threading

import pytest

from server.store import Unavailable
from tests.api.test_write_path import TestClient, _start, trial
from tests.store.backends import BACKENDS, database_url

PLANNER = {"curriculum": {"kind": "discrete", "levels": 5}, "decide_every": 1, "seed": 3,
           "teacher": {"name": "pomcp", "params": {"simulations": 200_000, "particles": 300}}}


@pytest.fixture(params=BACKENDS)
def slow(request, tmp_path):
    """A daemon whose wait budget every planner decision outruns."""
    with database_url(request.param, tmp_path) as url:
        store, key, app = _start(url, {"decision_wait_s": 0.0})
        with TestClient(app, raise_server_exceptions=False) as client:
            client.headers["Authorization"] = f"Bearer {key}"
            yield client, store
        store.close()


def test_a_read_that_fails_after_the_trials_are_stored_answers_pending_not_nothing_written(slow, monkeypatch):
    client, store = slow
    assert client.put("/v1/students/p", json=PLANNER).status_code == 201
    client.get("/v1/students/p/assignment")  # as a rig does: this process has read the student once
    real_append = store.append_tx

    def append_then_fail(*args, **kw):  # the database goes away right after the trials' COMMIT
        tx = real_append(*args, **kw)

        def run(conn):
            done = tx(conn)
            for name in ("get_student", "judged", "head_of"):
                monkeypatch.setattr(store, name, _unavailable)
            return done
        return run
    monkeypatch.setattr(store, "append_tx", append_then_fail)
    answer = client.post("/v1/students/p/trials", json={"trials": [trial("t1")]})
    assert answer.status_code == 200, answer.text
    assert answer.json()["accepted"] == 1 and answer.json()["decision_pending"] is True
    monkeypatch.undo()
    stored = client.get("/v1/students/p/trials").json()["items"]
    assert [t["trial_id"] for t in stored] == ["t1"]


def _unavailable(*args, **kw):
    raise Unavailable("the database is unreachable (test)")


def test_the_student_and_its_assignment_agree_on_a_pending_decision(slow):
    client, _ = slow
    assert client.put("/v1/students/q", json=PLANNER).status_code == 201
    seen: list[tuple[bool, bool]] = []
    stop = threading.Event()

    def read():
        while not stop.is_set():  # the assignment read between two reads of the student that agree
            before = client.get("/v1/students/q").json()
            assignment = client.get("/v1/students/q/assignment").json()
            after = client.get("/v1/students/q").json()
            if (before["trial_count"], before["assignment"]) == (after["trial_count"], after["assignment"]):
                seen.append((before["assignment"]["decision_pending"], assignment["decision_pending"]))
    reader = threading.Thread(target=read)
    reader.start()
    try:
        for i in range(3):
            assert client.post("/v1/students/q/trials", json={"trials": [trial(f"q{i}")]}).status_code == 200
            client.get("/v1/students/q/assignment", params={"wait": "30"})
    finally:
        stop.set()
        reader.join()
    assert any(p for p, _ in seen)  # it was pending for a while, and read so
    assert all(a == b for a, b in seen), seen


def test_work_the_database_interrupted_is_picked_up_again_with_no_client_request(slow, monkeypatch):
    import time

    client, store = slow
    assert client.put("/v1/students/r", json=PLANNER).status_code == 201
    real_commit, failures = store.commit_tx, []

    def commit_fails_twice(*args, **kw):  # the database refuses the settle's writes, then comes back
        tx = real_commit(*args, **kw)

        def run(conn):
            if len(failures) < 2:
                failures.append(time.monotonic())
                raise Unavailable("the database is unreachable (test)")
            return tx(conn)
        return run
    monkeypatch.setattr(store, "commit_tx", commit_fails_twice)
    answer = client.post("/v1/students/r/trials", json={"trials": [trial("r1")]})
    assert answer.status_code == 200 and answer.json()["decision_pending"] is True
    deadline = time.monotonic() + 30
    while (verdict := client.get("/v1/students/r/trials").json()["items"][0]["verdict"]) is None:
        assert time.monotonic() < deadline, "the pending trial was never judged"
        time.sleep(0.1)
    assert verdict == "counted" and len(failures) == 2
    assert time.monotonic() - failures[-1] < 10 + 2  # judged within 10 s of the database's return (plus the search)
