"""``Engines``: what runs on the event loop and what goes to the pool."""

from __future__ import annotations

import asyncio

from server.service.compute import ComputePool
from server.service.engines import Engines
from server.service.settle import judge
from server.teaching.config import StudentConfig
from server.teaching.engine import Engine
from server.teaching.records import TrialObservation


def _engine(teacher: dict, decide_every: int) -> Engine:
    return Engine(StudentConfig.model_validate({"curriculum": {"kind": "discrete", "levels": 5}, "teacher": teacher,
                                                "decide_every": decide_every, "seed": 3}))


async def _drive(engines: Engines, engine: Engine, posts: int) -> list[tuple[bool, int]]:
    """(ran inline, decisions made) for ``posts`` one-trial posts."""
    _, state = engine.start()
    out = []
    for _ in range(posts):
        work = engines.run("t", engine, "sha", 1, judge, state, [TrialObservation(state["level"], "success")])
        inline = work.done()
        step = await work
        out.append((inline, len(step.decisions)))
        state = step.state
    return out


def test_a_planner_with_long_blocks_never_decides_on_the_event_loop():
    """POMCP with blocks of 20: nineteen trials in twenty cost nearly nothing, but whichever could complete a
    block may run a search, so none runs inline once a decision's cost is known."""
    pool = ComputePool(workers=1, nice=0)
    try:
        engines = Engines(store=None, pool=pool)  # type: ignore[arg-type]  # run() needs no store
        runs = asyncio.run(_drive(engines, _engine({"name": "pomcp", "params": {"simulations": 3000}}, 20), 61))
    finally:
        pool.close()
    assert sum(d for _, d in runs) == 3
    assert not any(inline for inline, _ in runs)


def test_a_cheap_teacher_runs_on_the_event_loop_once_measured():
    pool = ComputePool(workers=1, nice=0)
    try:
        engines = Engines(store=None, pool=pool)  # type: ignore[arg-type]
        runs = asyncio.run(_drive(engines, _engine({"name": "incremental"}, 3), 30))
    finally:
        pool.close()
    assert not runs[0][0]  # unmeasured: the pool
    assert sum(inline for inline, _ in runs[10:]) >= 15  # then inline (a generous margin for a busy machine)
