"""Every answer carries the security headers (one middleware, in front of every route): a Content-Security-Policy
that allows only the daemon's own scripts (the docs pages' inline start-up script by its hash), no framing, no
MIME sniffing, no referrer to other sites."""

from __future__ import annotations

import base64
import hashlib
import re

import httpx
import pytest

from clients.testing import local_server

INLINE_SCRIPT = re.compile(r"<script>(.*?)</script>", re.S)


@pytest.fixture(scope="module")
def daemon():
    with local_server() as s:
        yield s


def _policy(answer: httpx.Response) -> dict[str, list[str]]:
    directives = [d.strip().split() for d in answer.headers["content-security-policy"].split(";") if d.strip()]
    return {d[0]: d[1:] for d in directives}


@pytest.mark.parametrize("path, status", [
    ("/", 303), ("/login", 200), ("/grid", 303), ("/students/s1", 303), ("/cohorts", 303),
    ("/v1/students", 200), ("/v1/students/nobody", 404), ("/v1/roster", 200), ("/v1/nothing-here", 404),
    ("/docs", 200), ("/redoc", 200), ("/openapi.json", 200), ("/static/swagger-ui/swagger-ui.css", 200),
    ("/dashboard/static/dashboard.js", 200), ("/livez", 200), ("/readyz", 200), ("/metrics", 200),
])
def test_every_answer_carries_the_security_headers(daemon, path, status):
    r = httpx.get(daemon.url + path, headers={"Authorization": f"Bearer {daemon.key}"}, follow_redirects=False)
    assert r.status_code == status, r.text
    _assert_headers(r)


def _assert_headers(r: httpx.Response) -> None:
    assert r.headers["x-content-type-options"] == "nosniff"
    assert r.headers["x-frame-options"] == "DENY"
    assert r.headers["referrer-policy"] == "same-origin"
    policy = _policy(r)
    assert policy["frame-ancestors"] == ["'none'"]
    assert policy["default-src"] == ["'self'"] and policy["object-src"] == ["'none'"]
    assert policy["base-uri"] == ["'none'"] and policy["form-action"] == ["'self'"]
    assert "'unsafe-eval'" not in policy["script-src"] and "'unsafe-inline'" not in policy["script-src"]


def test_refusals_before_any_route_carry_them_too(daemon):
    for r in (httpx.get(daemon.url + "/v1/students"),  # no key: 401 from the authentication layer
              httpx.post(daemon.url + "/v1/students/s1/trials", content=b"x" * (2 << 20),
                         headers={"Authorization": f"Bearer {daemon.key}", "Content-Type": "application/json"}),
              httpx.post(daemon.url + "/v1/students/s1/trials", content=b"level=1",
                         headers={"Authorization": f"Bearer {daemon.key}"})):
        assert r.status_code in (401, 413, 415), r.text
        _assert_headers(r)


def test_the_dashboard_allows_its_own_files_only(daemon):
    policy = _policy(httpx.get(daemon.url + "/login"))
    assert policy["script-src"] == ["'self'"] and policy["style-src"] == ["'self'"]
    page = httpx.get(daemon.url + "/login").text
    assert not INLINE_SCRIPT.search(page) and "style=" not in page


def test_the_docs_pages_run_their_inline_script_by_its_hash_only(daemon):
    swagger = httpx.get(daemon.url + "/docs")
    scripts = INLINE_SCRIPT.findall(swagger.text)
    assert scripts, "Swagger UI's start-up script"
    allowed = _policy(swagger)["script-src"]
    for script in scripts:
        digest = base64.b64encode(hashlib.sha256(script.encode()).digest()).decode()
        assert f"'sha256-{digest}'" in allowed
    assert [s for s in allowed if s.startswith("'sha256-")] == [
        f"'sha256-{base64.b64encode(hashlib.sha256(s.encode()).digest()).decode()}'" for s in scripts]
    redoc = httpx.get(daemon.url + "/redoc")
    assert not INLINE_SCRIPT.findall(redoc.text) and _policy(redoc)["script-src"] == ["'self'"]
