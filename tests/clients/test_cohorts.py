"""The cohort methods of ``TeachdClient`` and ``AsyncTeachdClient`` against a real daemon, on every backend: create
and confirm a cohort, read and list it (following pages), archive and unarchive it, its students
(``put_student(cohort=...)``), fit its prior and read it, and the daemon's refusals as typed errors.

Students are finished by archiving them (stopped by the trainer): no teaching needed for a fit.
"""

from __future__ import annotations

import asyncio
import uuid

import pytest

from clients.http import AsyncTeachdClient, Cohort, CohortPrior, Conflict, NotFound, PriorVersion, TeachdClient
from tests.api.conftest import serve
from tests.store.backends import BACKENDS

POMCP = {"name": "pomcp", "params": {"particles": 64, "simulations": 50}}


def new_id(prefix: str) -> str:
    return f"{prefix}-{uuid.uuid4().hex[:8]}"


@pytest.fixture(scope="module", params=BACKENDS)
def server(request):
    with serve(request.param) as s:
        yield s


@pytest.fixture
def client(server):
    with TeachdClient(server.url, server.key, timeout_s=60.0) as c:
        yield c


def test_a_cohort_is_created_confirmed_read_and_another_body_is_a_conflict(client):
    cid = new_id("line")
    made = client.put_cohort(cid, 3, POMCP, decide_every=2, refit_every=0, metadata={"line": "c57"})
    assert isinstance(made, Cohort)
    assert (made.cohort_id, made.decide_every, made.refit_every, made.metadata) == (cid, 2, 0, {"line": "c57"})
    assert (made.curriculum["kind"], made.curriculum["levels"]) == ("discrete", 3)
    assert made.teacher["params"]["particles"] == 64 and "eps_prior" in made.teacher["params"]  # resolved
    assert (made.students, made.finished, made.prior_version, made.archived) == (0, 0, None, False)
    assert made.created_at is not None
    assert client.put_cohort(cid, 3, POMCP, decide_every=2, refit_every=0, metadata={"line": "c57"}) == made
    assert client.get_cohort(cid) == made
    with pytest.raises(Conflict) as other:
        client.put_cohort(cid, 3, POMCP, decide_every=3, refit_every=0, metadata={"line": "c57"})
    assert other.value.code == "cohort-exists" and "config" in other.value.detail
    with pytest.raises(NotFound):
        client.get_cohort(new_id("none"))


def test_cohorts_are_listed_page_by_page_and_archived_and_unarchived(client):
    prefix = new_id("page")
    ids = [f"{prefix}-{i}" for i in range(5)]
    for cid in ids:
        client.put_cohort(cid, {"kind": "discrete", "levels": 3}, "adaptive")
    page = client.list_cohorts(limit=2)
    assert len(page.items) == 2 and page.next_after == page.items[-1].cohort_id and page.count >= 5
    seen = [c.cohort_id for c in client.iter_cohorts(page_size=2)]
    assert [c for c in seen if c.startswith(prefix)] == ids and len(seen) == len(set(seen)) == page.count
    archived = client.archive_cohort(ids[1])
    assert archived.archived and archived.archived_at is not None
    assert client.archive_cohort(ids[1]) == archived  # idempotent
    assert ids[1] not in {c.cohort_id for c in client.iter_cohorts(page_size=2)}
    assert ids[1] in {c.cohort_id for c in client.iter_cohorts(archived=True, page_size=2)}
    with pytest.raises(Conflict) as refused:
        client.put_student(new_id("m"), cohort=ids[1])
    assert refused.value.code == "archived"
    back = client.unarchive_cohort(ids[1])
    assert not back.archived and back.unarchived_at is not None
    assert client.put_student(new_id("m"), cohort=ids[1]).cohort == ids[1]


def test_a_cohorts_students_its_fit_and_its_prior(client):
    cid = new_id("line")
    client.put_cohort(cid, 3, POMCP, decide_every=2, refit_every=0)
    with pytest.raises(Conflict) as few:
        client.fit_prior(cid)
    assert few.value.code == "too-few-finished"
    assert client.get_prior(cid) == CohortPrior(cohort_id=cid, current=None, prior=None, fit_on=[], history=[])
    first = []
    for i in range(2):
        s = client.put_student(new_id("m"), cohort=cid, seed=10 + i, metadata={"animal": i})
        assert (s.cohort, s.prior_version, s.seed, s.metadata, s.decide_every) == (cid, None, 10 + i, {"animal": i}, 2)
        client.archive_student(s.student_id)
        first.append(s.student_id)
    with pytest.raises(Conflict) as differs:
        client.put_student(new_id("m"), cohort=cid, decide_every=5)
    assert differs.value.code == "cohort-config" and "decide_every" in differs.value.detail
    with pytest.raises(NotFound):
        client.put_student(new_id("m"), cohort=new_id("none"))

    fitted = client.fit_prior(cid)
    assert isinstance(fitted, PriorVersion)
    assert (fitted.version, fitted.students) == (1, 2) and fitted.trigger.startswith("api:")
    assert set(fitted.summary) == {"eps", "lr"} and fitted.summary["eps"]["q05"] <= fitted.summary["eps"]["q95"]
    prior = client.get_prior(cid)
    assert prior.current == fitted and prior.history == [fitted] and prior.prior is not None
    assert sorted(f.student_id for f in prior.fit_on) == sorted(first)
    assert {(f.trials, f.finished) for f in prior.fit_on} == {(0, "archived")}  # archived before any trial
    late = client.put_student(new_id("m"), cohort=cid, seed=7)
    assert late.prior_version == 1 and late.teacher["params"]["prior"] == prior.prior
    assert client.put_student(late.student_id, cohort=cid, seed=7) == late  # the same body again confirms it
    assert client.get_cohort(cid).prior_version == 1
    assert [s.student_id for s in client.iter_students()] and client.get_student(late.student_id).cohort == cid

    adaptive = new_id("tree")
    client.put_cohort(adaptive, 3, "adaptive")
    with pytest.raises(Conflict) as no_belief:
        client.fit_prior(adaptive)
    assert no_belief.value.code == "no-belief"


def test_the_async_client_does_the_same(server):
    async def run() -> None:
        async with AsyncTeachdClient(server.url, server.key, timeout_s=60.0) as c:
            cid = new_id("async")
            made = await c.put_cohort(cid, 3, POMCP, decide_every=2, refit_every=0)
            assert await c.put_cohort(cid, 3, POMCP, decide_every=2, refit_every=0) == made
            assert await c.get_cohort(cid) == made
            assert cid in [x.cohort_id async for x in c.iter_cohorts(page_size=1)]
            page = await c.list_cohorts(limit=1)
            assert len(page.items) == 1
            for i in range(2):
                s = await c.put_student(new_id("m"), cohort=cid, seed=i)
                assert s.cohort == cid and s.prior_version is None
                await c.archive_student(s.student_id)
            with pytest.raises(Conflict):
                await c.put_cohort(cid, 3, POMCP, decide_every=3, refit_every=0)
            fitted = await c.fit_prior(cid)
            assert fitted.version == 1 and (await c.get_prior(cid)).current == fitted
            assert (await c.put_student(new_id("m"), cohort=cid)).prior_version == 1
            assert (await c.archive_cohort(cid)).archived and not (await c.unarchive_cohort(cid)).archived
            with pytest.raises(NotFound):
                await c.get_prior(new_id("none"))
    asyncio.run(run())


def test_a_student_outside_a_cohort_is_sent_as_before():
    from clients.http.client import _Requests

    body = _Requests.put_student("s", 4, "adaptive", seed=3).json
    assert body == {"curriculum": {"kind": "discrete", "levels": 4}, "teacher": {"name": "adaptive", "params": {}},
                    "estimator": None, "decide_every": 3, "count_omission": False, "count_abort": False, "seed": 3,
                    "metadata": {}}
    assert _Requests.put_student("s", cohort="c", seed=3).json == {"cohort": "c", "seed": 3, "metadata": {}}
    with pytest.raises(ValueError, match="or a cohort"):
        _Requests.put_student("s", 4)
