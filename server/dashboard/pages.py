"""The dashboard's routes: sign-in, the students page (the roster), the progress grid, a student's page, compare,
the override form, the cohorts and a cohort's page. Not in the OpenAPI document (their data is: ``/v1/roster``,
``/v1/students/...``, ``/v1/compare``, ``/v1/cohorts/...``).

A page needs a signed-in person (a session cookie, ``api.auth``; ``--dev``
needs none) and reads what its key's tenant owns, through the same store and
service calls as the ``/v1`` routes. A form that changes something carries a
CSRF token bound to the session and must come from this origin (``forms``);
the override form also needs a key with the ``write`` scope. Signing out ends
the session on every worker (``api.sessions``).
"""

from __future__ import annotations

import json
import secrets
from dataclasses import replace
from pathlib import Path
from typing import Any
from urllib.parse import urlencode

from fastapi import APIRouter, Request, Response
from fastapi.responses import RedirectResponse
from fastapi.templating import Jinja2Templates
from jinja2 import Environment, FileSystemLoader
from pydantic import ValidationError
from starlette.concurrency import run_in_threadpool

from ..api.auth import SESSION_COOKIE, session_cookie, signed_in
from ..api.schemas.assignment import OverrideCreate
from ..service.cohorts import prior_versions
from ..service.fitting import belief_of
from ..service.roster import FLAGS, SORTS, RosterQuery, compare, compare_cohorts, compare_groups, roster_view
from ..store import MAX_PAGE, Principal, StoreError
from ..teaching.priors import flat_range
from . import charts
from .forms import CSRF_COOKIE, Refused, read_form, session_token

router = APIRouter(include_in_schema=False)
templates = Jinja2Templates(env=Environment(loader=FileSystemLoader(Path(__file__).parent / "templates"),
                                           autoescape=True))
templates.env.globals.update(colour=charts.colour, grid_row=charts.grid_row)
PAGE_SIZE = 50
#: The trials listed on a student's page (the exports have every one).
LAST_TRIALS = 200


def _render(request: Request, name: str, principal: Principal | None, status: int = 200, **context: Any
            ) -> Response:
    bound = session_token(request)
    csrf = bound or request.cookies.get(CSRF_COOKIE) or secrets.token_urlsafe(24)
    response = templates.TemplateResponse(request, name, {"principal": principal, "csrf": csrf,
                                                          "dev": request.app.state.auth.dev, **context},
                                          status_code=status)
    if bound is None and request.cookies.get(CSRF_COOKIE) != csrf:
        response.set_cookie(CSRF_COOKIE, csrf, httponly=True, samesite="strict", secure=_https(request), path="/")
    response.headers["Cache-Control"] = "no-store"
    return response


def _https(request: Request) -> bool:
    return request.url.scheme == "https"


def _who(request: Request) -> Principal | Response:
    principal = signed_in(request.scope)
    if principal is None:
        return RedirectResponse("/login?" + urlencode({"next": request.url.path + (
            f"?{request.url.query}" if request.url.query else "")}), status_code=303)
    return principal


def _safe_next(target: str | None) -> str:
    return target if target and target.startswith("/") and not target.startswith("//") else "/"


@router.get("/login")
def login_page(request: Request, next: str = "/") -> Response:
    if request.app.state.auth.dev:
        return RedirectResponse(_safe_next(next), status_code=303)
    return _render(request, "login.html", None, next=_safe_next(next))


@router.post("/login")
async def login(request: Request) -> Response:
    try:
        form = await read_form(request)
    except Refused as exc:
        return _render(request, "login.html", None, exc.status, error=exc.message, next="/")
    settings = request.app.state.settings
    try:
        opened = await run_in_threadpool(request.app.state.auth.sessions.open, form.get("key", "").strip(),
                                         settings.session_s)
    except StoreError as exc:
        return _render(request, "login.html", None, 503, error=str(exc), next=_safe_next(form.get("next")))
    if opened is None:
        return _render(request, "login.html", None, 401, next=_safe_next(form.get("next")),
                       error="that key is unknown or revoked; `teachd keys list` shows the keys")
    token, _ = opened
    response = RedirectResponse(_safe_next(form.get("next")), status_code=303)
    response.set_cookie(SESSION_COOKIE, token, max_age=settings.session_s, httponly=True, samesite="strict",
                        secure=_https(request), path="/")
    return response


@router.post("/logout")
async def logout(request: Request) -> Response:
    try:
        await read_form(request)
    except Refused as exc:
        return _render(request, "error.html", signed_in(request.scope), exc.status, message=exc.message)
    token = session_cookie(request.scope)
    if token is not None and not request.app.state.auth.dev:
        auth = request.app.state.auth
        try:
            await run_in_threadpool(auth.sessions.close, token)
        except StoreError as exc:  # the session is not ended: say so rather than pretend
            return _render(request, "error.html", signed_in(request.scope), 503, message=str(exc))
        auth.forget(token)
    response = RedirectResponse("/login", status_code=303)
    response.delete_cookie(SESSION_COOKIE, path="/")
    return response


def _roster_query(request: Request) -> RosterQuery:
    p = request.query_params

    def number(name: str, default: int, high: int) -> int:
        try:
            return max(0, min(high, int(p.get(name, default))))
        except ValueError:
            return default
    sort = p.get("sort", "id")
    return RosterQuery(q=p.get("q", "")[:200], teacher=p.get("teacher", "")[:64], tag=p.get("tag", "")[:200],
                       flag=p.get("flag", "") if p.get("flag", "") in FLAGS else "",
                       sort=sort if sort in SORTS else "id", desc=p.get("desc") in ("1", "true"),
                       offset=number("offset", 0, 10_000_000), limit=max(1, number("limit", PAGE_SIZE, 500)),
                       cohort=p.get("cohort", "")[:128])


def _links(query: RosterQuery, path: str, total: int) -> dict[str, Any]:
    """URLs of this view with one thing changed: the state of a view lives in its URL."""
    base = {k: v for k, v in (("q", query.q), ("teacher", query.teacher), ("tag", query.tag), ("flag", query.flag),
                              ("cohort", query.cohort), ("sort", query.sort), ("desc", "1" if query.desc else ""))
            if v}

    def url(**change: Any) -> str:
        params = {**base, **change}
        return f"{path}?{urlencode({k: v for k, v in params.items() if v not in ('', None, 0)})}"
    sort_urls = {s: url(sort=s, desc="" if query.sort == s and query.desc else ("1" if query.sort == s else ""),
                        offset=0) for s in SORTS}
    prev = url(offset=max(0, query.offset - query.limit)) if query.offset else None
    after = url(offset=query.offset + query.limit) if query.offset + query.limit < total else None
    return {"sort_urls": sort_urls, "prev": prev, "next": after, "base": base}


@router.get("/")
def roster_page(request: Request) -> Response:
    return _roster(request, "roster.html", block=0)


@router.get("/grid")
def grid_page(request: Request) -> Response:
    return _roster(request, "grid.html", block=-1)


def _roster(request: Request, template: str, block: int) -> Response:
    who = _who(request)
    if isinstance(who, Response):
        return who
    store = request.app.state.store
    query = _roster_query(request)
    if block < 0 and request.query_params.get("block", "").isdigit():
        block = min(100_000, int(request.query_params["block"])) or -1
    view = roster_view(store, who.tenant_id, query, block)
    teachers = sorted({e.row.teacher for e in view.entries} | ({query.teacher} if query.teacher else set()))
    return _render(request, template, who, view=view, query=query, teachers=teachers, flags=FLAGS, block=view.block,
                   activity=_token(store, who), **_links(query, request.url.path, view.total))


def _token(store, who: Principal) -> str:
    students, trials, versions = store.activity(who.tenant_id)
    return f"{students}.{trials}.{versions}"


@router.get("/students/{student_id}")
def student_page(request: Request, student_id: str) -> Response:
    who = _who(request)
    if isinstance(who, Response):
        return who
    store = request.app.state.store
    try:
        return _student(request, who, store, student_id)
    except StoreError as exc:
        return _render(request, "error.html", who, 404 if exc.code == "not-found" else 503, message=str(exc))


def _student(request: Request, who: Principal, store, student_id: str, **extra: Any) -> Response:
    record = store.get_student(who.tenant_id, student_id)
    budget = request.app.state.settings.max_page_bytes
    decisions = [d for page in store.iter_pages(store.list_decisions, who.tenant_id, student_id, -1,
                                                max_bytes=budget) for d in page]
    trials = [t for page in store.iter_pages(store.list_trials, who.tenant_id, student_id, 0, max_bytes=budget)
              for t in page]
    curriculum = record.config["curriculum"]
    levels = curriculum.get("levels") or max([1, *(d.level for d in decisions)])
    outcomes = [(t.seq, t.outcome == "success") for t in trials if t.verdict == "counted"]
    return _render(request, "student.html", who, student=record, levels=levels, curriculum=curriculum,
                   teacher=record.config["teacher"], decisions=decisions, trials=trials[-LAST_TRIALS:][::-1],
                   trial_count=len(trials), sessions=store.session_summaries(who.tenant_id, student_id),
                   level_chart=charts.level_chart(decisions, record.trial_count, levels),
                   success_chart=charts.success_chart(decisions, outcomes, record.trial_count),
                   titles={d.seq: charts.decision_title(d) for d in decisions},
                   can_write=who.allows("write"), activity=_token(store, who), **extra)


@router.post("/students/{student_id}/override")
async def override(request: Request, student_id: str) -> Response:
    who = signed_in(request.scope)
    if who is None:
        return RedirectResponse("/login", status_code=303)
    try:
        form = await read_form(request)
        if not who.allows("write"):
            raise Refused(403, f"this key's scope is {who.scope!r}: an override needs a key made with "
                           "`teachd keys create --scope write`")
        body = _override_body(form, who)
    except Refused as exc:
        return _render(request, "error.html", who, exc.status, message=exc.message)
    try:
        await request.app.state.service.override(who.tenant_id, student_id, body.level, body.reason,
                                                 body.override_id, body.difficulty)
    except StoreError as exc:
        status = {"not-found": 404}.get(exc.code, 409 if exc.code in ("archived", "conflict") else 422)
        return _render(request, "error.html", who, status, message=str(exc))
    return RedirectResponse(f"/students/{student_id}", status_code=303)


def _override_body(form: dict[str, str], who: Principal) -> OverrideCreate:
    """The form as the API's override body (the same checks), the reason saying who and why."""
    person, why = form.get("who", "").strip(), form.get("reason", "").strip()
    if not person or not why:
        raise Refused(422, "say who you are and why you override")
    body: dict[str, Any] = {"reason": f"{person}: {why} (key {who.key_id or 'dev'})",
                            "override_id": form.get("override_id") or None}
    for name, kind in (("level", int), ("difficulty", float)):
        if form.get(name, "").strip():
            try:
                body[name] = kind(form[name])
            except ValueError:
                raise Refused(422, f"{name}: {form[name]!r} is not a number") from None
    try:
        return OverrideCreate.model_validate_json(json.dumps(body))
    except ValidationError as exc:
        raise Refused(422, "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors())
                       ) from None


@router.get("/compare")
def compare_page(request: Request) -> Response:
    who = _who(request)
    if isinstance(who, Response):
        return who
    store = request.app.state.store
    ids = list(dict.fromkeys(s for s in request.query_params.getlist("student") if s))[:50]
    tag, by = request.query_params.get("tag", ""), request.query_params.get("by", "")[:64]
    if tag:
        view = roster_view(store, who.tenant_id, RosterQuery(tag=tag, limit=50))
        ids = list(dict.fromkeys([*ids, *(e.row.student_id for e in view.entries)]))[:50]
    try:
        compared = compare(store, who.tenant_id, ids) if ids else []
    except StoreError as exc:
        return _render(request, "error.html", who, 404, message=str(exc))
    cohorts = request.query_params.get("cohorts") in ("1", "true", "on")
    if cohorts:
        compared += compare_cohorts(store, who.tenant_id)
    if by:
        compared += compare_groups(store, who.tenant_id, by)
    levels = max([2, *(c.levels or max(c.reached, default=1) for c in compared)])
    chart = charts.compare_chart([(c.name, c.reached) for c in compared], levels) if compared else None
    return _render(request, "compare.html", who, compared=compared, chart=chart, ids=ids, tag=tag, by=by,
                   cohorts=cohorts, levels=levels, activity=_token(store, who))


@router.get("/cohorts")
def cohorts_page(request: Request) -> Response:
    who = _who(request)
    if isinstance(who, Response):
        return who
    store = request.app.state.store
    archived = request.query_params.get("archived") in ("1", "true")
    cohorts, after = [], None
    while True:  # every cohort: a tenant has a few (lines, agents), not thousands
        page = store.list_cohorts(who.tenant_id, after=after, limit=MAX_PAGE, include_archived=archived)
        cohorts += page.items
        if (after := page.next_after) is None:
            break
    return _render(request, "cohorts.html", who, cohorts=cohorts, archived=archived, activity=_token(store, who))


@router.get("/cohorts/{cohort_id}")
def cohort_page(request: Request, cohort_id: str) -> Response:
    """A cohort: its prior's history (a chart per parameter: mean ± sd per version) and its students."""
    who = _who(request)
    if isinstance(who, Response):
        return who
    store = request.app.state.store
    try:
        cohort, versions = prior_versions(store, who.tenant_id, cohort_id)
    except StoreError as exc:
        return _render(request, "error.html", who, 404 if exc.code == "not-found" else 503, message=str(exc))
    belief = belief_of(cohort.config)
    bounds = belief.prior_bounds() if belief is not None and versions else {}
    prior_charts = [charts.prior_chart([(v.record.version, v.summary[p]["mean"], v.summary[p]["sd"])
                                        for v in versions], p, *flat_range(bounds, p)[:2]) for p in bounds]
    query = replace(_roster_query(request), cohort=cohort_id)
    view = roster_view(store, who.tenant_id, query)
    return _render(request, "cohort.html", who, cohort=cohort, versions=versions, prior_charts=prior_charts, view=view,
                   query=query, activity=_token(store, who), **_links(query, "/", view.total))
