"""Where the tracker's outcomes go and its levels come from: the daemon, or the engine in this process.

Both links take the same student description (the body of
``PUT /v1/students/{id}``: curriculum, teacher, estimator, ``decide_every``,
seed) and give the same decisions for the same trials, because the in-process
link runs the daemon's own engine (``server.teaching.engine.Engine``: blocks of
``decide_every`` counted trials, ``off_level`` trials recorded but not counted,
``late`` ones, when the spec's ``count_late`` asks, kept as evidence about the
level they ran at: an env's episode that began before the teacher moved).

* ``HttpLink(url, key, student_id, spec)``: through ``clients.http``:
  ``PUT /v1/students/{id}`` on ``open``; ``POST .../trials``
  (``[{trial_id, level, outcome}]``, at most 1000 a request) on ``post``;
  ``POST .../block-end`` on ``end_block`` (the teacher decides now).
  Retries connection errors and 5xx with the same trial ids, which the daemon
  applies once.
* ``InProcessLink(spec)``: no daemon, for quick runs and tests.

A link is used from one thread at a time (the poster's).
"""

from __future__ import annotations

import logging
import time
import uuid
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any

from clients.http.client import DEFAULT_MAX_REFUSALS

log = logging.getLogger(__name__)

MAX_BATCH = 1000


def new_run_id() -> str:
    """A run id no other run has: the UTC time to the second and 6 random hex digits (``20261216-140312-3fa2c1``).
    Trial ids start with it, so a script run again under the same student id posts new trials, not repeats."""
    return f"{time.strftime('%Y%m%d-%H%M%S', time.gmtime())}-{uuid.uuid4().hex[:6]}"


@dataclass(frozen=True)
class Assignment:
    """The decision in force (the daemon's ``AssignmentPublic``, the fields the tracker uses)."""

    level: int
    decision: str = "init"
    seq: int = 0
    graduated: bool = False
    estimate: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def of(cls, doc: dict[str, Any]) -> Assignment:
        return cls(level=int(doc["level"]), decision=str(doc.get("decision", "init")),
                   seq=int(doc.get("seq", 0)), graduated=bool(doc.get("graduated", False)),
                   estimate=dict(doc.get("estimate") or {}))


class LinkError(RuntimeError):
    """The teacher refused a request (a 4xx): retrying the same request will not help."""


class FatalLinkError(LinkError):
    """Training cannot usefully go on: its outcomes go into another run's transcript (trial ids reused), or
    the teacher has counted none of many in a row. The message says how to fix it."""


class TeacherLink(ABC):
    @abstractmethod
    def open(self) -> Assignment:
        """Create or confirm the student; its current assignment."""

    @abstractmethod
    def post(self, trials: list[dict[str, Any]]) -> Assignment:
        """Record trials (``trial_id``, ``level``, ``outcome``) in order; the assignment after them."""

    @abstractmethod
    def end_block(self, block_end_id: str) -> Assignment:
        """The end of a block (a rollout): the teacher decides now on the outcomes pending.

        Applied once per ``block_end_id``.
        """

    def close(self) -> None:  # noqa: B027 (an optional hook: most links hold nothing to release)
        """Release what the link holds (threads, connections); nothing by default."""


class InProcessLink(TeacherLink):
    """The daemon's engine, run here: same decisions, no HTTP, no storage.

    Trial ids are deduplicated in memory.
    """

    def __init__(self, spec: dict[str, Any]):
        from server.teaching.config import StudentConfig, resolve_config
        from server.teaching.engine import Engine

        body = {k: v for k, v in spec.items() if k != "metadata"}
        self.engine = Engine(resolve_config(StudentConfig(**body)))
        self.state: dict[str, Any] | None = None
        self.trials: list[dict[str, Any]] = []  # the transcript, as posted
        self.decisions: list[dict[str, Any]] = []
        self.block_ends: list[str] = []  # ids of the block ends applied
        self._seen: set[str] = set()

    def open(self) -> Assignment:
        if self.state is None:
            first, self.state = self.engine.start()
            self.decisions.append(first.as_dict())
        return self._assignment()

    def post(self, trials):
        from server.teaching.records import TrialObservation

        if self.state is None:
            self.open()
        new = [t for t in trials if t["trial_id"] not in self._seen]
        self._seen.update(t["trial_id"] for t in new)
        observations = [TrialObservation(int(t["level"]), t["outcome"]) for t in new]
        result = self.engine.observe(self.state, observations)
        self.state = result.state
        self.trials.extend(new)
        self.decisions.extend(d.as_dict() for d in result.decisions)
        return self._assignment()

    def end_block(self, block_end_id):
        if self.state is None:
            self.open()
        if block_end_id not in self.block_ends:
            self.block_ends.append(block_end_id)
            decision, self.state = self.engine.end_block(self.state)
            if decision is not None:
                self.decisions.append(decision.as_dict())
        return self._assignment()

    def snapshot(self) -> dict[str, Any]:
        """Everything needed to continue after a restart (JSON)."""
        return {"state": self.state, "trials": self.trials, "decisions": self.decisions,
                "block_ends": self.block_ends}

    def restore(self, doc: dict[str, Any]) -> None:
        self.state, self.trials, self.decisions = doc["state"], list(doc["trials"]), list(doc["decisions"])
        self.block_ends = list(doc.get("block_ends", []))
        self._seen = {t["trial_id"] for t in self.trials}

    def _assignment(self) -> Assignment:
        last = self.state["last"]
        return Assignment(level=last["level"], decision=last["action"], seq=last["seq"],
                          graduated=last["graduated"], estimate=last["estimate"])


class HttpLink(TeacherLink):
    """The daemon over HTTP (``clients.http.TeachdClient``), whose retries are safe by construction.

    A training run must not die of a daemon restart: the default retry policy
    keeps trying for about a minute (connection errors, timeouts, 429, 5xx)
    before the poster gives up on a batch; a 4xx becomes ``LinkError``.
    ``max_refusals``: trials in a row the teacher may refuse or not count as
    off-level before training stops (``FatalLinkError``); None: never.
    """

    def __init__(self, url: str, key: str | None, student_id: str, spec: dict[str, Any], *,
                 timeout_s: float = 30.0, retry=None, max_refusals: int | None = DEFAULT_MAX_REFUSALS):
        from clients.http import RetryPolicy, TeachdClient

        retry = retry or RetryPolicy(attempts=16, backoff_s=0.1, max_backoff_s=5.0)
        self.client = TeachdClient(url, key, timeout_s=timeout_s, retry=retry, max_refusals=max_refusals)
        self.student_id, self.spec = student_id, spec

    def _call(self, fn, *args):
        from clients.http import ApiError

        try:
            return fn(*args)
        except ApiError as exc:
            if exc.status < 500:
                raise LinkError(str(exc)) from exc
            raise

    def open(self) -> Assignment:
        s = self.spec
        student = self._call(lambda: self.client.put_student(
            self.student_id, s["curriculum"], s["teacher"], estimator=s.get("estimator"),
            decide_every=s.get("decide_every", 3), seed=s.get("seed"), metadata=s.get("metadata"),
            count_late=s.get("count_late", False)))
        return _assignment(student.assignment)

    def post(self, trials):
        from clients.http import Conflict, RefusedInARow

        answer = None
        for i in range(0, len(trials), MAX_BATCH):
            try:
                answer = self._call(self.client.post_trials, self.student_id, trials[i:i + MAX_BATCH])
            except LinkError as exc:
                cause = exc.__cause__
                if isinstance(cause, Conflict) and cause.code == "trial-id-reused":
                    raise FatalLinkError(
                        f"student {self.student_id!r} already holds these trial ids with other outcomes "
                        f"({cause.detail}): this run is posting into another run's transcript. Use a new "
                        "student id (ExperimentConfig.student_id / HttpLink(student_id=...)) or a new run id "
                        "(TeacherCallback(run_id=...); left unset, each run makes its own)") from cause
                raise
            except RefusedInARow as exc:
                raise FatalLinkError(f"{exc}. Training is running levels the teacher does not count: check "
                                     "that the envs apply the assignment (queue_level)") from exc
        return _assignment(answer.assignment) if answer is not None else self.assignment()

    def end_block(self, block_end_id):
        return _assignment(self._call(self.client.end_block, self.student_id, block_end_id))

    def assignment(self) -> Assignment:
        return _assignment(self._call(self.client.get_assignment, self.student_id))

    def trials_stored(self) -> int:
        """How many trials the daemon holds for this student."""
        return self._call(self.client.get_student, self.student_id).trial_count

    def close(self) -> None:
        self.client.close()


def _assignment(a) -> Assignment:
    return Assignment(level=a.level, decision=a.decision, seq=a.seq, graduated=a.graduated,
                      estimate=dict(a.estimate or {}))
