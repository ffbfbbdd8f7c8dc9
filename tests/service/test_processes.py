"""``ChildProcess`` and the pool's child processes: planner work off the GIL of request handling.

The work must come back exactly as if computed here (replay compares decisions and snapshots byte for
byte), errors must come back as themselves, and a child that dies must fail only its job.
"""

from __future__ import annotations

import os
import time

import pytest

from server import metrics
from server.service import ServiceOptions, SyncTeaching
from server.service.compute import ComputePool
from server.service.processes import ChildProcess, ComputeError
from server.service.settle import judge
from server.store import NewTrial, Store
from server.teaching.config import StudentConfig
from server.teaching.engine import Engine
from server.teaching.records import TrialObservation

CONFIG = StudentConfig.model_validate({"curriculum": {"kind": "discrete", "levels": 6}, "seed": 11,
                                       "teacher": {"name": "pomcp", "params": {"simulations": 400}}})
READY_S = 120  # a child imports numpy, numba and the teachers first: seconds on a slow machine


def _pid(engine: Engine) -> int:
    return os.getpid()


def _fail(engine: Engine) -> None:
    raise ValueError(f"bad state for {engine.config.teacher.name}")


def _die(engine: Engine) -> None:
    os._exit(3)


def _ready(child: ChildProcess) -> None:
    deadline = time.monotonic() + READY_S
    while not child.ready():
        assert time.monotonic() < deadline, "the child process never said it was ready"
        time.sleep(0.05)


@pytest.fixture
def child():
    c = ChildProcess(nice=0, name="teachd-test-compute")
    _ready(c)
    yield c
    c.stop()


def test_a_decision_computed_in_the_child_is_the_one_computed_here(child):
    engine = Engine(CONFIG)
    _, state = engine.start()
    here_state = there_state = state
    for outcomes in (("success", "failure", "success"), ("success", "success", "success")):
        block = [TrialObservation(here_state["level"], o) for o in outcomes]
        assert child.call("sha", CONFIG, _pid, ())[0] != os.getpid()
        there, cpu = child.call("sha", CONFIG, judge, (there_state, block))
        mine = judge(engine, here_state, block)
        assert cpu > 0
        assert len(mine.decisions) == 1 and all(v == "counted" for v, _ in mine.verdicts)
        assert there.decisions == mine.decisions and there.verdicts == mine.verdicts
        assert there.state_text == mine.state_text  # the belief too, byte for byte
        here_state, there_state = mine.state, there.state_text  # a stored state (text) is taken as well


def test_an_error_of_the_work_is_raised_here_and_the_child_goes_on(child):
    with pytest.raises(ValueError, match="bad state for pomcp"):
        child.call("sha", CONFIG, _fail, ())
    assert child.call("sha", CONFIG, _pid, ())[0] != os.getpid()


def test_a_child_that_dies_fails_only_its_job_and_is_started_again(child):
    first = child.call("sha", CONFIG, _pid, ())[0]
    with pytest.raises(ComputeError, match="exit code 3"):
        child.call("sha", CONFIG, _die, ())
    _ready(child)
    second = child.call("sha", CONFIG, _pid, ())[0]
    assert second not in (first, os.getpid())


@pytest.mark.skipif(not hasattr(os, "getpriority"), reason="no process priorities on this platform")
def test_the_child_runs_below_request_handling():
    c = ChildProcess(nice=5, name="teachd-test-compute")
    try:
        _ready(c)
        pid = c.call("sha", CONFIG, _pid, ())[0]
        assert os.getpriority(os.PRIO_PROCESS, pid) == min(19, os.getpriority(os.PRIO_PROCESS, 0) + 5)
    finally:
        c.stop()


def test_the_pool_computes_remote_work_itself_until_its_child_is_ready():
    """No job waits for a process to start: the first runs in the thread, later ones in the child."""
    pool = ComputePool(workers=1, nice=0, processes=True)
    try:
        def remote(child: ChildProcess) -> int:
            return child.call("sha", CONFIG, _pid, ())[0]
        first = pool.submit("t", os.getpid, remote=remote).result(60)
        assert first == os.getpid()
        deadline = time.monotonic() + READY_S
        while (pid := pool.submit("t", os.getpid, remote=remote).result(60)) == os.getpid():
            assert time.monotonic() < deadline, "the pool never used its child process"
            time.sleep(0.1)
        assert pid != os.getpid()
        assert pool.submit("t", os.getpid).result(60) == os.getpid()  # work without ``remote`` stays here
    finally:
        pool.close()
    children = pool._children
    assert all(c._process is None or not c._process.is_alive() for c in children)  # closed with the pool


def _jobs(where: str) -> float:
    return metrics.child(metrics.ENGINE_JOBS, where)._value.get()


def test_a_planner_student_is_taught_in_child_processes_and_replays_exactly(tmp_path):
    """Through the use cases: once a POMCP decision is measured expensive its work goes to a child process
    (after the child is ready; until then a thread computes it), and the stored decisions and snapshot are
    exactly those of a replay in this process."""
    store = Store(f"sqlite:///{tmp_path / 'p.db'}")
    store.migrate()
    teaching = SyncTeaching(store, ServiceOptions(compute_threads=1, compute_processes=True))
    try:
        tenant = store.ensure_tenant("lab")
        body = {"curriculum": {"kind": "discrete", "levels": 5}, "seed": 4,
                "teacher": {"name": "pomcp", "params": {"simulations": 3000}}}
        teaching.create_student(tenant, "p", StudentConfig.model_validate(body), {})
        before = _jobs("process")
        deadline, block = time.monotonic() + READY_S, 0
        while _jobs("process") < before + 3:
            assert time.monotonic() < deadline, "no decision ran in a child process"
            level = teaching.assignment(tenant, "p", 0)[0].level
            posted = teaching.post_trials(tenant, "p", [NewTrial(f"t{block}-{i}", level, "success" if i else "failure")
                                                        for i in range(3)])
            assert posted.accepted == 3 and not posted.decision_pending
            block += 1
        report = teaching.replay(tenant, "p")
        assert report.ok and report.decisions == block + 1, report.mismatches  # and the first assignment
    finally:
        teaching.close()
        store.close()
