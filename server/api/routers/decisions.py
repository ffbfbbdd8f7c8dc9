"""/v1/students/{id}/assignment, /override, /block-end and /decisions."""

from __future__ import annotations

from functools import partial
from typing import Annotated

from fastapi import APIRouter, Query, Request, Response

from ...teaching.engine import DecisionRecord
from ..deps import CallerDep, Limit, StudentId, WriterDep
from ..responses import json_response
from ..schemas.assignment import (
    AssignmentPublic,
    BlockEndCreate,
    DecisionList,
    DecisionPublic,
    OverrideCreate,
)
from .exports import Format, export_content, stream

router = APIRouter(prefix="/v1/students/{student_id}", tags=["decisions"])


MAX_WAIT_S = 60.0


@router.get("/assignment", operation_id="get_assignment", response_model=AssignmentPublic)
async def get_assignment(student_id: StudentId, caller: CallerDep,
                         wait: Annotated[float, Query(ge=0, le=MAX_WAIT_S, description="seconds to wait for a "
                                                      "pending decision (trials stored but not yet judged) before "
                                                      "answering; 0: answer at once")] = 0) -> Response:
    """The level to run next, the decision that set it, and what it rested on; `decision_pending` while trials
    await the teacher."""
    decision, pending, delivery = await caller.service.assigned(caller.tenant_id, student_id, wait)
    return json_response(AssignmentPublic.of(decision, delivery, pending))


@router.post("/override", operation_id="post_override", response_model=AssignmentPublic)
async def post_override(student_id: StudentId, body: OverrideCreate, caller: WriterDep) -> Response:
    """A trainer sets the level (continuous curricula: or the difficulty, taken at its grid level), with a reason.
    Recorded as a decision; the teacher continues from it; outcomes pending on the old level are dropped. A
    repeated override_id is applied once."""
    decision = await caller.service.override(caller.tenant_id, student_id, body.level, body.reason,
                                             body.override_id, body.difficulty)
    return json_response(AssignmentPublic.of(decision, await caller.service.delivery(caller.tenant_id, student_id)))


@router.post("/block-end", operation_id="post_block_end", response_model=AssignmentPublic)
async def post_block_end(student_id: StudentId, body: BlockEndCreate, caller: WriterDep) -> Response:
    """The end of a block (an RL rollout, a session): the teacher decides now on the counted outcomes pending,
    even fewer than decide_every; the decision's reason is "block end". None pending: nothing changes. Trials
    may carry the mark instead (`block_end` on POST .../trials). A repeated block_end_id is applied once."""
    decision = await caller.service.end_block(caller.tenant_id, student_id, body.block_end_id)
    return json_response(AssignmentPublic.of(decision, await caller.service.delivery(caller.tenant_id, student_id)))


@router.get("/decisions", operation_id="list_decisions", response_model=DecisionList,
            responses={200: {"content": export_content(DecisionList)}})
def list_decisions(student_id: StudentId, caller: CallerDep, request: Request,
                   after: Annotated[int | None, Query(ge=0, le=2**31 - 1, description="last seq of the previous "
                                                      "page; omit to start at decision 0")] = None,
                   limit: Limit = 100,
                   format: Annotated[Format, Query(description="json: one page; jsonl or csv: every decision "
                                                   "after `after`, streamed")] = "json",
                   superseded: Annotated[bool, Query(description="include the decisions a void superseded, marked, "
                                                     "in the order stored; `after` is then the `next_after` of "
                                                     "that order, not a seq")] = False):
    """Every decision in force, oldest first: 0 is the first assignment. A void's superseded decisions are kept,
    and listed with `?superseded=true`."""
    start = -1 if after is None else after
    budget = request.app.state.settings.max_page_bytes
    lister = partial(caller.store.list_decisions, superseded=superseded)
    if format != "json":
        pages = caller.store.iter_pages(lister, caller.tenant_id, student_id, start, max_bytes=budget)
        return stream(pages, DecisionRecord, format, f"{student_id}-decisions")
    page = lister(caller.tenant_id, student_id, after=start, limit=limit, max_bytes=budget)
    return json_response(DecisionList(items=[DecisionPublic.of(d) for d in page.items], count=page.count,
                                      next_after=page.next_after))
