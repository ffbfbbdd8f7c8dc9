"""/v1/students/{id}/trials/{trial_id}/void: corrections, with an audit trail (unarchiving is in ``students``)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, Response

from ..deps import StudentId, WriterDep
from ..responses import json_response
from ..schemas.common import ID_DESCRIPTION, ID_PATTERN
from ..schemas.corrections import VoidCreate, VoidedPublic

router = APIRouter(prefix="/v1/students/{student_id}", tags=["corrections"])
TrialId = Annotated[str, Path(pattern=ID_PATTERN, description=f"the client's id of the trial: {ID_DESCRIPTION}")]


@router.post("/trials/{trial_id}/void", operation_id="void_trial", response_model=VoidedPublic)
async def void_trial(student_id: StudentId, trial_id: TrialId, body: VoidCreate, caller: WriterDep) -> Response:
    """Void a wrongly entered trial: it stays in the transcript, marked (when, by whom, why; verdict `voided`),
    and no longer counts. The decisions after it are recomputed by replaying the corrected transcript; those they
    replace are kept, marked superseded (`GET .../decisions?superseded=true`). The same void again (same reason)
    answers the same; another reason for a voided trial is 409. Unknown trial: 404; archived student: 409."""
    voided, assignment, pending = await caller.service.void_trial(
        caller.tenant_id, student_id, trial_id, body.reason, body.by or caller.principal.key_id)
    delivery = await caller.service.delivery(caller.tenant_id, student_id)
    return json_response(VoidedPublic.of(voided, assignment, pending, delivery))
