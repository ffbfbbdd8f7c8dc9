"""``HeadCache``: the head this process last stored for each student, so its next post need not read it.

Nearly every post of a student follows the previous one on the same worker,
so the head it would read (snapshot, version, transcript length) is the one
this process just wrote. A cached head is never trusted: the write it leads
to is conditional on its version and transcript length, and a trial id it
does not know of is refused by the database's unique key; either way the post
drops the entry and reads the head (``post_trials``). Bounded; least recently
used first out.
"""

from __future__ import annotations

from collections import OrderedDict
from threading import Lock
from typing import Any

from ..store import Head, Step

SIZE = 4096
CONFIGS = 100_000  # config hashes kept (one short string each)


class HeadCache:
    def __init__(self, size: int = SIZE):
        self.size = size
        self._heads: OrderedDict[tuple[int, str], tuple[Head, dict[str, Any]]] = OrderedDict()
        #: Each student's config hash, kept when its head is dropped: a config never changes, and knowing it lets
        #: an answer after a write be built without a read, which could fail and say nothing was written.
        self._configs: OrderedDict[tuple[int, str], str] = OrderedDict()
        self._lock = Lock()

    def saw(self, tenant_id: int, student_id: str, config_sha256: str) -> None:
        with self._lock:
            self._configs[(tenant_id, student_id)] = config_sha256
            self._configs.move_to_end((tenant_id, student_id))
            while len(self._configs) > CONFIGS:
                self._configs.popitem(last=False)

    def config_of(self, tenant_id: int, student_id: str) -> str | None:
        """The student's config hash, if this process has read its head."""
        with self._lock:
            return self._configs.get((tenant_id, student_id))

    def get(self, tenant_id: int, student_id: str) -> tuple[Head, dict[str, Any]] | None:
        """(head, its engine state parsed), or None."""
        with self._lock:
            found = self._heads.get((tenant_id, student_id))
            if found is not None:
                self._heads.move_to_end((tenant_id, student_id))
            return found

    def stored(self, tenant_id: int, student_id: str, head: Head, step: Step, appended: int) -> None:
        """``step`` was just stored over ``head`` (transcript now ``appended`` long, nothing awaiting)."""
        new = Head(pk=head.pk, config_sha256=head.config_sha256, archived=False, version=head.version + 1,
                   state=step.state_text, judged=appended, appended=appended)
        with self._lock:
            self._heads[(tenant_id, student_id)] = (new, step.state)
            self._heads.move_to_end((tenant_id, student_id))
            while len(self._heads) > self.size:
                self._heads.popitem(last=False)

    def drop(self, tenant_id: int, student_id: str) -> None:
        with self._lock:
            self._heads.pop((tenant_id, student_id), None)
