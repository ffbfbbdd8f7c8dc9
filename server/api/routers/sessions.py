"""What a lab analyses: a student's sessions summarised (``/v1/students/{id}/sessions``), and every trial of the
tenant's students (``/v1/trials``), exported."""

from __future__ import annotations

import re
from dataclasses import fields
from datetime import UTC, datetime
from typing import Annotated, Literal

from fastapi import APIRouter, Query, Request, Response
from fastapi.exceptions import RequestValidationError

from ...store import ExportedTrial, SessionSummary
from ..deps import CallerDep, StudentId
from ..responses import json_response
from ..schemas.sessions import SessionList, SessionPublic
from .exports import export_content, stream
from .parquet import require_pyarrow

router = APIRouter(tags=["exports"])

#: The columns of a tenant's export: a trial with whose it is and where to go on from (``cursor``).
TENANT_COLUMNS = [f.name for f in fields(ExportedTrial)]
_CURSOR = re.compile(r"\d{1,18}")
#: A cursor, or an ISO 8601 date or time (a zone only with a time); one outside the calendar is a 422 too.
SINCE_PATTERN = r"^(\d{1,18}|\d{4}-\d{2}-\d{2}([T ]\d{2}:\d{2}(:\d{2}(\.\d{1,6})?)?(Z|[+-]\d{2}:?\d{2})?)?)$"


@router.get("/v1/students/{student_id}/sessions", operation_id="list_sessions", response_model=SessionList,
            responses={200: {"content": {"application/json": {
                "schema": {"$ref": "#/components/schemas/SessionList"}},
                "text/csv": {"schema": {"type": "string"}, "description": "a header row, then one row each"}}}})
def list_sessions(student_id: StudentId, caller: CallerDep,
                  format: Annotated[Literal["json", "csv"], Query(description="json or csv")] = "json"
                  ) -> Response:
    """Per session of the student's trials (their `session_id`): trials, successes, failures, omissions,
    aborts (a voided trial is among the trials and in none of these), the trials counted and their success
    rate, the off-level trials, the level range, the decisions in force made after them (and the decrements
    among them), the overrides, the first and last trial time, the rigs."""
    summaries = caller.store.session_summaries(caller.tenant_id, student_id)
    if format == "csv":
        return stream(iter([summaries]), SessionSummary, "csv", f"{student_id}-sessions")
    return json_response(SessionList(items=[SessionPublic.of(s) for s in summaries], count=len(summaries)))


@router.get("/v1/trials", operation_id="export_trials", response_class=Response,
            responses={200: {"description": "every trial since `since`, streamed",
                             "content": export_content(None, parquet=True)}})
def export_trials(caller: CallerDep, request: Request,
                  since: Annotated[str | None, Query(pattern=SINCE_PATTERN, description=(
                      "where to start: a `cursor` (the last row's of an earlier export: the trials stored after "
                      "it), or an ISO 8601 time (the trials received then or later; without a zone, UTC); omit "
                      "for every trial"))] = None,
                  format: Annotated[Literal["jsonl", "csv", "parquet"], Query(
                      description="jsonl, csv, or parquet (needs pyarrow on the server)")] = "jsonl") -> Response:
    """Every trial of the tenant's students (archived ones too), in the order they were stored, one row each
    with `student_id`, `session_id` and `trial_index` (see GET .../trials); streamed page by page within the
    server's page budget (TEACHD_MAX_PAGE_BYTES). `cursor` increases down the export: pass the last one as
    `since` to fetch only what came after. On PostgreSQL with several writers, a trial whose write was still
    committing when an export ran can carry a lower cursor than the last one read: a reader that polls and
    must miss none passes a time a few seconds before its previous poll instead, and drops the rows it has by
    (`student_id`, `seq`)."""
    after, start = _since(since)
    if format == "parquet":
        require_pyarrow()
    pages = caller.store.export_pages(caller.tenant_id, after=after, since=start,
                                      max_bytes=request.app.state.settings.max_page_bytes)
    return stream(pages, ExportedTrial, format, "trials", TENANT_COLUMNS)


def _since(since: str | None) -> tuple[int, datetime | None]:
    """``since`` as (the row id to go on after, the earliest time received)."""
    if since is None:
        return 0, None
    if _CURSOR.fullmatch(since):
        return int(since), None
    try:
        start = datetime.fromisoformat(since)
    except ValueError:
        raise RequestValidationError([{"loc": ("query", "since"), "type": "value_error", "input": since,
                                       "msg": "give a cursor (digits) or an ISO 8601 time, like "
                                       "2026-01-05T09:00:00Z"}]) from None
    return 0, start if start.tzinfo is not None else start.replace(tzinfo=UTC)
