"""Dashboard sessions end, and their forms are the session's own: every sign-in is a session of its own, signing
out ends it on every worker, the CSRF token is bound to the session, and a form must come from this very origin
(scheme, host and port)."""

from __future__ import annotations

import time
from urllib.parse import urlsplit

import httpx
import pytest

from clients.http import TeachdClient
from tests.api.conftest import serve
from tests.store.backends import BACKENDS

from .test_pages import browser_for, csrf_of


@pytest.fixture(scope="module", params=BACKENDS)
def lab(request):
    with serve(request.param, tenant="lab") as server:
        server.write_key = server.create_key("lab", "trainer", scope="write")
        with TeachdClient(server.url, server.key) as c:
            c.put_student("s1", 5, "incremental", decide_every=1)
        yield server


def _refused(client: httpx.Client) -> bool:
    return client.get("/").status_code == 303 and client.get("/v1/students").status_code == 401


def _sign_out(b: httpx.Client) -> None:
    r = b.post("/logout", data={"csrf": csrf_of(b.get("/").text)})
    assert r.status_code == 303 and r.headers["location"] == "/login"


def test_signing_out_ends_the_session_for_whoever_kept_the_cookie(lab):
    with browser_for(lab, lab.key) as b:
        assert b.get("/").status_code == 200 and b.get("/v1/students").status_code == 200  # cached now
        token = b.cookies["teachd_session"]
        _sign_out(b)
    with httpx.Client(base_url=lab.url, follow_redirects=False, cookies={"teachd_session": token}) as kept:
        time.sleep(0.3)  # TEACHD_REVOCATION_CHECK_S (0.1 s) and then some
        assert _refused(kept)
        assert kept.get("/v1/roster").status_code == 401


def test_every_sign_in_is_a_session_of_its_own(lab):
    with browser_for(lab, lab.key) as one, browser_for(lab, lab.key) as two:
        assert one.cookies["teachd_session"] != two.cookies["teachd_session"]
        assert one.get("/").status_code == 200 and two.get("/").status_code == 200
        _sign_out(one)
        time.sleep(0.3)
        assert _refused(one)
        assert two.get("/").status_code == 200 and two.get("/v1/students").status_code == 200  # still signed in


def test_a_session_is_the_keys_for_what_it_may_do_and_what_it_records(lab):
    with browser_for(lab, lab.write_key) as b:
        r = b.post("/students/s1/override", data={"csrf": csrf_of(b.get("/students/s1").text), "level": "2",
                                                   "who": "Ada", "reason": "as the key"})
        assert r.status_code == 303, r.text
    with TeachdClient(lab.url, lab.key) as c:
        last = c.list_decisions("s1", limit=1000).items[-1]
    assert last.reason.endswith(f"(key {lab.write_key.split('_')[1]})")


def test_signing_out_ends_the_session_on_every_worker():
    """Two worker processes on one PostgreSQL database, each with the session cached: once signed out, neither
    takes the cookie any more (each request on a connection of its own, so both workers answer some)."""
    import os

    if not os.environ.get("TEACHD_TEST_POSTGRES_URL"):
        pytest.skip("several workers need PostgreSQL: set TEACHD_TEST_POSTGRES_URL")
    with serve("postgres", tenant="lab", workers=2) as server:
        with browser_for(server, server.key) as b:
            token = b.cookies["teachd_session"]
            fresh = {"teachd_session": token}
            for _ in range(20):
                assert httpx.get(server.url + "/v1/students", cookies=fresh).status_code == 200
            _sign_out(b)
        time.sleep(0.3)
        answers = {httpx.get(server.url + "/v1/students", cookies=fresh).status_code for _ in range(20)}
        assert answers == {401}
        assert {httpx.get(server.url + "/", cookies=fresh, follow_redirects=False).status_code
                for _ in range(20)} == {303}


def test_a_csrf_token_of_the_attackers_choosing_is_refused(lab):
    """A write session's cookie with ``teachd_csrf`` and the form's ``csrf`` both set to the attacker's value:
    the token is the session's, so it is refused and nothing is recorded."""
    with browser_for(lab, lab.write_key) as b:
        before = b.get("/v1/students/s1/decisions").json()["count"]
        b.cookies.set("teachd_csrf", "attacker")
        r = b.post("/students/s1/override", data={"csrf": "attacker", "level": "3", "who": "x", "reason": "forged"})
        assert r.status_code == 403
        assert b.get("/v1/students/s1/decisions").json()["count"] == before
        # Another session's token is no better.
        with browser_for(lab, lab.write_key) as other:
            theirs = csrf_of(other.get("/students/s1").text)
        assert b.post("/students/s1/override", data={"csrf": theirs, "level": "3", "who": "x", "reason": "y"}
                      ).status_code == 403
        assert b.get("/v1/students/s1/decisions").json()["count"] == before


@pytest.mark.parametrize("origin", ["ftp://{host}", "https://{host}", "http://{hostname}:1", "http://evil.example",
                                    "null", "http://{hostname}"])
def test_a_form_of_another_origin_is_refused(lab, origin):
    with browser_for(lab, lab.write_key) as b:
        before = b.get("/v1/students/s1/decisions").json()["count"]
        token = csrf_of(b.get("/students/s1").text)
        url = urlsplit(lab.url)
        sent = origin.format(host=url.netloc, hostname=url.hostname)
        r = b.post("/students/s1/override", data={"csrf": token, "level": "2", "who": "x", "reason": "y"},
                   headers={"Origin": sent})
        assert r.status_code == 403, sent
        assert b.get("/v1/students/s1/decisions").json()["count"] == before


def test_a_form_of_this_origin_is_taken(lab):
    with browser_for(lab, lab.write_key) as b:
        token = csrf_of(b.get("/students/s1").text)
        r = b.post("/students/s1/override", data={"csrf": token, "level": "2", "who": "x", "reason": "y"},
                   headers={"Origin": lab.url})
        assert r.status_code == 303, r.text
        assert b.post("/logout", data={"csrf": token}, headers={"Origin": lab.url.upper()}).status_code == 303
