"""/v1/students/{id}/trials: post a batch; read or export the transcript."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, Request, Response
from fastapi.exceptions import RequestValidationError
from pydantic import ValidationError

from ...store import TrialRecord
from ..deps import CallerDep, Limit, StudentId
from ..responses import json_response
from ..schemas.trials import TrialBatch, TrialList, TrialPublic, TrialsPostedPublic
from .exports import Format, export_content, stream

router = APIRouter(prefix="/v1/students/{student_id}/trials", tags=["trials"])

#: The body, declared here because the route parses it itself (``TrialBatch`` is in the document's schemas).
_BODY = {"requestBody": {"required": True, "content": {"application/json": {
    "schema": {"$ref": "#/components/schemas/TrialBatch"}}}}}


@router.post("", operation_id="post_trials", response_model=TrialsPostedPublic, openapi_extra=_BODY)
async def post_trials(student_id: StudentId, request: Request, caller: CallerDep) -> Response:
    """Append trials in order. A trial id already stored is acknowledged and not applied again (the same id with
    another body is 409, and nothing of the batch is written). Answers with the assignment in force after them;
    `decision_pending` when the teacher had not decided within the server's wait budget (then
    GET .../assignment?wait=S picks the decision up)."""
    # The busiest route: the body is parsed and validated in one step (pydantic's JSON parser), not as FastAPI's
    # body parameter would (json.loads, then validation of the Python objects).
    try:
        batch = TrialBatch.model_validate_json(await request.body())
    except ValidationError as exc:
        raise RequestValidationError([{**e, "loc": ("body", *e.get("loc", ()))} for e in exc.errors()]) from None
    posted = await caller.service.post_trials(caller.tenant_id, student_id, [t.record() for t in batch.trials],
                                              batch.block_end)
    return json_response(TrialsPostedPublic.of(posted))


@router.get("", operation_id="list_trials", response_model=TrialList,
            responses={200: {"content": export_content(TrialList)}})
def list_trials(student_id: StudentId, caller: CallerDep,
                after: Annotated[int, Query(ge=0, le=2**31 - 1, description="last seq of the previous page")] = 0,
                limit: Limit = 100,
                format: Annotated[Format, Query(description="json: one page; jsonl or csv: every trial after "
                                                "`after`, streamed")] = "json"):
    """The transcript, oldest first."""
    if format != "json":
        pages = caller.store.iter_pages(caller.store.list_trials, caller.tenant_id, student_id, after)
        return stream(pages, TrialRecord, format, f"{student_id}-trials")
    page = caller.store.list_trials(caller.tenant_id, student_id, after=after, limit=limit)
    return json_response(TrialList(items=[TrialPublic.of(t) for t in page.items], count=page.count,
                                   next_after=page.next_after))
