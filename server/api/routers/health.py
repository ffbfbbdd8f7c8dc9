"""/livez, /readyz and /metrics: for process supervisors, load balancers and Prometheus (no key)."""

from __future__ import annotations

import asyncio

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
                             "description": "Prometheus text exposition"}})
async def prometheus_metrics() -> Response:
    """Request counts and latencies, trials, decisions, engine and lock times."""
    body, content_type = metrics.render()
    return Response(body, media_type=content_type)
