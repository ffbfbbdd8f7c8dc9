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
from dataclasses import fields
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Query, Request, Response
from fastapi.exceptions import RequestValidationError
from pydantic import ValidationError
from starlette.routing import Route

from ...store import ExportedTrial
from ..deps import CallerDep, Limit, StudentId, caller_of, check_student_id, reject_unknown_query
from ..responses import json_response
from ..schemas.common import ID_DESCRIPTION, ID_PATTERN, json_limits, json_path_at
from ..schemas.trials import TrialBatch, TrialCreate, TrialList, TrialPublic, posted_json
from .exports import export_content, stream
from .parquet import require_pyarrow

PATH = "/v1/students/{student_id}/trials"
EXPORT_FIELDS = [f.name for f in fields(ExportedTrial)]
router = APIRouter(prefix=PATH, tags=["trials"])


async def post_trials(request: Request) -> Response:
    """Append trials in order. A trial id already stored is acknowledged and not applied again (the same id with
    another body is 409, and nothing of the batch is written). Answers with the assignment in force after them
    and, per trial, its verdict and (when it did not count) the reason in words; `decision_pending` when the
    teacher had not decided within the server's wait budget (the verdicts are null then; GET
    .../assignment?wait=S picks the decision up, GET .../trials the verdicts). The body is JSON, sent with
    `Content-Type: application/json` (else 415)."""
    student_id = check_student_id(request.path_params["student_id"])
    reject_unknown_query(request)
    caller = caller_of(request, "write")
    # Parsed and validated in one step by pydantic's JSON parser.
    body = await request.body()
    try:
        batch = TrialBatch.model_validate_json(body)
    except ValidationError as exc:
        errors = exc.errors()
        raise RequestValidationError(_misshapen(errors) or [_located(e, body) for e in errors]) from None
    posted = await caller.service.post_trials(caller.tenant_id, student_id, [t.record() for t in batch.trials],
                                              batch.block_end)
    answer = posted_json(posted, await caller.service.delivery(caller.tenant_id, student_id))
    return Response(answer, media_type="application/json")


_TRIAL_FIELDS = frozenset(TrialCreate.model_fields)
_EXPECTED = 'expected {"trials": [ ... ]}'
_TRIAL_ID = ("trial_id is the trial's own id, fixed before the first attempt (session:trial number, a UUID): a "
             "retry that resends it is acknowledged, never counted twice")


def _misshapen(errors: list[Any]) -> list[dict[str, Any]] | None:
    """The body's shape said as such (only on the refusal path): a bare list, or one trial, where the batch
    object is expected, is one error, not one per field the batch lacks or the trial has."""
    top = next((e for e in errors if tuple(e.get("loc", ())) in ((), ("trials",))
                and e.get("type") in ("model_type", "missing", "list_type")), None)
    if top is None:
        return None
    value = top.get("input")
    if top["type"] == "list_type":
        if not isinstance(value, dict):
            return None
        return [{"loc": ("body", "trials"), "type": "trials_expected",
                 "msg": f"one object where a list is expected; {_EXPECTED}: send \"trials\": [<the trial>]"}]
    if isinstance(value, list):
        msg = f"a bare list; {_EXPECTED}: put the list under \"trials\""
    elif isinstance(value, dict) and value.keys() & _TRIAL_FIELDS:
        msg = f"one trial; {_EXPECTED}: send {{\"trials\": [<the trial>]}}"
    elif top["type"] == "model_type":
        msg = f"a JSON {type(value).__name__}; {_EXPECTED}"
    else:
        return None  # an object without trials: the usual "trials: Field required" says it
    return [{"loc": ("body",), "type": "trials_expected", "msg": msg}]


_PARSER_DEPTH = re.compile(r"recursion limit exceeded at line (\d+) column (\d+)")


def _located(error: Any, body: bytes) -> dict[str, Any]:
    """A validation error as the problem lists it. The JSON parser gives up on nesting past its own limit
    (about 200 levels) before the models can check theirs: that error is said as theirs, naming the trial's field
    (``trials.3.params``) and the limit, not as "invalid JSON" at a column."""
    found = _PARSER_DEPTH.search(str(error.get("msg", ""))) if error.get("type") == "json_invalid" else None
    if found is None:
        loc = error.get("loc", ())
        if error.get("type") == "missing" and loc[-1:] == ("trial_id",):
            error = {**error, "msg": f"Field required: {_TRIAL_ID}"}
        return {**error, "loc": ("body", *loc)}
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


#: The columns of a student's export: the tenant's but the cursor (a student's export goes on from a seq).
EXPORT_COLUMNS = [name for name in EXPORT_FIELDS if name != "cursor"]


@router.get("", operation_id="list_trials", response_model=TrialList,
            responses={200: {"content": export_content(TrialList, parquet=True)}})
def list_trials(student_id: StudentId, caller: CallerDep, request: Request,
                after: Annotated[int, Query(ge=0, le=2**31 - 1, description="last seq of the previous page")] = 0,
                limit: Limit = 100,
                format: Annotated[Literal["json", "jsonl", "csv", "parquet"], Query(
                    description="json: one page; jsonl, csv or parquet (needs pyarrow on the server): every "
                    "trial after `after`, streamed")] = "json"):
    """The transcript, oldest first. A page ends at `limit` trials or when it carries about the server's page
    budget (TEACHD_MAX_PAGE_BYTES), whichever comes first; `next_after` continues.

    The exports (jsonl, csv, parquet) have a column each for `student_id`, `seq` (the position in the
    transcript), `session_id`, `trial_index` (the position among the student's trials of the same session,
    from 1; the trials without a session count as one, so there it equals `seq`), the outcome and the
    `verdict`; `params` is one JSON text column."""
    budget = request.app.state.settings.max_page_bytes
    if format != "json":
        if format == "parquet":
            require_pyarrow()
        pages = caller.store.export_pages(caller.tenant_id, student_id, after=after, max_bytes=budget)
        return stream(pages, ExportedTrial, format, f"{student_id}-trials", EXPORT_COLUMNS)
    page = caller.store.list_trials(caller.tenant_id, student_id, after=after, limit=limit, max_bytes=budget)
    return json_response(TrialList(items=[TrialPublic.of(t) for t in page.items], count=page.count,
                                   next_after=page.next_after))
