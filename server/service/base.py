"""What the use cases share (``ServiceCore``) and how they are tuned (``ServiceOptions``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..store import Store
from .compute import ComputePool
from .engines import Engines
from .heads import HeadCache
from .settle import Settler


@dataclass(frozen=True)
class ServiceOptions:
    #: How long a post waits for its decision before answering ``decision_pending``.
    wait_s: float = 2.0
    #: Planner simulations one decision may run (POMCP's ``simulations``); more is refused at creation.
    max_simulations: int = 200_000
    #: Threads of the compute pool (None: one per core), and how many one tenant may hold at once.
    compute_threads: int | None = None
    tenant_compute_threads: int | None = None
    #: How much lower than request handling the compute threads run (Linux nice, per thread).
    compute_nice: int = 10
    #: Whether expensive teacher work (a planner's decisions) runs in the compute threads' child processes
    #: (off by default: measured slower on 2 cores, docs/benchmarks.md "Write path (issue 11)", A).
    compute_processes: bool = False


class ServiceCore:
    """The parts of ``TeachingService`` every use case works with (set by its constructor)."""

    store: Store
    options: ServiceOptions
    pool: ComputePool
    engines: Engines
    settler: Settler
    heads: HeadCache
    wait_s: float

    def student_finished(self, tenant_id: int, pk: int, step: Any = None) -> None:
        """A student graduated (``step``: the stored step that graduated it) or was archived (``cohorts``: its
        belief at the graduation is kept, and its cohort's prior may be due a refit)."""
