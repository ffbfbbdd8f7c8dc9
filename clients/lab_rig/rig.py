"""``Rig``: what rig software calls. Records in, spooled durably, delivered in order; levels out.

Embedded (pyControl, Bpod, Autopilot style)::

    rig = Rig.connect("http://teachd:8470", key, spool="rig.sqlite",
                      subject=SubjectConfig.discrete(5, teacher="adaptive"))
    first = rig.start("mouse-7")                 # the first level, before any trial
    a = rig.report({"subject_id": "mouse-7", "session_id": "2026-01-05", "trial_index": 0,
                    "outcome": "success", "level": first.level})
    run_next_trial(level=a.level, **(a.params or {}))   # the level's task parameters, when the curriculum has them

``report(record) -> RigAssignment``:

1. parses the record (``records.parse_record``; a bad one raises
   ``RecordError``, a trial id already taken by another trial
   ``RecordConflict``, and nothing is spooled);
2. spools it durably (``spool.Spool.record``: fsync'd before it returns);
3. delivers the subject's spooled trials in order, oldest first;
4. returns the assignment in force. If the daemon could not be reached the
   trial stays spooled and the answer is the last assignment the daemon gave,
   marked ``stale`` (a rig keeps running its current level; ``level`` is None
   only if the daemon was never reached for this subject). After a failed try
   the daemon is not asked again for a while (backing off up to
   ``retry_max_s``), so reports made meanwhile answer at once.

A trial loop that must never wait on the network calls ``submit`` (spool
only, milliseconds) and runs ``deliver`` from another thread.

With ``local_engine`` the rig keeps teaching through an outage: its own copy
of the subject's engine decides from the daemon's last snapshot, and the
answer is that decision (``local``, still ``stale``); the daemon judges the
backlog when it is back, and its word stands where it differs (``local``).

Subjects are registered on first sight: ``PUT /v1/students/{id}`` with the
configured ``SubjectConfig``. A subject that already exists with another
config keeps its own (the daemon's config decides; a warning says so).

What the daemon refuses: a trial it will never take (422: invalid; 409: its id
is taken by another trial) is moved out of the queue to the spool's
``rejected`` table with the daemon's reason, so one bad trial never blocks the
ones behind it. A refused key (401/403) stops delivery with ``RigError`` and
keeps everything spooled: fix the key and run again. Anything else (no
connection, 5xx, 429) leaves the trials spooled for the next try.

What the daemon stored but did not count (a trial run at another level than
assigned: ``off_level``; an omission the config does not count:
``not_counted``) is counted in ``Delivery`` and ``Rig.not_counted`` (the
summary ``teachd rig`` logs when it stops); the HTTP client logs each
off-level trial with its reason. Given a client with ``max_refusals``
(``teachd rig --max-off-level N``; off by default, see ``daemon.make_client``),
that many off-level trials in a row stop delivery with ``RigError``: the rig is
running levels the teacher does not count.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Self

from . import daemon
from .daemon import Refused, TooManyRefusals, Unavailable
from .local import LocalEngine
from .records import RecordConflict, RecordOptions, RigTrial, parse_record
from .sinks import RigAssignment, Sink
from .spool import Pending, Spool

log = logging.getLogger(__name__)

MAX_BATCH = 1000  # the daemon's limit per request


class RigError(RuntimeError):
    """Delivery cannot go on without the operator (a refused key); everything stays spooled."""


@dataclass(frozen=True)
class SubjectConfig:
    """The body of ``PUT /v1/students/{id}`` for a subject seen the first time (see GET /v1/teachers)."""

    curriculum: dict[str, Any]
    teacher: dict[str, Any] = field(default_factory=lambda: {"name": "incremental"})
    estimator: dict[str, Any] | None = None
    decide_every: int = 3
    count_omission: bool = False
    count_abort: bool = False
    seed: int | None = None
    metadata: dict[str, Any] = field(default_factory=dict)
    #: When a new level applies on the rig (``now``, ``next_trial``, ``next_session``); None: the daemon's default.
    applies: str | None = None
    #: Keep a trial run at the level the teacher just left (a rig a trial behind) as evidence (verdict ``late``).
    count_late: bool = False

    @classmethod
    def discrete(cls, levels: int, teacher: str = "incremental", params: dict[str, Any] | None = None,
                 level_params: list[dict[str, Any]] | None = None, **kw) -> SubjectConfig:
        """``params``: the teacher's; ``level_params``: the task parameters of each level (one object per level,
        level 1 first), which come back with every assignment (``RigAssignment.params``)."""
        curriculum: dict[str, Any] = {"kind": "discrete", "levels": levels}
        if level_params is not None:
            curriculum["params"] = level_params
        return cls(curriculum=curriculum, teacher={"name": teacher, "params": params or {}}, **kw)

    def body(self) -> dict[str, Any]:
        body = {"curriculum": self.curriculum, "teacher": self.teacher, "decide_every": self.decide_every,
                "count_omission": self.count_omission, "count_abort": self.count_abort,
                "metadata": {"registered_by": "teachd rig", **self.metadata}}
        if self.estimator is not None:
            body["estimator"] = self.estimator
        if self.seed is not None:
            body["seed"] = self.seed
        if self.applies is not None:
            body["applies"] = self.applies
        if self.count_late:  # sent only when set: a daemon from before count_late takes the body as it did
            body["count_late"] = True
        return body


@dataclass
class Delivery:
    """What one ``deliver`` call did."""

    sent: int = 0
    refused: int = 0
    off_level: int = 0  # stored, not counted: run at a level other than the assignment
    not_counted: int = 0  # stored, not counted: an outcome the config does not count (omission, abort)
    subjects: list[str] = field(default_factory=list)
    unavailable: str | None = None  # why the daemon could not be reached (trials stay spooled)
    backing_off: bool = False  # not tried: the daemon failed recently
    retry_in_s: float | None = None  # after a failed try: when the next one will be made

    @property
    def ok(self) -> bool:
        return self.unavailable is None


class Rig:
    """See the module docstring. Thread-safe: one delivery runs at a time."""

    def __init__(self, client: Any, spool: Spool, subject: SubjectConfig, *,
                 options: RecordOptions | None = None, sinks: Sequence[Sink] = (),
                 batch_size: int = 200, on_change_only: bool = False, retry_max_s: float = 10.0,
                 local_engine: bool = False):
        self.link = daemon.Link(client)
        #: The rig's own engine, teaching through outages (``local``); None: the last level stands meanwhile.
        self.local = LocalEngine(spool) if local_engine else None
        self.spool, self.subject_config, self.options = spool, subject, options or RecordOptions()
        self.sinks = list(sinks)
        self.batch_size = max(1, min(batch_size, MAX_BATCH))
        self.on_change_only = on_change_only
        self.retry_max_s = retry_max_s
        self._backoff, self._retry_at, self._last_failure = 0.0, 0.0, None
        self._lock = threading.RLock()
        self._emitted: dict[str, int | None] = {}
        #: trials the daemon stored but did not count, by verdict (off_level, not_counted), since the start
        self.not_counted: Counter[str] = Counter()
        #: called with every fresh assignment, after the sinks (tests, GUIs)
        self.listeners: list[Callable[[RigAssignment], None]] = []

    @classmethod
    def connect(cls, url: str, key: str | None = None, *, spool: str | Path, subject: SubjectConfig,
                timeout_s: float = 5.0, **kw) -> Rig:
        """A rig on the daemon at ``url``, spooling to the SQLite file ``spool``."""
        return cls(daemon.make_client(url, key, timeout_s=timeout_s), Spool(spool), subject, **kw)

    def close(self) -> None:
        self.link.close()
        self.spool.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- the API for rig software -------------------------------------------------------
    def parse(self, record: dict[str, Any] | RigTrial) -> RigTrial:
        return record if isinstance(record, RigTrial) else parse_record(record, self.options)

    def submit(self, record: dict[str, Any] | RigTrial) -> RigTrial:
        """Parse and spool a record durably; send nothing yet."""
        trial = self.parse(record)
        recorded = self.spool.record([trial])
        if recorded.conflicts:
            raise RecordConflict(recorded.conflicts[0].error, "trial_id")
        return trial

    def report(self, record: dict[str, Any] | RigTrial) -> RigAssignment:
        """Spool the trial, deliver the subject's queue, return the assignment in force (module docstring)."""
        trial = self.submit(record)
        self.deliver([trial.subject_id])
        return self.current(trial.subject_id)

    def start(self, subject_id: str) -> RigAssignment:
        """Register the subject if need be and deliver its queue: the level to run first (or next)."""
        self.deliver([subject_id], register=True, force=True)
        return self.current(subject_id)

    def current(self, subject_id: str) -> RigAssignment:
        """The last assignment the daemon gave, ``stale`` while trials of the subject wait in the spool."""
        doc = self.spool.assignment(subject_id)
        stale = bool(self.spool.pending(subject_id, limit=1)) or doc is None
        if doc is None:
            return RigAssignment(subject_id=subject_id, level=None, stale=True)
        return self._assignment(subject_id, doc, doc.get("after_trial"), stale=stale)

    # -- delivering ------------------------------------------------------------------
    def deliver(self, subjects: Iterable[str] | None = None, register: bool = False, force: bool = False
                ) -> Delivery:
        """Send spooled trials in order (all subjects, or these); stops at the first unreachable daemon.

        After a failed try the daemon is left alone for a while (0.25 s, doubling to ``retry_max_s``), so
        that ``report`` answers at once, with the last level, while the daemon is down; ``force`` tries now.
        """
        result = Delivery()
        with self._lock:
            if not force and time.monotonic() < self._retry_at:
                result.unavailable = self._last_failure or "backing off"
                result.backing_off = True
                self._teach_locally(subjects)
                return result
            targets = list(subjects) if subjects is not None else self.spool.subjects_pending()
            for subject_id in targets:
                try:
                    if register or self.spool.pending(subject_id, limit=1):
                        self._deliver_subject(subject_id, result)
                except Unavailable as exc:
                    result.unavailable = self._last_failure = str(exc)
                    self._backoff = min(self.retry_max_s, max(0.25, 2 * self._backoff))
                    self._retry_at = time.monotonic() + self._backoff
                    result.retry_in_s = self._backoff
                    self._teach_locally(subjects)
                    return result
            self._backoff, self._retry_at, self._last_failure = 0.0, 0.0, None
        return result

    def _teach_locally(self, subjects: Iterable[str] | None) -> None:
        """The daemon is away: with ``local_engine``, the rig's own engine judges what was spooled since, and a
        decision it makes is the subject's assignment (emitted) until the daemon is back."""
        if self.local is None:
            return
        for subject_id in list(subjects) if subjects is not None else self.spool.subjects_pending():
            before = self.spool.assignment(subject_id)
            if self.local.advance(subject_id) is not None and self.spool.assignment(subject_id) != before:
                self._emit(self.current(subject_id))

    def _deliver_subject(self, subject_id: str, result: Delivery) -> None:
        before = self.spool.assignment(subject_id)
        if not self.spool.registered(subject_id):
            self._register(subject_id)
        result.subjects.append(subject_id)
        re_registered = False
        while batch := self.spool.pending(subject_id, limit=self.batch_size):
            try:
                doc = self._post(subject_id, batch, result)
            except Refused as exc:
                if exc.status == 404 and not re_registered:  # the daemon lost the student (a new database)
                    log.warning("%s is unknown to the daemon: registering it again", subject_id)
                    self.spool.set_registered(subject_id, None, registered=False)
                    self._register(subject_id)
                    re_registered = True
                    continue
                if exc.status in (401, 403):
                    raise RigError(f"the daemon refused the key ({exc.status}: {exc.detail}); "
                                   f"{len(batch)}+ trials stay spooled: fix --key / $TEACHD_KEY and run "
                                   "again") from None
                if exc.status == 413 and len(batch) > 1:
                    self.batch_size = max(1, len(batch) // 2)
                    continue
                self._one_by_one(subject_id, batch, result)
                continue
            self._acknowledged(subject_id, batch, doc, result)
        if self.local is not None:  # everything delivered: the daemon's engine, for the next outage
            after = self.spool.assignment(subject_id)
            if after is not None:
                self.local.reconciled(subject_id, before, after)
            self.local.keep(subject_id, self.link.get_engine(subject_id))

    def _one_by_one(self, subject_id: str, batch: list[Pending], result: Delivery) -> None:
        """A refused batch: find the trials the daemon will never take, set them aside, send the rest.

        In order, one by one.
        """
        for item in batch:
            try:
                doc = self._post(subject_id, [item], result)
            except Refused as exc:
                if exc.status in (401, 403, 404):
                    raise
                log.error("the daemon refused trial %s of %s (%d: %s); set aside in the spool's rejected "
                          "table", item.trial_id, subject_id, exc.status, exc.detail)
                self.spool.refused_by_daemon(item, f"{exc.status}: {exc.detail}")
                result.refused += 1
                continue
            self._acknowledged(subject_id, [item], doc, result)

    def _post(self, subject_id: str, batch: list[Pending], result: Delivery) -> dict[str, Any]:
        try:
            return self.link.post_trials(subject_id, [p.body for p in batch])
        except TooManyRefusals as exc:
            if exc.posted is not None:  # stored: not to be sent again
                self._acknowledged(subject_id, batch, exc.posted, result)
            raise RigError(f"{exc}. Check that the rig runs the level teachd assigns (the level file or "
                           "command), or post an override to the level it runs; for reused trial ids, give "
                           "the session a new session_id") from None

    def _acknowledged(self, subject_id: str, batch: list[Pending], doc: dict[str, Any],
                      result: Delivery) -> None:
        for verdict, _ in doc.get("not_counted", {}).values():
            self.not_counted[verdict] += 1
            if verdict == "off_level":
                result.off_level += 1
            else:
                result.not_counted += 1
        assignment = {**doc["assignment"], "after_trial": batch[-1].trial_id}
        self.spool.delivered([p.id for p in batch], subject_id, assignment)
        result.sent += len(batch)
        self._emit(self._assignment(subject_id, assignment, batch[-1].trial_id, stale=False))

    def _register(self, subject_id: str) -> None:
        try:
            student = self.link.put_student(subject_id, self.subject_config.body())
        except Refused as exc:
            if exc.status != 409:
                if exc.status in (401, 403):
                    raise RigError(f"the daemon refused the key ({exc.status}: {exc.detail}): "
                                   "fix --key") from None
                raise RigError(f"the daemon refused to register {subject_id} ({exc.status}: {exc.detail}): "
                               "fix the subject config (curriculum, teacher)") from None
            log.warning("%s exists on the daemon with another config; its stored config is kept", subject_id)
            student = self.link.get_student(subject_id)
        self.spool.set_registered(subject_id, {**student["assignment"], "after_trial": None})
        log.info("registered %s: level %s", subject_id, student["assignment"]["level"])
        self._emit(self._assignment(subject_id, student["assignment"], None, stale=False))

    def _assignment(self, subject_id: str, doc: dict[str, Any], after: str | None,
                    stale: bool) -> RigAssignment:
        return RigAssignment(subject_id=subject_id, level=int(doc["level"]) - self.options.level_offset,
                             decision=doc.get("decision"), seq=doc.get("seq"),
                             graduated=bool(doc.get("graduated", False)),
                             estimate=dict(doc.get("estimate") or {}),
                             trial_count=doc.get("trial_count"), after_trial=after, stale=stale,
                             difficulty=doc.get("difficulty"), increment=doc.get("increment"),
                             params=doc.get("params"), applies=doc.get("applies"), local=bool(doc.get("local")))

    def _emit(self, a: RigAssignment) -> None:
        if self.on_change_only and self._emitted.get(a.subject_id, object()) == a.level:
            return
        self._emitted[a.subject_id] = a.level
        for sink in self.sinks:
            sink.emit(a)
        for listener in self.listeners:
            listener(a)
