"""/v1/students: create or confirm, read, list, archive (POST .../archive) and unarchive; the engine snapshot."""

from __future__ import annotations

import json
from typing import Annotated

from fastapi import APIRouter, Query, Request, Response

from ..deps import AdminDep, CallerDep, Limit, StudentId, WriterDep
from ..responses import json_response
from ..schemas.common import ID_PATTERN
from ..schemas.students import EngineSnapshot, StudentCreate, StudentList, StudentPublic

router = APIRouter(prefix="/v1/students", tags=["students"])


@router.put("/{student_id}", operation_id="put_student", response_model=StudentPublic,
            responses={201: {"model": StudentPublic, "description": "created"},
                       200: {"description": "already there with the same body: nothing changed"}})
async def put_student(student_id: StudentId, body: StudentCreate, caller: WriterDep) -> Response:
    """Create the student, or confirm it: the same body again is a no-op (200), another body is 409. In a `cohort`:
    the cohort's config applies, and the student starts from the cohort's current prior (`prior_version`)."""
    service = caller.service
    if body.cohort is None:
        record, created = await service.create_student(caller.tenant_id, student_id, body.config(student_id),
                                                       body.metadata)
    else:
        record, created = await service.create_cohort_student(caller.tenant_id, student_id, body.cohort,
                                                              body.given(student_id), body.metadata)
    return json_response(StudentPublic.of(record), 201 if created else 200)


@router.get("/{student_id}", operation_id="get_student", response_model=StudentPublic)
def get_student(student_id: StudentId, caller: CallerDep) -> Response:
    """The student, its config (every default explicit) and its current assignment."""
    return json_response(StudentPublic.of(caller.store.get_student(caller.tenant_id, student_id)))


@router.get("/{student_id}/engine", operation_id="get_engine", response_model=EngineSnapshot)
async def get_engine(student_id: StudentId, caller: CallerDep) -> Response:
    """The student's config and engine state, for a client that runs the same engine itself while the daemon is
    unreachable (a rig's local engine): decisions are a pure function of these and the trials that follow."""
    head = await caller.store.head(caller.tenant_id, student_id)
    config = await caller.store.read_async(caller.store.student_config, head.pk)
    return json_response(EngineSnapshot(config=config, state=json.loads(head.state), trial_count=head.judged,
                                        appended=head.appended, version=head.version))


@router.get("", operation_id="list_students", response_model=StudentList)
def list_students(caller: CallerDep, request: Request,
                  after: Annotated[str | None, Query(pattern=ID_PATTERN, description="last student_id of the "
                                                     "previous page")] = None,
                  limit: Limit = 100,
                  archived: Annotated[bool, Query(description="include archived students")] = False,
                  cohort: Annotated[str | None, Query(pattern=ID_PATTERN, description="only the students of this "
                                                      "cohort")] = None
                  ) -> Response:
    """The tenant's students, by id. A page ends at `limit` students or when it carries about the server's page
    budget (TEACHD_MAX_PAGE_BYTES), whichever comes first; `next_after` continues."""
    page = caller.store.list_students(caller.tenant_id, after=after, limit=limit, include_archived=archived,
                                      max_bytes=request.app.state.settings.max_page_bytes, cohort_id=cohort)
    return json_response(StudentList(items=[StudentPublic.of(r) for r in page.items], count=page.count,
                                     next_after=page.next_after))


# A POST, not DELETE: an archived student's data stays readable where it was, and after a DELETE it could not be
# (a read after DELETE answers 404, as schemathesis's use-after-free check holds).
@router.post("/{student_id}/archive", operation_id="archive_student", response_model=StudentPublic)
async def archive_student(student_id: StudentId, caller: AdminDep) -> Response:
    """Archive the student: its data stays readable; it takes no more trials; its id is not reused. Idempotent:
    archiving an archived student answers it as it is."""
    return json_response(StudentPublic.of(await caller.service.archive_student(caller.tenant_id, student_id)))


@router.post("/{student_id}/unarchive", operation_id="unarchive_student", response_model=StudentPublic)
async def unarchive_student(student_id: StudentId, caller: AdminDep) -> Response:
    """Undo an archive: the student takes trials again, its data as it was; `last_archived_at` and
    `unarchived_at` record both. Idempotent: unarchiving a student that is not archived answers it as it is."""
    return json_response(StudentPublic.of(await caller.service.unarchive_student(caller.tenant_id, student_id)))
