"""/v1/students/{id}/trials: post a batch; read or export the transcript."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, Response

from ...store import Store, TrialRecord
from ..deps import CallerDep, Limit, StudentId
from ..responses import json_response
from ..schemas.trials import TrialBatch, TrialList, TrialPublic, TrialsPostedPublic
from .exports import Format, export_content, stream

router = APIRouter(prefix="/v1/students/{student_id}/trials", tags=["trials"])


@router.post("", operation_id="post_trials", response_model=TrialsPostedPublic)
async def post_trials(student_id: StudentId, body: TrialBatch, caller: CallerDep
                      ) -> Response:
    """Append trials in order. A trial id already stored is acknowledged and not applied again (the same id with
    another body is 409, and nothing of the batch is written). Answers with the assignment in force after them."""
    return json_response(await post_batch(caller.store, caller.tenant_id, student_id, body))


async def post_batch(store: Store, tenant_id: int, student_id: str, batch: TrialBatch) -> TrialsPostedPublic:
    """The work of a trial post, for this route and for ``server.api.hot``: awaited on the loop, run by the
    store's writer (never blocks the loop; see server.store.writer)."""
    tx = store.post_trials_tx(tenant_id, student_id, [t.record() for t in batch.trials], batch.block_end)
    return TrialsPostedPublic.of(await store.write_async(tx))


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
