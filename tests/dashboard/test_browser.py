"""The dashboard in a real headless Chromium: sign in with a key, the roster of one tenant only, a student page
that follows trials posted through the API without a reload, the override form, a read-only key."""

from __future__ import annotations

import uuid

from clients.http import TeachdClient


def sign_in(browser, server, key: str, then: str = "/") -> None:
    browser.open(f"{server.url}{then}")
    assert browser.eval("location.pathname") == "/login"  # not signed in: sent to sign in first
    browser.submit("#login", key=key)


def test_sign_in_lists_this_tenants_students_only(browser, lab):
    sign_in(browser, lab, lab.key)
    assert browser.eval("location.pathname") == "/"
    shown = browser.eval("[...document.querySelectorAll('#roster tr[data-student]')].map(r => r.dataset.student)")
    assert {"m1", "m2"} <= set(shown) and "o1" not in shown  # o1 is the other tenant's
    assert all(not s.startswith("o") for s in shown)
    assert "secret" not in browser.eval("document.body.innerText")
    assert browser.eval("document.getElementById('tenant').textContent") == "lab"
    # The session cookie is HttpOnly: the page's script cannot read it.
    assert "teachd_session" not in browser.eval("document.cookie")


def test_a_bad_key_does_not_sign_in(browser, lab):
    sign_in(browser, lab, "tdk_000000000000_nope")
    assert browser.eval("location.pathname") == "/login"
    assert "unknown or revoked" in browser.eval("document.getElementById('error').textContent")


def test_the_student_page_follows_new_trials_without_a_reload(browser, lab):
    sign_in(browser, lab, lab.key, then="/students/m1")
    assert browser.eval("location.pathname") == "/students/m1"
    before = int(browser.eval("document.getElementById('level').textContent"))
    loaded_at = browser.eval("window.teachdLoadedAt")
    with TeachdClient(lab.url, lab.key) as c:
        level = before
        for _ in range(60):  # successes until the teacher moves the student up
            level = c.post_trial("m1", level, "success").assignment.level
            if level != before:
                break
    assert level != before
    browser.wait_for(f"document.getElementById('level').textContent === '{level}'")
    assert browser.eval("window.teachdLoadedAt") == loaded_at  # the same document: redrawn, not reloaded


def test_the_override_form_records_who_and_why(browser, lab):
    sign_in(browser, lab, lab.key, then="/students/m2")
    why = f"debias {uuid.uuid4().hex[:6]}"
    browser.submit("#override", level="3", who="Ada", reason=why)
    assert browser.eval("location.pathname") == "/students/m2"
    assert browser.eval("document.getElementById('level').textContent") == "3"
    with TeachdClient(lab.url, lab.key) as c:
        last = c.list_decisions("m2", limit=1000).items[-1]
    assert (last.action, last.level) == ("override", 3)
    assert last.reason.startswith(f"Ada: {why}")


def test_a_read_only_key_cannot_override(browser, lab):
    sign_in(browser, lab, lab.read_key, then="/students/m1")
    assert browser.eval("document.getElementById('override')") is None
    assert browser.eval("!!document.getElementById('read-only')")
    with TeachdClient(lab.url, lab.key) as c:
        before = c.list_decisions("m1", limit=1000).count
    # Even a hand-made form post with the page's own CSRF token is refused.
    status = browser.eval("""(async () => {
        const csrf = document.querySelector('input[name=csrf]').value;
        const r = await fetch('/students/m1/override', {method: 'POST',
            headers: {'Content-Type': 'application/x-www-form-urlencoded'},
            body: new URLSearchParams({csrf, level: '1', who: 'Eve', reason: 'no'})});
        return r.status; })()""")
    assert status == 403
    with TeachdClient(lab.url, lab.key) as c:
        assert c.list_decisions("m1", limit=1000).count == before


def test_the_roster_page_shows_a_new_student_without_a_reload(browser, lab):
    sign_in(browser, lab, lab.read_key)
    loaded_at = browser.eval("window.teachdLoadedAt")
    new = f"m-{uuid.uuid4().hex[:6]}"
    with TeachdClient(lab.url, lab.key) as c:
        c.put_student(new, 5, "incremental", metadata={"line": "A"})
    browser.wait_for(f"!!document.querySelector('#roster tr[data-student=\"{new}\"]')")
    assert browser.eval("window.teachdLoadedAt") == loaded_at
