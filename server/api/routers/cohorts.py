"""/v1/cohorts: create or confirm, read, list, archive and unarchive a cohort; its prior, and a refit now."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, Query, Response

from ...service.cohorts import prior_versions, summarised
from ..deps import CallerDep, Limit, WriterDep
from ..responses import json_response
from ..schemas.cohorts import CohortCreate, CohortList, CohortPublic, PriorPublic, PriorVersionPublic
from ..schemas.common import ID_DESCRIPTION, ID_PATTERN

router = APIRouter(prefix="/v1/cohorts", tags=["cohorts"])
CohortId = Annotated[str, Path(pattern=ID_PATTERN, description=f"the client's id of the cohort: {ID_DESCRIPTION}")]


@router.put("/{cohort_id}", operation_id="put_cohort", response_model=CohortPublic,
            responses={201: {"model": CohortPublic, "description": "created"},
                       200: {"description": "already there with the same body: nothing changed"}})
async def put_cohort(cohort_id: CohortId, body: CohortCreate, caller: WriterDep) -> Response:
    """Create the cohort, or confirm it: the same body again is a no-op (200), another body is 409. Then create its
    students with `PUT /v1/students/{id}` and `"cohort": "<this id>"`."""
    record, created = await caller.service.put_cohort(caller.tenant_id, cohort_id, body.shared(), body.refit_every,
                                                      body.metadata)
    return json_response(CohortPublic.of(record), 201 if created else 200)


@router.get("/{cohort_id}", operation_id="get_cohort", response_model=CohortPublic)
def get_cohort(cohort_id: CohortId, caller: CallerDep) -> Response:
    """The cohort: its shared config (every default explicit), its students counted, its prior's version."""
    return json_response(CohortPublic.of(caller.store.get_cohort(caller.tenant_id, cohort_id)))


@router.get("", operation_id="list_cohorts", response_model=CohortList)
def list_cohorts(caller: CallerDep,
                 after: Annotated[str | None, Query(pattern=ID_PATTERN, description="last cohort_id of the "
                                                    "previous page")] = None,
                 limit: Limit = 100,
                 archived: Annotated[bool, Query(description="include archived cohorts")] = False) -> Response:
    """The tenant's cohorts, by id; `next_after` continues. Their students: `GET /v1/students?cohort=ID`."""
    page = caller.store.list_cohorts(caller.tenant_id, after=after, limit=limit, include_archived=archived)
    return json_response(CohortList(items=[CohortPublic.of(r) for r in page.items], count=page.count,
                                    next_after=page.next_after))


@router.post("/{cohort_id}/archive", operation_id="archive_cohort", response_model=CohortPublic)
async def archive_cohort(cohort_id: CohortId, caller: WriterDep) -> Response:
    """Archive the cohort: it takes no new students; its students, their trials and its prior stay as they are
    (its prior can still be fit). Idempotent."""
    return json_response(CohortPublic.of(await caller.service.archive_cohort(caller.tenant_id, cohort_id)))


@router.post("/{cohort_id}/unarchive", operation_id="unarchive_cohort", response_model=CohortPublic)
async def unarchive_cohort(cohort_id: CohortId, caller: WriterDep) -> Response:
    """Undo an archive: the cohort takes new students again. Idempotent."""
    return json_response(CohortPublic.of(await caller.service.archive_cohort(caller.tenant_id, cohort_id, False)))


@router.get("/{cohort_id}/prior", operation_id="get_cohort_prior", response_model=PriorPublic)
def get_cohort_prior(cohort_id: CohortId, caller: CallerDep) -> Response:
    """The cohort's current prior (what new students start from), summarised per parameter in natural units, the
    students it was fit on, and every version before it."""
    _, versions = prior_versions(caller.store, caller.tenant_id, cohort_id)
    return json_response(PriorPublic.of(cohort_id, versions))


@router.post("/{cohort_id}/prior/fit", operation_id="fit_cohort_prior", response_model=PriorVersionPublic,
             status_code=201, responses={409: {"description": "too few finished students, or a teacher with no "
                                                              "belief to learn a prior for"}})
async def fit_cohort_prior(cohort_id: CohortId, caller: WriterDep) -> Response:
    """Fit the prior now on the cohort's finished students (graduated or archived) and store it as the next
    version: students created from now on start from it; those created before keep theirs."""
    trigger = f"api:{caller.principal.key_id or 'dev'}"
    record = await caller.service.fit_cohort(caller.tenant_id, cohort_id, trigger)
    assert record is not None, "an unconditional fit stores its version"
    cohort = await caller.store.read_async(caller.store.get_cohort, caller.tenant_id, cohort_id)
    return json_response(PriorVersionPublic.of(summarised(cohort, record)), 201)
