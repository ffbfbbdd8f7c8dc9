"""/livez, /readyz and /metrics: for process supervisors, load balancers and Prometheus (no key).

``/metrics`` tells how the host is used (routes, request rates, latencies, the tenants' load as a whole): it
answers a client on loopback (an agent on the host, a scrape through an SSH tunnel), and anyone else only with
``Authorization: Bearer <TEACHD_METRICS_TOKEN>`` when that setting is set. Behind a proxy the client is the one
it forwards (uvicorn takes ``X-Forwarded-For`` from the trusted proxy), so the proxy's own address never
counts as loopback for the internet's requests.
"""

from __future__ import annotations

import asyncio
import hmac
import ipaddress

from fastapi import APIRouter, Request, Response
from pydantic import BaseModel
from starlette.concurrency import run_in_threadpool

from ... import metrics
from ...store import StoreError
from ..problems import MEDIA_TYPE, ProblemError
from ..schemas.common import Problem

router = APIRouter(tags=["health"])
#: /readyz answers within this, whatever the database does (a load balancer's probe has a timeout of its own).
READY_BUDGET_S = 0.75


class Health(BaseModel):
    status: str
    schema_revision: str | None = None


@router.get("/livez", operation_id="livez", response_model=Health, response_model_exclude_none=True)
async def livez() -> Health:
    """The process is up and serving (says nothing of the database)."""
    return Health(status="alive")


@router.get("/readyz", operation_id="readyz", response_model=Health,
            responses={503: {"model": Problem, "content": {MEDIA_TYPE: {}},
                             "description": "the database is unreachable or its schema is not this teachd's"}})
async def readyz(request: Request) -> Health:
    """Ready for traffic: the database answers and its schema is this version's."""
    try:
        revision = await asyncio.wait_for(asyncio.shield(_schema_check(request.app.state)), READY_BUDGET_S)
    except TimeoutError:
        raise ProblemError(503, "not-ready", f"the database did not answer within {READY_BUDGET_S:g} s") from None
    except StoreError as exc:
        raise ProblemError(503, "not-ready", exc.message) from None
    return Health(status="ready", schema_revision=revision)


def _schema_check(state) -> asyncio.Future:
    """The schema check in flight, or a new one: probes that come while the database is slow wait for the same
    check (bounded by the store's own deadline) rather than pile up a thread each."""
    check = getattr(state, "readiness_check", None)
    if check is None or check.done():
        check = state.readiness_check = asyncio.ensure_future(run_in_threadpool(state.store.check_schema))
        check.add_done_callback(lambda f: f.cancelled() or f.exception())  # retrieved, even if no one waits
    return check


@router.get("/metrics", operation_id="metrics",
            responses={200: {"content": {"text/plain": {"schema": {"type": "string"}}},
                             "description": "Prometheus text exposition"},
                       403: {"model": Problem, "content": {MEDIA_TYPE: {}},
                             "description": "the client is not on loopback and sent no valid metrics token "
                             "(code metrics-restricted)"}})
async def prometheus_metrics(request: Request) -> Response:
    """Request counts and latencies, trials, decisions, engine and lock times (loopback, or TEACHD_METRICS_TOKEN)."""
    if not _may_scrape(request):
        raise ProblemError(403, "metrics-restricted", "/metrics answers clients on loopback only; to scrape "
                           "from elsewhere set TEACHD_METRICS_TOKEN on the server and send "
                           "`Authorization: Bearer <that token>`")
    body, content_type = metrics.render()
    return Response(body, media_type=content_type)


def _may_scrape(request: Request) -> bool:
    token = request.app.state.settings.metrics_token
    if token:
        scheme, _, sent = request.headers.get("authorization", "").partition(" ")
        if scheme.lower() == "bearer" and hmac.compare_digest(sent.strip().encode(), token.encode()):
            return True
    return _is_loopback(request.client.host if request.client else None)


def _is_loopback(host: str | None) -> bool:
    try:
        address = ipaddress.ip_address(host or "")
    except ValueError:
        return False
    mapped = getattr(address, "ipv4_mapped", None)
    return (mapped or address).is_loopback
