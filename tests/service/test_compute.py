"""``ComputePool``: cheap work first, tenants in turn, the cap per tenant, errors handed back."""

from __future__ import annotations

import threading

import pytest

from server.service.compute import ComputePool


class Blocker:
    """Occupies the pool's one thread until released, so the order of what queues behind it shows."""

    def __init__(self, pool: ComputePool):
        self.started, self.release = threading.Event(), threading.Event()
        self.future = pool.submit("blocker", self.run)
        assert self.started.wait(5)

    def run(self) -> None:
        self.started.set()
        assert self.release.wait(5)


@pytest.fixture
def pool():
    p = ComputePool(workers=1, nice=0)
    yield p
    p.close()


def test_cheap_work_overtakes_planning_and_tenants_take_turns(pool):
    order: list[str] = []
    blocker = Blocker(pool)
    futures = [pool.submit("a", order.append, f"a{i}", cost=1.0) for i in range(3)]
    futures += [pool.submit("b", order.append, f"b{i}", cost=1.0) for i in range(2)]
    futures.append(pool.submit("a", order.append, "quick", cost=0.0001))
    blocker.release.set()
    for f in futures:
        f.result(5)
    assert order[0] == "quick"  # queued last, served first
    assert order[1:] == ["a0", "b0", "a1", "b1", "a2"]  # tenants in turn, each in its own order


def test_a_tenant_is_held_to_its_share_of_threads():
    pool = ComputePool(workers=2, per_tenant=1, nice=0)
    try:
        running, peak, lock = [0], [0], threading.Lock()
        gate = threading.Event()

        def job():
            with lock:
                running[0] += 1
                peak[0] = max(peak[0], running[0])
            gate.wait(0.05)
            with lock:
                running[0] -= 1
        futures = [pool.submit("greedy", job, cost=1.0) for _ in range(6)]
        other = pool.submit("other", lambda: "done", cost=1.0)
        assert other.result(5) == "done"  # the second thread was free for another tenant
        for f in futures:
            f.result(5)
        assert peak[0] == 1
    finally:
        pool.close()


def test_a_failure_is_handed_to_whoever_waits(pool):
    def boom():
        raise ValueError("bad state")
    with pytest.raises(ValueError, match="bad state"):
        pool.submit("a", boom).result(5)
    assert pool.submit("a", lambda: 7).result(5) == 7  # the thread goes on
