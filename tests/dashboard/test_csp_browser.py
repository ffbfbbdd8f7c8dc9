"""The Content-Security-Policy in a real headless Chromium: every dashboard page and the docs pages (Swagger UI,
ReDoc) render with no violation of it, and a script injected into a page does not run."""

from __future__ import annotations

import pytest

from .test_browser import sign_in

WATCH = ("window.__csp = []; document.addEventListener('securitypolicyviolation', "
         "e => window.__csp.push(e.violatedDirective + ' ' + e.blockedURI + ' ' + e.sourceFile + ':' + e.lineNumber));")
INJECT = ("(() => { const s = document.createElement('script'); s.textContent = 'window.__ran = 1'; "
          "document.body.append(s); return window.__ran === undefined; })()")


@pytest.fixture
def watched(browser):
    browser.send("Page.addScriptToEvaluateOnNewDocument", source=WATCH)
    return browser


def _clean(browser, others: tuple[str, ...] = ()) -> None:
    """No violation but the blocks of what ``others`` (hosts a page would fetch from) serve: those are the policy's
    point (nothing is fetched from another host)."""
    violations = browser.eval("window.__csp")
    assert [v for v in violations if not v.split()[1].startswith(others)] == [], browser.eval("location.href")


@pytest.mark.parametrize("path", ["/", "/grid", "/students/m1", "/cohorts", "/compare?student=m1&student=m2"])
def test_the_dashboards_pages_break_no_rule_and_run_no_injected_script(watched, lab, path):
    sign_in(watched, lab, lab.key, then=path)
    assert watched.eval("location.pathname") == path.split("?")[0]
    _clean(watched)
    assert watched.eval(INJECT)  # blocked by script-src 'self'
    assert watched.eval("window.__csp.length") == 1


def test_the_roster_draws_its_progress_bars(watched, lab):
    sign_in(watched, lab, lab.key)
    assert watched.eval("document.querySelectorAll('#roster svg.bar rect.done').length") >= 2
    _clean(watched)


def test_swagger_ui_renders_under_the_policy(watched, lab):
    watched.open(f"{lab.url}/docs")
    watched.wait_for("document.querySelectorAll('.swagger-ui .opblock').length > 10")
    assert "teachd" in watched.eval("document.querySelector('.swagger-ui .info .title').textContent")
    _clean(watched)


def test_redoc_renders_under_the_policy(watched, lab):
    watched.open(f"{lab.url}/redoc")
    watched.wait_for("document.querySelectorAll('redoc [data-section-id]').length > 10")
    watched.wait_for("document.querySelector('redoc').innerText.includes('Post Trials')")
    _clean(watched, others=("https://cdn.redoc.ly/",))  # ReDoc's "API docs by Redocly" logo: not fetched
