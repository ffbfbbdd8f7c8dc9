"""Where the tracker's outcomes go and its levels come from: the daemon, or the engine in this process.

Both links take the same student description (the body of
``PUT /v1/students/{id}``: curriculum, teacher, estimator, ``decide_every``,
seed) and give the same decisions for the same trials, because the in-process
link runs the daemon's own engine (``server.teaching.engine.Engine``). Every
trial says which assignment its episode ran under (``assignment_seq``: the
``seq`` of the assignment its env applied when the episode began), so the
teacher judges it against that one: an episode that began before the teacher
moved is ``late``, evidence about the level it ran at, and a decision no
episode has run under yet takes in the episodes of the assignment before it
(a rollout posted in parts ends in one decision over all of it).

* ``HttpLink(url, key, student_id, spec)``: through ``clients.http``:
  ``PUT /v1/students/{id}`` on ``open``; ``POST .../trials``
  (``[{trial_id, level, outcome, assignment_seq}]``, at most 1000 a request)
  on ``post``, never waiting for a decision the daemon has not made yet;
  ``POST .../block-end`` on ``end_block`` (the teacher decides now).
* ``InProcessLink(spec)``: no daemon, for quick runs and tests.

``post`` returns a ``Posted``: the assignment after the trials and each
trial's verdict. A link tells the poster which of its failures are worth
retrying (``transient``); ``LinkError`` is a refusal (retrying the same
request will not help), ``FatalLinkError`` one that should stop training.

A link is used from one thread at a time (the poster's).
"""

from __future__ import annotations

import logging
import time
import uuid
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any

from clients.http.client import DEFAULT_MAX_REFUSALS, TeachdClient

log = logging.getLogger(__name__)

MAX_BATCH = 1000


def new_run_id() -> str:
    """A run id no other run has: the UTC time to the second and 6 random hex digits (``20261216-140312-3fa2c1``).
    Trial ids start with it, so a script run again under the same student id posts new trials, not repeats."""
    return f"{time.strftime('%Y%m%d-%H%M%S', time.gmtime())}-{uuid.uuid4().hex[:6]}"


@dataclass(frozen=True)
class Assignment:
    """The decision in force (the daemon's ``AssignmentPublic``, the fields the tracker uses).

    ``decision_pending``: the teacher has trials it has not judged yet, so a newer decision may follow (the
    poster picks it up from a later answer). A reopened decision (the teacher took in more episodes of the
    assignment before it) keeps its ``seq`` and may name another level: ``(seq, level)`` tells two apart.
    """

    level: int
    decision: str = "init"
    seq: int = 0
    graduated: bool = False
    estimate: dict[str, Any] = field(default_factory=dict)
    decision_pending: bool = False

    @classmethod
    def of(cls, doc: dict[str, Any]) -> Assignment:
        return cls(level=int(doc["level"]), decision=str(doc.get("decision", "init")),
                   seq=int(doc.get("seq", 0)), graduated=bool(doc.get("graduated", False)),
                   estimate=dict(doc.get("estimate") or {}),
                   decision_pending=bool(doc.get("decision_pending", False)))


@dataclass(frozen=True)
class Posted:
    """What a post did: the ``assignment`` after the trials, and per trial (in the order sent) its verdict
    (``counted``, ``late``, ``off_level``, ``not_counted``, ``duplicate``; None while the teacher has not judged
    it: a pending decision); ``reason``: the last reason given for a trial not counted."""

    assignment: Assignment
    verdicts: tuple[str | None, ...] = ()
    reason: str | None = None


class LinkError(RuntimeError):
    """The teacher refused a request (a 4xx): retrying the same request will not help."""


class FatalLinkError(LinkError):
    """Training cannot usefully go on: a real error, never a timing one. The student is not this run's (it
    holds another run's trials, or another config), the key or the student is refused, the trial ids are
    another run's, or the envs run levels their assignments never named. The message says how to fix it."""


class TeacherLink(ABC):
    @abstractmethod
    def open(self) -> Assignment:
        """Create or confirm the student; its current assignment."""

    @abstractmethod
    def post(self, trials: list[dict[str, Any]]) -> Posted | Assignment:
        """Record trials (``trial_id``, ``level``, ``outcome``, ``assignment_seq``) in order; what became of
        them (a ``Posted``), or just the assignment after them."""

    @abstractmethod
    def end_block(self, block_end_id: str) -> Assignment:
        """The end of a block (a rollout): the teacher decides now on the outcomes pending.

        Applied once per ``block_end_id``.
        """

    def refresh(self) -> Assignment | None:
        """The assignment now, asked for while a decision is pending and nothing waits to be posted (None: this
        link cannot ask; the next post's answer carries it)."""
        return None

    def transient(self, exc: Exception) -> bool:
        """Whether a failure (not a ``LinkError``) may pass if the same request is sent again later: the poster
        then keeps the trials and retries, for as long as it takes. By default every such failure is (a
        network, a daemon restarting)."""
        return True

    def close(self) -> None:  # noqa: B027 (an optional hook: most links hold nothing to release)
        """Release what the link holds (threads, connections); nothing by default."""


class InProcessLink(TeacherLink):
    """The daemon's engine, run here: same decisions, no HTTP, no storage.

    Trial ids are deduplicated in memory. An engine error is a bug, not an outage: not retried.
    """

    def __init__(self, spec: dict[str, Any]):
        from server.teaching.config import StudentConfig, resolve_config
        from server.teaching.engine import Engine

        body = {k: v for k, v in spec.items() if k != "metadata"}
        self.engine = Engine(resolve_config(StudentConfig(**body)))
        self.state: dict[str, Any] | None = None
        self.trials: list[dict[str, Any]] = []  # the transcript, as posted
        self.decisions: list[dict[str, Any]] = []  # those in force (a reopened decision's new version only)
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
        observations = [TrialObservation(int(t["level"]), t["outcome"], assignment_seq=t.get("assignment_seq"))
                        for t in new]
        result = self.engine.observe(self.state, observations)
        self.state = result.state
        self.trials.extend(new)
        if result.reopened is not None:  # as the daemon does: the reopened decision's earlier version goes
            self.decisions = [d for d in self.decisions if d["seq"] < result.reopened]
        self.decisions.extend(d.as_dict() for d in result.decisions)
        judged, fresh, verdicts = iter(result.verdicts), {t["trial_id"] for t in new}, []
        for t in trials:
            if t["trial_id"] in fresh:
                fresh.discard(t["trial_id"])
                verdicts.append(next(judged).verdict)
            else:
                verdicts.append("duplicate")
        return Posted(self._assignment(), tuple(verdicts))

    def end_block(self, block_end_id):
        if self.state is None:
            self.open()
        if block_end_id not in self.block_ends:
            self.block_ends.append(block_end_id)
            decision, self.state = self.engine.end_block(self.state)
            if decision is not None:
                self.decisions.append(decision.as_dict())
        return self._assignment()

    def transient(self, exc: Exception) -> bool:
        return False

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


def _seconds(value: str | None) -> float | None:
    """A Retry-After header's delay in seconds (None: absent, or an HTTP date, which the daemon never sends)."""
    try:
        return max(0.0, float(value)) if value else None
    except ValueError:
        return None


class _TrainerClient(TeachdClient):
    """``TeachdClient`` for a trainer, which posts thousands of episodes a minute. The verdicts go back to the
    link as they are, without a log line per trial not counted (the poster logs a summary instead), and a
    request it gives up on says how long the daemon asked to wait (``Unavailable.retry_after``, from the last
    answer's Retry-After), which the poster honours before it sends the trials again."""

    def _judge(self, student_id, posted):
        return posted

    def _give_up(self, call, last):
        import httpx

        exc = super()._give_up(call, last)
        exc.retry_after = _seconds(last.headers.get("retry-after")) if isinstance(last, httpx.Response) else None
        return exc


class HttpLink(TeacherLink):
    """The daemon over HTTP (``clients.http.TeachdClient``), whose retries are safe by construction.

    Each request is tried a few times (``retry``: connection errors, timeouts, 429, 5xx; Retry-After
    honoured); what still fails is an outage, and the poster sends the same trials again, with backoff, until
    the daemon takes them: a daemon restart never stops training and loses nothing. A post never waits for a
    decision the daemon has not made yet (``decision_pending``): the trials are stored, and the new assignment
    comes with a later answer.

    Refusals stop training (``FatalLinkError``, with the fix) only for real errors: the key refused (401,
    403), the student not there (404), a conflict with what is stored (409: another config, archived, trial
    ids another run used), and ``max_refusals`` episodes in a row (None: never) that the teacher judged
    ``off_level`` although they said their assignment: the envs run levels their assignments never named.
    ``late`` episodes (run under an assignment the teacher has since moved past) are evidence, not refusals.

    ``resume``: a student that already holds trials is this run's to continue. Without it ``open`` refuses
    such a student: a new run under an old id would continue another run's training (at its level, maybe
    graduated) while reporting as if it had started fresh.
    """

    def __init__(self, url: str, key: str | None, student_id: str, spec: dict[str, Any], *,
                 timeout_s: float = 30.0, retry=None, max_refusals: int | None = DEFAULT_MAX_REFUSALS,
                 resume: bool = False):
        from clients.http import RetryPolicy

        # A few quick tries per request (Retry-After honoured up to a minute); the poster retries the rest.
        retry = retry or RetryPolicy(attempts=4, backoff_s=0.1, max_backoff_s=60.0)
        self.client = _TrainerClient(url, key, timeout_s=timeout_s, retry=retry, max_refusals=None)
        self.student_id, self.spec = student_id, spec
        self.max_refusals, self.resume = max_refusals, resume
        self._off_run = 0  # episodes in a row judged off_level although they said their assignment
        self.resumed_from = 0  # the trials the student held when a resumed run opened it

    def _refusal(self, exc) -> LinkError:
        """A 4xx as a ``LinkError``; a real error (training cannot usefully go on) as a ``FatalLinkError``."""
        from clients.http import Conflict

        sid = self.student_id
        if isinstance(exc, Conflict) and exc.code == "trial-id-reused":
            return FatalLinkError(
                f"student {sid!r} already holds these trial ids with other outcomes ({exc.detail}): this run is "
                "posting into another run's transcript. Use a new student id (ExperimentConfig.student_id / "
                "HttpLink(student_id=...)) or a new run id (TeacherCallback(run_id=...); left unset, each run "
                "makes its own)")
        if exc.status in (401, 403):
            return FatalLinkError(f"the daemon refused the key ({exc}): check TEACHD_KEY (a key of the student's "
                                  "tenant, scope write or admin)")
        if exc.status == 404:
            return FatalLinkError(f"student {sid!r} is not there for this key ({exc}): check the url, the key's "
                                  "tenant and the student id")
        if exc.status == 409:
            return FatalLinkError(f"student {sid!r}: {exc}. Use a new student id, or the spec it was created "
                                  "with")
        return LinkError(str(exc))

    def _call(self, fn, *args, **kwargs):
        from clients.http import ApiError

        try:
            return fn(*args, **kwargs)
        except ApiError as exc:
            if exc.status < 500:
                raise self._refusal(exc) from exc
            raise

    def open(self) -> Assignment:
        s = self.spec
        student = self._call(lambda: self.client.put_student(
            self.student_id, s["curriculum"], s["teacher"], estimator=s.get("estimator"),
            decide_every=s.get("decide_every", 3), seed=s.get("seed"), metadata=s.get("metadata"),
            count_late=s.get("count_late", False)))
        a = student.assignment
        if student.trial_count and not self.resume:
            raise FatalLinkError(
                f"student {self.student_id!r} already holds {student.trial_count} trials (level {a.level}"
                f"{', graduated' if a.graduated else ''}, decision {a.seq}): a new run under its id would "
                "continue its training, not start afresh. Give this run a new student id "
                "(HttpLink(student_id=...)), or, to continue that student on purpose, pass "
                "HttpLink(..., resume=True)")
        if student.trial_count:
            self.resumed_from = student.trial_count
            log.info("continuing student %s: %d trials stored, level %d (decision %d)", self.student_id,
                     student.trial_count, a.level, a.seq)
        return _assignment(a)

    def post(self, trials):
        answer, verdicts, reason = None, [], None
        for i in range(0, len(trials), MAX_BATCH):
            chunk = trials[i:i + MAX_BATCH]
            answer = self._call(self.client.post_trials, self.student_id, chunk, wait_pending_s=0)
            for t, v in zip(chunk, answer.trials, strict=False):
                verdicts.append(v.verdict)
                if v.reason:
                    reason = f"trial {v.trial_id}: {v.reason}"
                if v.verdict == "off_level" and t.get("assignment_seq") is not None:
                    self._off_run += 1
                elif v.verdict in ("counted", "late"):
                    self._off_run = 0
            if self.max_refusals is not None and self._off_run >= self.max_refusals:
                n, self._off_run = self._off_run, 0
                exc = FatalLinkError(
                    f"{n} episodes in a row for {self.student_id} ran at a level their assignment did not name "
                    f"(the last, {reason}). The envs are not running the levels they are told: check that each "
                    "env applies queue_level(level, assignment_seq) at its next reset and reports the level and "
                    "assignment_seq it ran")
                exc.posted = Posted(_assignment(answer.assignment), tuple(verdicts), reason)
                raise exc
        if answer is None:
            return Posted(self.assignment())
        return Posted(_assignment(answer.assignment, answer.decision_pending), tuple(verdicts), reason)

    def end_block(self, block_end_id):
        return _assignment(self._call(self.client.end_block, self.student_id, block_end_id))

    def refresh(self) -> Assignment:
        return self.assignment()

    def assignment(self) -> Assignment:
        return _assignment(self._call(self.client.get_assignment, self.student_id))

    def trials_stored(self) -> int:
        """How many trials the daemon holds for this student."""
        return self._call(self.client.get_student, self.student_id).trial_count

    def close(self) -> None:
        self.client.close()


def _assignment(a, pending: bool | None = None) -> Assignment:
    return Assignment(level=a.level, decision=a.decision, seq=a.seq, graduated=a.graduated,
                      estimate=dict(a.estimate or {}),
                      decision_pending=bool(a.decision_pending if pending is None else pending))
