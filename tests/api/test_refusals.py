"""Refusals that name the way out: a student id that differs only in case, an archived student, and the scope a
new key gets. In-process, each backend."""

from __future__ import annotations

from server.store import Store
from tests.api.test_cli_database import teachd
from tests.api.test_write_path import STUDENT, daemon, trial  # noqa: F401  (the fixture)


def test_a_wrong_case_id_is_told_the_id_it_nearly_named(daemon):  # noqa: F811
    daemon.put("M042")
    for method, path, body in (("get", "/v1/students/m042", None),
                               ("post", "/v1/students/m042/trials", {"trials": [trial("t1")]})):
        r = daemon.client.request(method, path, json=body, headers=daemon.headers())
        assert r.status_code == 404, r.text
        assert "did you mean 'M042'" in r.json()["detail"]
    other = daemon.client.get("/v1/students/mouse-9", headers=daemon.headers())
    assert other.status_code == 404 and "did you mean" not in other.json()["detail"]
    assert "PUT /v1/students/mouse-9" in other.json()["detail"]


def test_a_write_to_an_archived_student_names_unarchive(daemon):  # noqa: F811
    daemon.put("old")
    assert daemon.client.post("/v1/students/old/archive", headers=daemon.headers()).status_code == 200
    for path, body in (("trials", {"trials": [trial("t1")]}), ("override", {"level": 2, "reason": "x"}),
                       ("block-end", {})):
        r = daemon.client.post(f"/v1/students/old/{path}", json=body, headers=daemon.headers())
        assert r.status_code == 409 and r.json()["code"] == "archived", r.text
        assert "POST /v1/students/old/unarchive" in r.json()["detail"]


def test_a_new_key_can_write_and_only_an_explicit_one_is_admin(tmp_path):
    url = f"sqlite:///{tmp_path / 'teachd.db'}"
    assert teachd("keys", "create", "--tenant", "lab", "--create", "--db", url).returncode == 0
    assert teachd("keys", "create", "--tenant", "lab", "--scope", "admin", "--db", url).returncode == 0
    store = Store(url)
    try:
        assert [k.scope for k in store.list_keys("lab")] == ["write", "admin"]
    finally:
        store.close()
