"""/v1/students/{id}/trials: post a batch; read or export the transcript.

The post carries nearly all the load, one trial per request, so it is a plain
Starlette route (``POST_TRIALS``) in the app's one router, behind the same
middleware stack as every route: FastAPI's per-request machinery (dependency
solving, parameter validation) costs more than the rest of the request on
this route (an empty FastAPI route with a path parameter and one dependency:
~250 us of CPU, against ~110 us for the same as a Starlette route, measured
in-process). It checks what FastAPI would (the student id's pattern, no query
string) with the same helpers and answers the same problems; ``OPERATION`` is
its one declaration in the OpenAPI document.
"""

from __future__ import annotations

import inspect
import re
from typing import Annotated, Any

from fastapi import APIRouter, Query, Request, Response
from fastapi.exceptions import RequestValidationError
from pydantic import ValidationError
from starlette.routing import Route

from ...store import TrialRecord
from ..deps import CallerDep, Limit, StudentId, caller_of, check_student_id, reject_unknown_query
from ..responses import json_response
from ..schemas.common import ID_DESCRIPTION, ID_PATTERN, json_limits, json_path_at
from ..schemas.trials import TrialBatch, TrialList, TrialPublic, TrialsPostedPublic
from .exports import Format, export_content, stream

PATH = "/v1/students/{student_id}/trials"
router = APIRouter(prefix=PATH, tags=["trials"])


async def post_trials(request: Request) -> Response:
    """Append trials in order. A trial id already stored is acknowledged and not applied again (the same id with
    another body is 409, and nothing of the batch is written). Answers with the assignment in force after them;
    `decision_pending` when the teacher had not decided within the server's wait budget (then
    GET .../assignment?wait=S picks the decision up)."""
    student_id = check_student_id(request.path_params["student_id"])
    reject_unknown_query(request)
    caller = caller_of(request, "write")
    # Parsed and validated in one step by pydantic's JSON parser.
    body = await request.body()
    try:
        batch = TrialBatch.model_validate_json(body)
    except ValidationError as exc:
        raise RequestValidationError([_located(e, body) for e in exc.errors()]) from None
    posted = await caller.service.post_trials(caller.tenant_id, student_id, [t.record() for t in batch.trials],
                                              batch.block_end)
    return json_response(TrialsPostedPublic.of(posted, await caller.service.delivery(caller.tenant_id, student_id)))


_PARSER_DEPTH = re.compile(r"recursion limit exceeded at line (\d+) column (\d+)")


def _located(error: Any, body: bytes) -> dict[str, Any]:
    """A validation error as the problem lists it. The JSON parser gives up on nesting past its own limit
    (about 200 levels) before the models can check theirs: that error is said as theirs, naming the trial's field
    (``trials.3.params``) and the limit, not as "invalid JSON" at a column."""
    found = _PARSER_DEPTH.search(str(error.get("msg", ""))) if error.get("type") == "json_invalid" else None
    if found is None:
        return {**error, "loc": ("body", *error.get("loc", ()))}
    line, column = int(found[1]), int(found[2])
    offset = sum(len(text) + 1 for text in body.split(b"\n")[:line - 1]) + column - 1
    path = json_path_at(body, offset)
    field, inner = path[:3], len(path) - 3  # trials, index, field; then the levels within the field
    depth = json_limits().depth
    return {"loc": ("body", *field), "type": "json_too_deep",
            "msg": f"nested over {inner} deep; at most {depth} levels (TEACHD_MAX_JSON_DEPTH)"}


class _NamedRoute(Route):
    """A Starlette route that puts itself in the scope, as FastAPI's router does for its own routes only: the
    metrics (and 405's Allow) read the route template from there."""

    async def handle(self, scope, receive, send) -> None:
        scope["route"] = self
        await super().handle(scope, receive, send)


POST_TRIALS = _NamedRoute(PATH, post_trials, methods=["POST"], name="post_trials")

#: The route's operation in the OpenAPI document (``openapi.build`` adds it; its schemas are components).
OPERATION: dict[str, Any] = {
    "tags": ["trials"], "summary": "Post Trials", "description": inspect.cleandoc(post_trials.__doc__ or ""),
    "operationId": "post_trials",
    "parameters": [{"name": "student_id", "in": "path", "required": True,
                    "schema": {"type": "string", "pattern": ID_PATTERN, "title": "Student Id",
                               "description": f"the client's id of the student: {ID_DESCRIPTION}"},
                    "description": f"the client's id of the student: {ID_DESCRIPTION}"}],
    "requestBody": {"required": True,
                    "content": {"application/json": {"schema": {"$ref": "#/components/schemas/TrialBatch"}}}},
    "responses": {"200": {"description": "Successful Response", "content": {"application/json": {
        "schema": {"$ref": "#/components/schemas/TrialsPostedPublic"}}}}},
}


@router.get("", operation_id="list_trials", response_model=TrialList,
            responses={200: {"content": export_content(TrialList)}})
def list_trials(student_id: StudentId, caller: CallerDep, request: Request,
                after: Annotated[int, Query(ge=0, le=2**31 - 1, description="last seq of the previous page")] = 0,
                limit: Limit = 100,
                format: Annotated[Format, Query(description="json: one page; jsonl or csv: every trial after "
                                                "`after`, streamed")] = "json"):
    """The transcript, oldest first. A page ends at `limit` trials or when it carries about the server's page
    budget (TEACHD_MAX_PAGE_BYTES), whichever comes first; `next_after` continues."""
    budget = request.app.state.settings.max_page_bytes
    if format != "json":
        pages = caller.store.iter_pages(caller.store.list_trials, caller.tenant_id, student_id, after,
                                        max_bytes=budget)
        return stream(pages, TrialRecord, format, f"{student_id}-trials")
    page = caller.store.list_trials(caller.tenant_id, student_id, after=after, limit=limit, max_bytes=budget)
    return json_response(TrialList(items=[TrialPublic.of(t) for t in page.items], count=page.count,
                                   next_after=page.next_after))
