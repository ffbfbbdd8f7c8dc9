"""Key scopes, route by route: ``read`` sees, ``write`` also posts trials and overrides, ``admin`` also archives;
a key made before scopes existed is ``admin``."""

from __future__ import annotations

import httpx
import pytest

from clients.http import TeachdClient
from server.api.app import create_app
from server.config import Settings
from tests.store.backends import BACKENDS

from .conftest import serve

S = "/v1/students/{student_id}"
C = "/v1/cohorts/{cohort_id}"
#: Every /v1 route and the scope it needs. A route added without a line here fails the first test.
ROUTES = {
    ("PUT", S): "write", ("GET", S): "read", ("GET", "/v1/students"): "read", ("POST", f"{S}/archive"): "admin",
    ("POST", f"{S}/trials"): "write", ("POST", f"{S}/trials/{{trial_id}}/void"): "write",
    ("POST", f"{S}/unarchive"): "admin", ("GET", f"{S}/sessions"): "read", ("GET", "/v1/trials"): "read",
    ("GET", f"{S}/trials"): "read", ("GET", f"{S}/assignment"): "read", ("GET", f"{S}/engine"): "read",
    ("POST", f"{S}/override"): "write", ("POST", f"{S}/block-end"): "write", ("GET", f"{S}/decisions"): "read",
    ("GET", "/v1/teachers"): "read", ("GET", "/v1/roster"): "read", ("GET", "/v1/activity"): "read",
    ("GET", "/v1/compare"): "read",
    ("PUT", C): "write", ("GET", C): "read", ("GET", "/v1/cohorts"): "read", ("POST", f"{C}/archive"): "write",
    ("POST", f"{C}/unarchive"): "write", ("GET", f"{C}/prior"): "read", ("POST", f"{C}/prior/fit"): "write",
}
BODIES = {
    ("PUT", S): {"curriculum": {"kind": "discrete", "levels": 5}, "teacher": {"name": "adaptive", "params": {}}},
    ("POST", f"{S}/trials"): {"trials": [{"trial_id": "scoped-1", "level": 1, "outcome": "success"}]},
    ("POST", f"{S}/trials/{{trial_id}}/void"): {"reason": "scope test"},
    ("POST", f"{S}/override"): {"level": 2, "reason": "scope test"},
    ("POST", f"{S}/block-end"): {},
    ("PUT", C): {"curriculum": {"kind": "discrete", "levels": 3}, "teacher": {"name": "pomcp"}, "refit_every": 0},
}
QUERIES = {("GET", "/v1/compare"): {"student": "s1"}}


def declared_scopes() -> dict[tuple[str, str], str]:
    """What each FastAPI route's caller dependency asks for (the trial post, a Starlette route, says it in code:
    it is checked by the requests below)."""
    def walk(routes):
        for route in routes:
            inner = getattr(route, "original_router", None)  # an included router (FastAPI keeps it whole)
            yield from walk(inner.routes) if inner is not None else [route]

    found = {}
    for route in walk(create_app(Settings(db_url="sqlite://")).routes):
        if not getattr(route, "path", "").startswith("/v1/") or not hasattr(route, "dependant"):
            continue
        scopes = {getattr(d.call, "scope", None) for d in route.dependant.dependencies} - {None}
        for method in route.methods - {"HEAD"}:
            found[(method, route.path)] = scopes.pop() if len(scopes) == 1 else f"{len(scopes)} scopes"
    return found


def test_every_route_declares_its_scope():
    expected = {k: v for k, v in ROUTES.items() if k != ("POST", f"{S}/trials")}
    assert declared_scopes() == expected


@pytest.fixture(scope="module", params=BACKENDS)
def keyed(request):
    with serve(request.param, tenant="lab") as server:
        server.keys = {scope: server.create_key("lab", scope, scope=scope) for scope in ("read", "write", "admin")}
        with TeachdClient(server.url, server.key) as c:
            c.put_student("s1", 5, "adaptive")
            c.put_student("s-archive", 5, "adaptive")  # archiving s1 would stop the other routes' writes
        cohort = {"curriculum": {"kind": "discrete", "levels": 3}, "teacher": {"name": "pomcp"}, "refit_every": 0}
        with httpx.Client(base_url=server.url, headers={"Authorization": f"Bearer {server.key}"}) as h:
            assert h.put("/v1/cohorts/c1", json=cohort).status_code == 201
            for sid in ("c1-a", "c1-b"):  # finished (archived): a fit has its two students
                assert h.put(f"/v1/students/{sid}", json={"cohort": "c1"}).status_code == 201
                assert h.post(f"/v1/students/{sid}/archive").status_code == 200
        yield server


@pytest.mark.parametrize(("method", "path"), list(ROUTES))
def test_each_route_refuses_a_key_whose_scope_is_too_small(keyed, method, path):
    needed = ROUTES[(method, path)]
    order = ["read", "write", "admin"]
    for scope in order:
        url = keyed.url + path.format(student_id="s-archive" if path.endswith("archive") else "s1",
                                      trial_id="scoped-1", cohort_id="c1")  # the trial the post's write key stored
        r = httpx.request(method, url, json=BODIES.get((method, path)), params=QUERIES.get((method, path)),
                          headers={"Authorization": f"Bearer {keyed.keys[scope]}"}, timeout=30)
        if order.index(scope) < order.index(needed):
            assert r.status_code == 403, (scope, r.text)
            assert r.json()["code"] == "insufficient-scope"
        else:
            assert r.status_code < 400, (scope, r.status_code, r.text)


def test_a_refused_write_writes_nothing(keyed):
    with TeachdClient(keyed.url, keyed.keys["read"]) as reader:
        before = reader.get_student("s1")
        r = httpx.post(f"{keyed.url}/v1/students/s1/trials", headers={"Authorization": f"Bearer {keyed.keys['read']}"},
                       json={"trials": [{"trial_id": "refused-1", "level": 1, "outcome": "success"}]})
        assert r.status_code == 403
        after = reader.get_student("s1")
    assert (after.trial_count, after.assignment.seq) == (before.trial_count, before.assignment.seq)


def test_the_test_servers_own_key_is_admin(keyed):
    """``local_server``'s key (``--scope admin``, as every key made before scopes): what keys could always do.
    ``teachd keys create`` without ``--scope`` makes a write key (tests/api/test_refusals.py)."""
    with TeachdClient(keyed.url, keyed.key) as c:
        c.put_student("s-admin", 5, "adaptive")
        assert c.archive_student("s-admin").archived_at is not None
