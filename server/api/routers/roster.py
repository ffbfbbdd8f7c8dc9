"""/v1/roster, /v1/activity, /v1/compare: the data of the dashboard's pages (``server.dashboard``), for any
client."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, Response
from starlette.concurrency import run_in_threadpool

from ...service.roster import FLAGS, SORTS, RosterQuery, compare, compare_cohorts, compare_groups, roster_view
from ..deps import CallerDep
from ..responses import json_response
from ..schemas.roster import ActivityPublic, ComparedPublic, CompareList, RosterPublic

router = APIRouter(prefix="/v1", tags=["roster"])
MAX_COMPARE = 50


@router.get("/roster", operation_id="get_roster", response_model=RosterPublic)
def get_roster(caller: CallerDep, q: Annotated[str, Query(max_length=200, description="a substring of the id or a "
                                                          "metadata value")] = "",
               teacher: Annotated[str, Query(max_length=64)] = "",
               cohort: Annotated[str, Query(max_length=128, description="only the students of this cohort")] = "",
               tag: Annotated[str, Query(max_length=200, description="`key:value`: a metadata entry")] = "",
               flag: Annotated[str, Query(pattern=f"^({'|'.join(FLAGS)})?$",
                                          description=f"one of {', '.join(FLAGS)}")] = "",
               sort: Annotated[str, Query(pattern=f"^({'|'.join(SORTS)})$")] = "id",
               desc: bool = False,
               offset: Annotated[int, Query(ge=0, le=10_000_000)] = 0,
               limit: Annotated[int, Query(ge=1, le=500)] = 50,
               block: Annotated[int, Query(ge=0, le=100_000, description="trials per progress-grid cell; 0: no "
                                           "cells")] = 0) -> Response:
    """The tenant's students (the roster) with the flags a person needs, filtered, sorted and paged as the
    dashboard's students page shows them; with `block`, each student's progress-grid cells."""
    query = RosterQuery(q=q, teacher=teacher, tag=tag, flag=flag, sort=sort, desc=desc, offset=offset, limit=limit,
                        cohort=cohort)
    return json_response(RosterPublic.of(roster_view(caller.store, caller.tenant_id, query, block), bool(block)))


@router.get("/activity", operation_id="get_activity", response_model=ActivityPublic)
async def get_activity(caller: CallerDep) -> ActivityPublic:
    """A cheap summary of the tenant that changes whenever a trial, decision or student does."""
    students, trials, versions = await run_in_threadpool(caller.store.activity, caller.tenant_id)
    return ActivityPublic(students=students, trials=trials, token=f"{students}.{trials}.{versions}")


@router.get("/compare", operation_id="get_compare", response_model=CompareList,
            responses={404: {"description": "a student id of no student of this key's tenant"}})
def get_compare(caller: CallerDep,
                student: Annotated[list[str], Query(max_length=MAX_COMPARE, description=f"student ids (at most "
                                                    f"{MAX_COMPARE}); an id of no student of this tenant is "
                                                    "404")] = [],  # noqa: B006
                cohorts: Annotated[bool, Query(description="also a line per cohort, the median of its "
                                               "students")] = False,
                by: Annotated[str, Query(max_length=64, description="a metadata key (a rig, a line): also a line per "
                                         "value of it, the median of its students")] = "") -> Response:
    """Trials to each level: of each student named, then of each cohort (`cohorts`), then of each group of students
    by `by`. None of them: no items."""
    compared = compare(caller.store, caller.tenant_id, student) if student else []
    if cohorts:
        compared += compare_cohorts(caller.store, caller.tenant_id)
    if by:
        compared += compare_groups(caller.store, caller.tenant_id, by)
    return json_response(CompareList(items=[ComparedPublic.of(c) for c in compared]))
