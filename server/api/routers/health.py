"""/livez, /readyz and /metrics: for process supervisors, load balancers and Prometheus (no key)."""

from __future__ import annotations

from fastapi import APIRouter, Request, Response
from pydantic import BaseModel
from starlette.concurrency import run_in_threadpool

from ... import metrics
from ...store import StoreError
from ..problems import MEDIA_TYPE, ProblemError
from ..schemas.common import Problem

router = APIRouter(tags=["health"])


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
        revision = await run_in_threadpool(request.app.state.store.check_schema)
    except StoreError as exc:
        raise ProblemError(503, "not-ready", exc.message) from None
    return Health(status="ready", schema_revision=revision)


@router.get("/metrics", operation_id="metrics",
            responses={200: {"content": {"text/plain": {"schema": {"type": "string"}}},
                             "description": "Prometheus text exposition"}})
async def prometheus_metrics() -> Response:
    """Request counts and latencies, trials, decisions, engine and lock times."""
    body, content_type = metrics.render()
    return Response(body, media_type=content_type)
