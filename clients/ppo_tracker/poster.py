"""``OutcomePoster``: episode outcomes to the teacher from a background thread, off the training loop.

The training loop calls ``submit`` (a queue put) and reads ``latest`` (the
newest assignment the teacher returned). A daemon thread drains the queue
every ``interval_s`` or as soon as ``max_batch`` outcomes wait (1000, what
one request carries: a backlog goes in few requests), posts them in order
through a ``TeacherLink``, and keeps the assignment each answer carries.
One thread posts, in the order outcomes were submitted. Each outcome carries
the ``assignment_seq`` of the assignment its env ran it under, so when it is
posted (at once, or after an outage) does not change how the teacher judges it.

* **Nothing is lost to an outage.** A post that fails for a reason that may
  pass (``TeacherLink.transient``: the daemon down or restarting, the network,
  a 5xx) is sent again, the same trials under the same ids (the daemon applies
  a repeat once), after the daemon's Retry-After when it gave one, else with
  backoff from ``backoff_s`` doubling up to ``max_backoff_s``; for as long as
  it takes. Training goes on meanwhile and its outcomes queue in memory, at
  most ``max_queued`` (``MAX_QUEUED``, 250,000: an outcome takes about 300
  bytes, so about 75 MB at the bound). At the bound ``submit`` blocks: the
  trainer waits for the teacher rather than drop an outcome, and a warning
  says so (once a minute while it lasts). What is still queued when the
  process ends is lost with it: ``close`` waits for the queue to drain and
  logs an error with the count if it could not.
* **A decision in the making blocks nothing.** A post never waits for a
  decision the daemon has not made yet (``decision_pending``): every episode
  is posted as it ends, and the new assignment is taken from a later answer
  (or, while nothing waits to be posted, asked for every ``interval_s``).
* **Only real errors stop training.** A batch the teacher refuses
  (``LinkError``: a 4xx other than the fatal ones) is logged and counted in
  ``stats["refused"]``, and training goes on. A ``FatalLinkError`` (the key
  or the student refused, a conflict with what is stored, episodes in a row
  at levels their assignments never named) is kept in ``failed``; nothing more
  is posted, and the callback raises it at its next step, which ends training.
  No timing (an outage, a slow decision, a backlog) ever does.
* **A log line a minute, not one per episode** (``log_every_s``). An outage
  logs a warning when it starts and a summary each minute it lasts (how long,
  how many outcomes queued), and one line when it ends; the teacher's verdicts
  are summarised once a minute (so many counted, late, off-level), a warning
  when some were off-level. ``verdicts`` holds the counts of the whole run.

``flush`` waits until everything submitted so far has been posted (or
refused). ``close`` flushes, stops the thread and says what could not be
posted, if anything. ``mark_block_end(id)`` queues the end of a block (a
rollout, say): once the outcomes submitted before it are posted, the teacher
decides on them at once.
"""

from __future__ import annotations

import collections
import contextlib
import logging
import queue
import threading
import time
from dataclasses import dataclass
from typing import Any

from .links import MAX_BATCH, Assignment, FatalLinkError, LinkError, Posted, TeacherLink

log = logging.getLogger(__name__)

#: The most outcomes the poster holds before ``submit`` blocks the trainer.
MAX_QUEUED = 250_000
#: How often an outage and the verdicts are logged, at most.
LOG_EVERY_S = 60.0


@dataclass(frozen=True)
class _BlockEnd:
    block_end_id: str


class OutcomePoster:
    def __init__(self, link: TeacherLink, *, max_batch: int = MAX_BATCH, interval_s: float = 0.25,
                 max_queued: int = MAX_QUEUED, backoff_s: float = 0.5, max_backoff_s: float = 5.0,
                 log_every_s: float = LOG_EVERY_S):
        self.link, self.max_batch, self.interval_s = link, max_batch, interval_s
        self.max_queued, self.backoff_s, self.max_backoff_s = max_queued, backoff_s, max_backoff_s
        self.log_every_s = log_every_s
        self._queue: queue.Queue[dict[str, Any] | _BlockEnd | None] = queue.Queue(maxsize=max_queued)
        self._latest: Assignment | None = None
        self._lock = threading.Lock()
        self._idle = threading.Condition(self._lock)
        self._abandon = threading.Event()  # close: stop retrying, post nothing more
        self._submitted = 0
        self._done = 0
        self._thread: threading.Thread | None = None
        self._pending = False  # the last answer said a decision is pending
        self._down_since: float | None = None
        self._next_outage_log = 0.0
        self._window: collections.Counter[str] = collections.Counter()  # verdicts since the last summary
        self._next_summary = time.monotonic() + log_every_s
        self._reason: str | None = None  # the last reason given for an episode not counted
        self._warned_duplicates = False
        self.stats: dict[str, float] = {
            "posted": 0, "stored": 0, "duplicates": 0, "refused": 0, "unposted": 0, "errors": 0, "batches": 0,
            "retries": 0, "outages": 0, "outage_s": 0.0, "blocked_s": 0.0, "post_s": 0.0, "block_ends": 0}
        self.verdicts: collections.Counter[str] = collections.Counter()  # every episode posted, by verdict
        self.history: list[Assignment] = []  # every distinct assignment seen, in order
        self.failed: FatalLinkError | None = None  # set once: training should stop (the callback raises it)

    # -- training-loop side -----------------------------------------------------
    def start(self, timeout_s: float = 120.0) -> Assignment:
        """Open the student (synchronously: training needs a first level; an unreachable teacher is retried
        for up to ``timeout_s``) and start the thread. A refusal (``LinkError``) is raised as it is."""
        deadline, delay = time.monotonic() + timeout_s, self.backoff_s
        while True:
            try:
                first = self.link.open()
                break
            except LinkError:
                raise
            except Exception as exc:  # the link says which failures pass; the rest are raised
                wait = self._retry_wait(exc, delay)
                if not self.link.transient(exc) or time.monotonic() + wait > deadline:
                    raise
                self._unreachable(exc)
                time.sleep(wait)
                delay = min(2 * delay, self.max_backoff_s)
        self._reachable()
        self._set(first)
        self._thread = threading.Thread(target=self._run, name="teachd-poster", daemon=True)
        self._thread.start()
        return first

    @property
    def latest(self) -> Assignment:
        with self._lock:
            return self._latest

    @property
    def queued(self) -> int:
        """Outcomes (and block ends) submitted and not yet posted."""
        with self._lock:
            return self._submitted - self._done

    def submit(self, trial: dict[str, Any]) -> None:
        """Queue one outcome; blocks only while ``max_queued`` are queued already (the teacher long unreachable)."""
        self._put(trial)

    def mark_block_end(self, block_end_id: str) -> None:
        """The end of a block: after the outcomes submitted so far, the teacher decides.

        Applied once per ``block_end_id``.
        """
        self._put(_BlockEnd(block_end_id))

    def _put(self, item: dict[str, Any] | _BlockEnd) -> None:
        if self._abandon.is_set():
            raise RuntimeError("the poster is closed")
        with self._lock:
            self._submitted += 1
        try:
            self._queue.put_nowait(item)
            return
        except queue.Full:
            pass
        t0 = next_log = time.monotonic()
        while True:
            now = time.monotonic()
            if self._abandon.is_set():
                with self._lock:
                    self._submitted -= 1
                raise RuntimeError("the poster is closed")
            if now >= next_log:
                down = f" (the teacher unreachable for {now - self._down_since:.0f} s)" if self._down_since else ""
                log.warning("%d outcomes queued, the most this poster holds (max_queued)%s: training waits until "
                            "the teacher takes some; none is dropped", self.max_queued, down)
                next_log = now + self.log_every_s
            try:
                self._queue.put(item, timeout=0.5)
                break
            except queue.Full:
                continue
        self.stats["blocked_s"] += time.monotonic() - t0

    def flush(self, timeout_s: float = 60.0) -> bool:
        """Wait until every trial submitted so far has been posted; False on timeout."""
        deadline = time.monotonic() + timeout_s
        with self._idle:
            target = self._submitted
            while self._done < target:
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._idle.wait(left)
        return True

    def close(self, timeout_s: float = 300.0) -> None:
        """Post what is queued (waiting up to ``timeout_s``), stop the thread, log the verdicts' summary, and
        say (an error) how many outcomes could not be posted, if any."""
        if self._thread is not None:
            self.flush(timeout_s)
            self._abandon.set()
            with contextlib.suppress(queue.Full):  # full: the thread sees _abandon at its next wait
                self._queue.put_nowait(None)
            self._thread.join(30.0)
            self._thread = None
            self._summarise(force=True)
            if self.stats["unposted"]:
                down = (f"the teacher has been unreachable for {time.monotonic() - self._down_since:.0f} s"
                        if self._down_since is not None else "training had to stop")
                log.error("%d outcomes were not posted: %s", self.stats["unposted"], down)
        self.link.close()

    # -- poster thread --------------------------------------------------------------
    def _set(self, a: Assignment) -> None:
        with self._lock:
            cur = self._latest
            if cur is not None and a.seq < cur.seq:
                return  # an answer older than one already taken
            if cur is None or (a.seq, a.level) != (cur.seq, cur.level):
                self.history.append(a)
            self._latest = a
        self._pending = a.decision_pending

    def _finish(self, n: int) -> None:
        with self._idle:
            self._done += n
            self._idle.notify_all()

    def _run(self) -> None:
        stop = False
        try:
            while not stop:
                batch, mark, stop = self._take()
                if batch:
                    self._deliver(batch)
                if mark is not None:
                    self._deliver_mark(mark)
                self._summarise()
        except Exception as exc:  # a bug here must stop training, not leave it waiting on a queue no one drains
            log.exception("the poster stopped")
            if self.failed is None:
                self.failed = FatalLinkError(f"the poster stopped ({type(exc).__name__}: {exc}): nothing more is "
                                             "posted")
        while True:  # closing: what is left was not posted
            try:
                item = self._queue.get_nowait()
            except queue.Empty:
                break
            if item is not None:
                self.stats["unposted"] += 1
                self._finish(1)

    def _take(self) -> tuple[list[dict[str, Any]], _BlockEnd | None, bool]:
        """The next batch (up to ``max_batch``, or a block end's outcomes before it), the block end if one ends
        it, and whether to stop."""
        try:
            first = self._queue.get(timeout=self.interval_s)
        except queue.Empty:
            if self._abandon.is_set():
                return [], None, True
            if self._pending:
                self._refresh()
            return [], None, False
        if first is None:
            return [], None, True
        if isinstance(first, _BlockEnd):
            return [], first, False
        batch = [first]
        # Let a few more outcomes arrive, then take everything waiting (up to max_batch or a block end).
        deadline = time.monotonic() + self.interval_s
        while len(batch) < self.max_batch:
            try:
                item = self._queue.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                break
            if item is None:
                return batch, None, True
            if isinstance(item, _BlockEnd):
                return batch, item, False
            batch.append(item)
        return batch, None, False

    def _retry_wait(self, exc: Exception, delay: float) -> float:
        """How long to wait before sending again: the daemon's Retry-After when it gave one, else ``delay``."""
        after = getattr(exc, "retry_after", None)
        return float(after) if after is not None else delay

    def _deliver(self, batch: list[dict[str, Any]]) -> None:
        """Post ``batch`` until the teacher takes or refuses it (retrying what may pass, for as long as it
        takes), or the poster is closed or failed."""
        n, delay = len(batch), self.backoff_s
        while True:
            if self.failed is not None or self._abandon.is_set():
                self.stats["unposted"] += n
                return self._finish(n)
            t0 = time.perf_counter()
            try:
                result = self.link.post(batch)
            except FatalLinkError as exc:
                self._fatal(exc, n)
                return self._finish(n)
            except LinkError as exc:
                self.stats["refused"] += n
                log.error("teacher refused %d trials: %s", n, exc)
                return self._finish(n)
            except Exception as exc:  # the link says which failures pass: retried; the rest logged
                if not self.link.transient(exc):
                    self.stats["errors"] += n
                    log.exception("posting %d trials failed", n)
                    return self._finish(n)
                self._unreachable(exc)
                self._abandon.wait(self._retry_wait(exc, delay))
                delay = min(2 * delay, self.max_backoff_s)
                continue
            self.stats["post_s"] += time.perf_counter() - t0
            self._reachable()
            self._took(result, n)
            return self._finish(n)

    def _deliver_mark(self, mark: _BlockEnd) -> None:
        delay = self.backoff_s
        try:
            while self.failed is None and not self._abandon.is_set():
                try:
                    self._set(self.link.end_block(mark.block_end_id))
                except LinkError as exc:
                    log.error("teacher refused the block end %s: %s", mark.block_end_id, exc)
                except Exception as exc:  # as in _deliver
                    if self.link.transient(exc):
                        self._unreachable(exc)
                        self._abandon.wait(self._retry_wait(exc, delay))
                        delay = min(2 * delay, self.max_backoff_s)
                        continue
                    log.exception("marking the block end %s failed", mark.block_end_id)
                else:
                    self._reachable()
                    self.stats["block_ends"] += 1
                return
        finally:
            self._finish(1)

    def _refresh(self) -> None:
        """A decision is pending and nothing waits to be posted: ask for the assignment."""
        try:
            a = self.link.refresh()
        except FatalLinkError as exc:
            self._fatal(exc, 0)
            return
        except Exception:  # noqa: BLE001 (a failed look costs nothing: the next post's answer carries it too)
            return
        if a is not None:
            self._set(a)

    def _took(self, result: Posted | Assignment, n: int) -> None:
        if isinstance(result, Assignment):  # a link that says nothing of verdicts: every trial taken
            result = Posted(result, (None,) * n)
        self._set(result.assignment)
        dup = sum(v == "duplicate" for v in result.verdicts)
        self.stats["posted"] += n
        self.stats["stored"] += n - dup
        self.stats["duplicates"] += dup
        self.stats["batches"] += 1
        if n and dup == n and not self._warned_duplicates:
            self._warned_duplicates = True  # once: the summaries count the rest
            log.warning("all %d episodes of a post were stored already (duplicates, not counted again): an earlier "
                        "run used these trial ids (give each run its own run_id: TeacherCallback makes one unless "
                        "given), or an attempt whose answer was lost had stored them", n)
        judged = collections.Counter(v for v in result.verdicts if v is not None)
        self.verdicts.update(judged)
        self._window.update(judged)
        if result.reason:
            self._reason = result.reason

    def _fatal(self, exc: FatalLinkError, n: int) -> None:
        posted = getattr(exc, "posted", None)  # the trials were stored: it is what they showed that is fatal
        if posted is not None:
            self._took(posted, n)
        else:
            self.stats["refused"] += n
        if self.failed is None:
            self.failed = exc
            log.error("training must stop: %s", exc)

    # -- what is logged ------------------------------------------------------------------
    def _unreachable(self, exc: Exception) -> None:
        now = time.monotonic()
        self.stats["retries"] += 1
        if self._down_since is None:
            self._down_since, self._next_outage_log = now, now + self.log_every_s
            self.stats["outages"] += 1
            log.warning("teacher unreachable (%s): %d outcomes queued; they are kept and sent again until the "
                        "teacher takes them", _short(exc), self.queued)
        elif now >= self._next_outage_log:
            self._next_outage_log = now + self.log_every_s
            log.warning("teacher unreachable for %.0f s (%s): %d outcomes queued, none lost; still retrying",
                        now - self._down_since, _short(exc), self.queued)

    def _reachable(self) -> None:
        if self._down_since is not None:
            down = time.monotonic() - self._down_since
            self.stats["outage_s"] += down
            self._down_since = None
            log.info("teacher reachable again after %.0f s: posting the %d outcomes queued", down, self.queued)

    def _summarise(self, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now < self._next_summary:
            return
        self._next_summary = now + self.log_every_s
        w, self._window = self._window, collections.Counter()
        if not w:
            return
        parts = ", ".join(f"{n} {v}" for v, n in w.most_common())
        notes = []
        if w["late"]:
            notes.append("late: run under an assignment the teacher had moved past, kept as evidence")
        if w["duplicate"]:
            notes.append("duplicate: stored already, by an attempt whose answer was lost or by an earlier run "
                         "under the same trial ids")
        if w["off_level"] or w["not_counted"]:
            notes.append(f"the last not counted: {self._reason}")
        log.log(logging.WARNING if w["off_level"] else logging.INFO, "teacher's verdicts on %d episodes: %s%s",
                sum(w.values()), parts, f" ({'; '.join(notes)})" if notes else "")


def _short(exc: Exception) -> str:
    text = f"{type(exc).__name__}: {exc}"
    return text if len(text) <= 200 else text[:197] + "..."
