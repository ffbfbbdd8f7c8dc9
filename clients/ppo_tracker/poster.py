"""``OutcomePoster``: episode outcomes to the teacher from a background thread, off the training loop.

The training loop calls ``submit`` (a queue put, never blocking on the
network) and reads ``latest`` (the last assignment the teacher returned).
A daemon thread drains the queue every ``interval_s`` or as soon as
``max_batch`` outcomes wait, posts them in order through a ``TeacherLink``,
and keeps the assignment each post returns. Order is kept: one thread posts,
in the order outcomes were submitted.

If the teacher is unreachable the link retries (same trial ids, applied once);
a batch the teacher refuses (``LinkError``) is logged and counted in
``stats["refused"]``, and training goes on with the last assignment; but a
``FatalLinkError`` (trial ids reused: another run's transcript; or many
outcomes in a row not counted) is kept in ``failed``, nothing more is posted,
and the callback raises it at its next step, which ends training.
``flush`` waits until everything submitted so far has been posted.
``mark_block_end(id)`` queues the end of a block (a rollout, say): once the
outcomes submitted before it are posted, the teacher decides on them at once.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from dataclasses import dataclass
from typing import Any

from .links import Assignment, FatalLinkError, LinkError, TeacherLink

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class _BlockEnd:
    block_end_id: str


class OutcomePoster:
    def __init__(self, link: TeacherLink, *, max_batch: int = 256, interval_s: float = 0.25):
        self.link, self.max_batch, self.interval_s = link, max_batch, interval_s
        self._queue: queue.Queue[dict[str, Any] | _BlockEnd | None] = queue.Queue()
        self._latest: Assignment | None = None
        self._lock = threading.Lock()
        self._idle = threading.Condition(self._lock)
        self._submitted = 0
        self._done = 0
        self._thread: threading.Thread | None = None
        self.stats = {"posted": 0, "batches": 0, "refused": 0, "errors": 0, "post_s": 0.0, "block_ends": 0}
        self.history: list[Assignment] = []  # every distinct assignment seen, in order
        self.failed: FatalLinkError | None = None  # set once: training should stop (the callback raises it)

    # -- training-loop side -----------------------------------------------------
    def start(self) -> Assignment:
        """Open the student (synchronously: training needs a first level) and start the thread."""
        first = self.link.open()
        self._set(first)
        self._thread = threading.Thread(target=self._run, name="teachd-poster", daemon=True)
        self._thread.start()
        return first

    @property
    def latest(self) -> Assignment:
        with self._lock:
            return self._latest

    def submit(self, trial: dict[str, Any]) -> None:
        with self._lock:
            self._submitted += 1
        self._queue.put(trial)

    def mark_block_end(self, block_end_id: str) -> None:
        """The end of a block: after the outcomes submitted so far, the teacher decides.

        Applied once per ``block_end_id``.
        """
        with self._lock:
            self._submitted += 1
        self._queue.put(_BlockEnd(block_end_id))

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

    def close(self, timeout_s: float = 60.0) -> None:
        if self._thread is not None:
            self.flush(timeout_s)
            self._queue.put(None)
            self._thread.join(timeout_s)
            self._thread = None
        self.link.close()

    # -- poster thread --------------------------------------------------------------
    def _set(self, a: Assignment) -> None:
        with self._lock:
            if self._latest is None or a.seq != self._latest.seq:
                self.history.append(a)
            self._latest = a

    def _run(self) -> None:
        stop = False
        while not stop:
            try:
                first = self._queue.get(timeout=self.interval_s)
            except queue.Empty:
                continue
            if first is None:
                break
            if isinstance(first, _BlockEnd):
                self._end_block(first)
                continue
            batch = [first]
            mark = None
            # Let a few more outcomes arrive, then take everything waiting (up to max_batch or a block end).
            deadline = time.monotonic() + self.interval_s
            while len(batch) < self.max_batch:
                try:
                    item = self._queue.get(timeout=max(0.0, deadline - time.monotonic()))
                except queue.Empty:
                    break
                if item is None:
                    stop = True
                    break
                if isinstance(item, _BlockEnd):
                    mark = item
                    break
                batch.append(item)
            self._post(batch)
            if mark is not None:
                self._end_block(mark)

    def _end_block(self, mark: _BlockEnd) -> None:
        try:
            self._set(self.link.end_block(mark.block_end_id))
            self.stats["block_ends"] += 1
        except LinkError as exc:
            log.error("teacher refused the block end %s: %s", mark.block_end_id, exc)
        except Exception:  # the link gave up retrying; keep training on the last level
            log.exception("marking the block end %s failed", mark.block_end_id)
        finally:
            with self._idle:
                self._done += 1
                self._idle.notify_all()

    def _post(self, batch: list[dict[str, Any]]) -> None:
        t0 = time.perf_counter()
        try:
            if self.failed is not None:
                raise self.failed
            self._set(self.link.post(batch))
            self.stats["posted"] += len(batch)
            self.stats["batches"] += 1
        except FatalLinkError as exc:
            self.stats["refused"] += len(batch)
            if self.failed is None:
                self.failed = exc
                log.error("teacher refused %d trials; training must stop: %s", len(batch), exc)
        except LinkError as exc:
            self.stats["refused"] += len(batch)
            log.error("teacher refused %d trials: %s", len(batch), exc)
        except Exception:  # the link gave up retrying; keep training on the last level
            self.stats["errors"] += len(batch)
            log.exception("posting %d trials failed", len(batch))
        finally:
            self.stats["post_s"] += time.perf_counter() - t0
            with self._idle:
                self._done += len(batch)
                self._idle.notify_all()
