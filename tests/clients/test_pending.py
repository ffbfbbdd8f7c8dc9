"""A decision slower than the server's wait budget: the Python clients wait for it on their users' behalf."""

from __future__ import annotations

import asyncio

import pytest

from clients.http import AsyncTeachdClient, TeachdClient, Trial
from clients.testing import local_server

# POMCP with this many simulations takes far longer than a 10 ms wait budget, on any machine.
SLOW = {"name": "pomcp", "params": {"simulations": 20000, "particles": 200}}


@pytest.fixture(scope="module")
def server():
    with local_server(env={"TEACHD_DECISION_WAIT_S": "0.01"}) as s:
        yield s


def three(prefix: str, level: int) -> list[Trial]:
    return [Trial(trial_id=f"{prefix}{i}", level=level, outcome="success") for i in range(3)]


def test_post_trials_waits_for_a_pending_decision(server):
    with TeachdClient(server.url, server.key) as c:
        c.put_student("p1", 5, SLOW, seed=1)
        at_once = c.post_trials("p1", three("a", 1), wait_pending_s=0)
        assert at_once.decision_pending and at_once.accepted == 3 and at_once.assignment.seq == 0
        waited = c.get_assignment("p1", wait_s=30)
        assert not waited.decision_pending and waited.seq == 1 and waited.trial_count == 3
        followed = c.post_trials("p1", three("b", waited.level))  # the default: wait for the decision
        assert followed.accepted == 3 and not followed.decision_pending
        assert followed.assignment.seq == 2 and followed.assignment.trial_count == 6
        assert [(d.seq, d.trial_count) for d in followed.decisions] == [(2, 6)]  # filled in once it came
        assert [d.seq for d in c.iter_decisions("p1")] == [0, 1, 2]


def test_the_async_client_waits_too(server):
    async def run():
        async with AsyncTeachdClient(server.url, server.key) as c:
            await c.put_student("p2", 5, SLOW, seed=2)
            posted = await c.post_trials("p2", three("a", 1))
            assert not posted.decision_pending and posted.assignment.seq == 1
    asyncio.run(run())
