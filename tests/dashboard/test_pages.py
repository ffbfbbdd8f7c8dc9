"""The dashboard over plain HTTP, on every backend: sign-in and its cookie, CSRF, tenant isolation of every page
and its data endpoint, the pages' content."""

from __future__ import annotations

import re
import subprocess
import time
from contextlib import contextmanager
from html import escape

import httpx
import pytest

from clients.http import TeachdClient
from clients.testing import teachd_command
from tests.api.conftest import serve
from tests.store.backends import BACKENDS


@pytest.fixture(scope="module", params=BACKENDS)
def lab(request):
    with serve(request.param, tenant="lab") as server:
        server.read_key = server.create_key("lab", "viewer", scope="read")
        server.other_key = server.create_key("other", "other lab")
        # m1's trials stay at level 1 whatever it is assigned: off-level ones, on purpose (max_refusals=None).
        with TeachdClient(server.url, server.key, max_refusals=None) as c:
            c.put_student("m1", 5, "adaptive", metadata={"line": "A", "rig": "r1"})
            c.put_student("m2", 5, "incremental", decide_every=1, metadata={"line": "B"})
            c.post_trials("m1", [{"trial_id": f"t{i}", "level": 1, "outcome": "success"} for i in range(30)])
        with TeachdClient(server.url, server.other_key) as c:
            c.put_student("o1", 5, "adaptive", metadata={"line": "secret"})
        yield server


@contextmanager
def browser_for(server, key: str):
    """A client that signs in with ``key`` as the login form does and then holds the cookies."""
    with httpx.Client(base_url=server.url, follow_redirects=False, timeout=30) as client:
        page = client.get("/login")
        r = client.post("/login", data={"key": key, "csrf": csrf_of(page.text), "next": "/"})
        assert r.status_code == 303, r.text
        yield client


def csrf_of(html: str) -> str:
    return re.search(r'name="csrf" value="([^"]+)"', html).group(1)


def test_pages_need_a_sign_in(lab):
    for path in ("/", "/grid", "/students/m1", "/compare"):
        r = httpx.get(lab.url + path, follow_redirects=False)
        assert r.status_code == 303 and r.headers["location"].startswith("/login?next="), path


def test_the_session_cookie_is_http_only_same_site_and_expires(lab):
    client = httpx.Client(base_url=lab.url, follow_redirects=False)
    page = client.get("/login")
    r = client.post("/login", data={"key": lab.key, "csrf": csrf_of(page.text)})
    cookie = next(v for k, v in r.headers.multi_items() if k == "set-cookie" and v.startswith("teachd_session="))
    attributes = {a.strip().split("=")[0].lower(): a.strip() for a in cookie.split(";")[1:]}
    assert "httponly" in attributes and attributes["samesite"].lower() == "samesite=strict"
    assert int(attributes["max-age"].split("=")[1]) == 12 * 3600
    assert lab.key not in cookie  # the browser holds a session, never the key


def test_a_bad_key_or_a_missing_csrf_token_signs_nobody_in(lab):
    client = httpx.Client(base_url=lab.url, follow_redirects=False)
    page = client.get("/login")
    assert client.post("/login", data={"key": "tdk_000000000000_x", "csrf": csrf_of(page.text)}).status_code == 401
    assert client.post("/login", data={"key": lab.key}).status_code == 403  # no CSRF token
    assert "teachd_session" not in client.cookies


def test_the_roster_page_and_its_data_show_one_tenant(lab):
    with browser_for(lab, lab.key) as b:
        html = b.get("/").text
        assert set(re.findall(r'data-student="([^"]+)"', html)) == {"m1", "m2"}
        assert "secret" not in html
        data = b.get("/v1/roster").json()  # the page's data endpoint, on the session cookie
        assert [e["student_id"] for e in data["items"]] == ["m1", "m2"] and data["students"] == 2
        grid = b.get("/v1/roster", params={"block": 10}).json()["items"][0]
        assert [c["last"] for c in grid["cells"]] == [10, 20, 30]


def test_the_grid_has_a_cell_per_session_and_the_student_page_a_row_per_session(lab):
    key = lab.create_key("sessions lab")  # a tenant of its own: the other tests' roster stays as it is
    # s1: sessions d1 (4 trials), d2 (3, one of them interleaved after d3's first), d3 (2), and 1 without one.
    plan = ["d1"] * 4 + ["d2", "d2", "d3", "d2", "d3", None]
    with TeachdClient(lab.url, key) as c:
        c.put_student("s1", 5, "incremental", decide_every=1)
        c.put_student("b1", 5, "incremental", decide_every=1)
        for i, session in enumerate(plan):
            level = c.get_assignment("s1").level
            trial = {"trial_id": f"s{i}", "level": level if i != 5 else level % 5 + 1, "outcome": "success",
                     "rig_id": "rig-7"}  # s5 (seq 6): off-level
            c.post_trials("s1", [{**trial, "session_id": session} if session else trial])
        c.post_trials("b1", [{"trial_id": f"b{i}", "level": 1, "outcome": "failure"} for i in range(12)])
    with browser_for(lab, key) as b:
        items = {e["student_id"]: e for e in b.get("/v1/roster", params={"block": 5}).json()["items"]}
        cells = items["s1"]["cells"]
        assert [(c["session_id"], c["first"], c["last"]) for c in cells] == [
            ("d1", 1, 4), ("d2", 5, 8), ("d3", 7, 9), (None, 10, 10)]  # in the order the sessions began
        assert all(c["level"] >= 1 and c["assigned"] >= 1 for c in cells)
        blocks = items["b1"]["cells"]  # no sessions: blocks of `block` trials, as before
        assert [(c["session_id"], c["first"], c["last"]) for c in blocks] == [(None, 1, 5), (None, 6, 10),
                                                                               (None, 11, 12)]
        grid = b.get("/grid", params={"block": 5}).text
        assert "session d1, trials 1–4" in grid and "session d3, trials 7–9" in grid and "trials 6–10:" in grid

        page = b.get("/students/s1").text
        rows = re.findall(r'<tr data-session="([^"]*)"><td>[^<]*</td><td>[^<]*</td><td>([^<]*)</td>'
                          r'<td class="num">(\d+)</td><td>(\d+)–(\d+)</td><td class="num">(\d+)</td>'
                          r'<td class="num">[^<]*</td><td>[^<]*</td><td class="num">(\d+)</td>', page)
        assert [(s, rig, int(n), int(first), int(last), int(counted), int(off)) for s, rig, n, first, last, counted,
                off in rows] == [("d1", "rig-7", 4, 1, 4, 4, 0), ("d2", "rig-7", 3, 5, 8, 2, 1),
                                 ("d3", "rig-7", 2, 7, 9, 2, 0), ("", "rig-7", 1, 10, 10, 1, 0)]
        summaries = b.get("/v1/students/s1/sessions").json()["items"]
        assert [(x["session_id"], x["trials"]) for x in summaries] == [("d1", 4), ("d2", 3), ("d3", 2), (None, 1)]
        page = b.get("/students/b1").text
        assert re.findall(r'<tr data-session="([^"]*)"><td>([^<]*)</td>', page) == [("", "(none)")]
        assert '<td class="num">12</td><td>1–12</td>' in page


def test_the_roster_filters_and_sorts_as_the_url_says(lab):
    with browser_for(lab, lab.key) as b:
        only_a = b.get("/", params={"tag": "line:A"}).text
        assert re.findall(r'data-student="([^"]+)"', only_a) == ["m1"]
        by_trials = b.get("/v1/roster", params={"sort": "trials", "desc": "true"}).json()["items"]
        assert [e["student_id"] for e in by_trials] == ["m1", "m2"]
        assert [e["student_id"] for e in b.get("/v1/roster", params={"q": "m2"}).json()["items"]] == ["m2"]
        assert b.get("/v1/roster", params={"sort": "nonsense"}).status_code == 422


def test_another_tenants_student_is_not_found_on_every_page_and_endpoint(lab):
    with browser_for(lab, lab.key) as b:
        for path in ("/students/o1", "/v1/students/o1", "/v1/students/o1/trials", "/v1/students/o1/decisions",
                     "/v1/compare?student=o1"):
            assert b.get(path).status_code == 404, path
        assert "o1" not in b.get("/compare", params={"tag": "line:secret"}).text
        form = b.get("/students/m1")
        r = b.post("/students/o1/override", data={"csrf": csrf_of(form.text), "level": 2, "who": "x", "reason": "y"})
        assert r.status_code == 404
    with TeachdClient(lab.url, lab.other_key) as c:
        assert [d.action for d in c.list_decisions("o1").items] == ["init"]


def test_forms_are_protected_against_csrf(lab):
    with browser_for(lab, lab.key) as b:
        before = b.get("/v1/students/m2/decisions").json()["count"]
        form = {"level": "2", "who": "x", "reason": "y"}
        assert b.post("/students/m2/override", data=form).status_code == 403  # no token
        assert b.post("/students/m2/override", data={**form, "csrf": "forged"}).status_code == 403
        token = csrf_of(b.get("/students/m2").text)
        assert b.post("/students/m2/override", data={**form, "csrf": token},
                      headers={"Origin": "http://evil.example"}).status_code == 403
        # The cookie alone never changes anything through /v1: that needs the key in the Authorization header.
        assert b.post("/v1/students/m2/override", json={"level": 2, "reason": "cookie"}).status_code == 401
        assert b.get("/v1/students/m2/decisions").json()["count"] == before
        r = b.post("/students/m2/override", data={**form, "csrf": token})
        assert r.status_code == 303
        assert b.get("/v1/students/m2/decisions").json()["count"] == before + 1


def test_an_override_form_with_bad_input_writes_nothing(lab):
    with browser_for(lab, lab.key) as b:
        token = csrf_of(b.get("/students/m2").text)
        before = b.get("/v1/students/m2/decisions").json()["count"]
        for bad in ({"level": "99", "who": "x", "reason": "y"}, {"level": "two", "who": "x", "reason": "y"},
                    {"level": "2", "who": "", "reason": "y"}):
            assert b.post("/students/m2/override", data={**bad, "csrf": token}).status_code == 422, bad
        assert b.get("/v1/students/m2/decisions").json()["count"] == before


def test_the_student_page_shows_the_decisions_and_their_reasons(lab):
    with browser_for(lab, lab.key) as b:
        html = b.get("/students/m1").text
    decisions = TeachdClient(lab.url, lab.key).list_decisions("m1", limit=1000).items
    markers = re.findall(r'<circle class="decision d-(\w+)" data-seq="(\d+)"', html)
    assert [(a, int(s)) for a, s in markers] == [(d.action, d.seq) for d in decisions]
    increments = [d for d in decisions if d.action == "increment"]
    branch = increments[0].estimate["branch"] if increments else None
    assert branch and escape(f"branch = {branch}") in html  # the tree branch, on hover
    assert 'href="/v1/students/m1/trials?format=csv"' in html


def test_a_revoked_key_ends_its_sessions(lab):
    key = lab.create_key("lab", "soon revoked", scope="read")
    with browser_for(lab, key) as b:
        assert b.get("/").status_code == 200
        subprocess.run([*teachd_command(), "keys", "revoke", key.split("_")[1], "--db", lab.db_url], check=True,
                       capture_output=True, env=lab.env)
        deadline = time.monotonic() + 10
        while b.get("/").status_code == 200 and time.monotonic() < deadline:
            time.sleep(0.1)
        assert b.get("/").status_code == 303 and b.get("/v1/roster").status_code == 401


def test_dev_mode_needs_no_sign_in():
    from clients.testing import local_server

    with local_server(dev=True) as server:
        with TeachdClient(server.url, "") as c:
            c.put_student("d1", 5, "adaptive")
        assert httpx.get(server.url + "/login", follow_redirects=False).headers["location"] == "/"
        page = httpx.get(server.url + "/")
        assert page.status_code == 200 and re.findall(r'data-student="([^"]+)"', page.text) == ["d1"]


def test_what_people_wrote_is_shown_as_text_never_as_markup(lab):
    key = lab.create_key("xss lab")  # a tenant of its own: the other tests' roster stays as it is
    with TeachdClient(lab.url, key) as c:
        c.put_student("x1", 5, "adaptive", metadata={"line": "<script>alert(1)</script>"})
        c.override("x1", 2, '<img src=x onerror="alert(2)">')
    with browser_for(lab, key) as b:
        for path in ("/", "/students/x1", "/grid", "/compare?student=x1"):
            html = b.get(path).text
            assert "<script>alert" not in html and "<img src=x" not in html, path
        assert "&lt;img src=x onerror=" in b.get("/students/x1").text  # the reason, shown as the text it is


def test_compare_students_and_groups(lab):
    with browser_for(lab, lab.key) as b:
        one = b.get("/v1/compare", params={"student": "m1"}).json()["items"]
        decisions = TeachdClient(lab.url, lab.key).list_decisions("m1", limit=1000).items
        first_at_2 = next(d.trial_count for d in decisions if d.level >= 2)
        assert one[0]["name"] == "m1" and one[0]["trials_to_level"]["2"] == first_at_2
        groups = b.get("/v1/compare", params={"by": "line"}).json()["items"]
        assert [(g["name"], g["students"], g["group"]) for g in groups] == [("line: A", 1, True),
                                                                            ("line: B", 1, True)]
        assert groups[0]["trials_to_level"] == one[0]["trials_to_level"]
        assert b.get("/v1/compare").json()["items"] == []
        assert b.get("/v1/compare", params={"student": ["m1"] * 51}).status_code == 422
        page = b.get("/compare", params={"by": "line", "student": "m2"}).text
        assert 'class="series"' in page and "line: A" in page


def test_a_session_token_is_not_a_key(lab):
    with browser_for(lab, lab.key) as b:
        assert b.get("/v1/roster").status_code == 200  # the session is now in the server's cache
        token = b.cookies["teachd_session"]
    r = httpx.get(f"{lab.url}/v1/roster", headers={"Authorization": f"Bearer {token}"})
    assert r.status_code == 401 and r.json()["code"] == "invalid-key"


def test_the_cohort_pages_show_the_prior_history_and_its_students(lab):
    """A cohort of its own tenant: two students stopped by the trainer (archived: finished), two fits by hand; the
    cohorts page lists it, its page draws the prior per version and lists its students; another tenant sees
    none of it."""
    key = lab.create_key("cohort lab")
    cohort = {"curriculum": {"kind": "discrete", "levels": 3}, "teacher": {"name": "pomcp", "params": {
        "particles": 64, "simulations": 50}}, "refit_every": 0, "metadata": {"species": "mouse"}}
    with httpx.Client(base_url=lab.url, headers={"Authorization": f"Bearer {key}"}, timeout=60) as h:
        assert h.put("/v1/cohorts/c12", json=cohort).status_code == 201
        for sid in ("c12-a", "c12-b"):
            assert h.put(f"/v1/students/{sid}", json={"cohort": "c12"}).status_code == 201
            assert h.post(f"/v1/students/{sid}/archive").status_code == 200
        assert h.post("/v1/cohorts/c12/prior/fit").status_code == 201
        assert h.post("/v1/cohorts/c12/prior/fit").status_code == 201
        assert h.put("/v1/students/c12-c", json={"cohort": "c12"}).json()["prior_version"] == 2
    with browser_for(lab, key) as b:
        listing = b.get("/cohorts").text
        assert 'data-cohort="c12"' in listing and "v2" in listing
        page = b.get("/cohorts/c12").text
        assert page.count('class="chart prior"') == 2 and "eps: mean ± sd" in page and "lr: mean ± sd" in page
        assert set(re.findall(r'data-version="(\d+)"', page)) == {"1", "2"}
        assert set(re.findall(r'data-student="([^"]+)"', page)) == {"c12-c"}  # the archived ones are not listed
        roster = b.get("/", params={"cohort": "c12"}).text
        assert set(re.findall(r'data-student="([^"]+)"', roster)) == {"c12-c"} and "cohort c12" in roster
        assert b.get("/cohorts/none").status_code == 404
    with browser_for(lab, lab.key) as b:
        assert b.get("/cohorts/c12").status_code == 404 and 'data-cohort="c12"' not in b.get("/cohorts").text
