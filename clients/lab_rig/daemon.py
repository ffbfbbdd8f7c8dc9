"""The rig's view of the daemon: the three calls it makes and the two ways they fail.

``Link`` wraps ``clients.http.TeachdClient`` so that the rest of the rig
client sees only:

* ``Unavailable``: no answer worth acting on (no connection, timeouts, 5xx,
  429, after the client's own short retries). The trials stay spooled and are
  tried again later.
* ``Refused(status, detail)``: the daemon answered no (4xx). Retrying the
  same request will not help; the caller decides what to set aside.
* ``TooManyRefusals``: the client's count of trials in a row the teacher did
  not learn from reached its limit (``clients.http.RefusedInARow``); the
  answer that made it, when the trials were stored, is ``posted``.

The client is built with a short timeout and two attempts: a rig must get its
answer (or the last known level) quickly, and the spool, not the HTTP client,
is what keeps trials until the daemon is back.
"""

from __future__ import annotations

import dataclasses
import logging
from typing import Any

from clients.http import ApiError, RefusedInARow, RetryPolicy, TeachdClient, TrialsPosted
from clients.http import Unavailable as HttpUnavailable

log = logging.getLogger(__name__)

RIG_RETRY = RetryPolicy(attempts=2, backoff_s=0.1, max_backoff_s=0.5)


class Unavailable(RuntimeError):
    """The daemon did not answer usefully; try again later."""


class Refused(RuntimeError):
    """The daemon answered with a 4xx: ``status`` and its problem ``detail``."""

    def __init__(self, status: int, detail: str, code: str | None = None):
        super().__init__(f"{status}: {detail}")
        self.status, self.detail, self.code = status, detail, code


class TooManyRefusals(RuntimeError):
    """Many trials in a row not counted, or refused as trial-id-reused: ``posted`` (None: nothing stored)."""

    def __init__(self, message: str, posted: dict[str, Any] | None):
        super().__init__(message)
        self.posted = posted


def make_client(url: str, key: str | None, timeout_s: float = 5.0, max_refusals: int | None = None
                ) -> TeachdClient:
    """The rig's client. ``max_refusals`` (off by default): stop after that many off-level trials in a row.
    Off, because an off-level trial is a rig running a level its assignment never named, which the summary
    counts and the client logs with its reason: an operator's matter, not a reason to stop a running rig. (A
    backlog delivered after an outage is not off-level: every trial says the assignment it ran under.)"""
    return TeachdClient(url, key, timeout_s=timeout_s, retry=RIG_RETRY, max_refusals=max_refusals)


def _plain(value: Any) -> dict[str, Any]:
    """A model of clients.http as JSON-ready data (the spool stores assignments as JSON)."""
    doc = dataclasses.asdict(value)
    return {k: (v.isoformat() if hasattr(v, "isoformat") else v) for k, v in doc.items()}


class Link:
    def __init__(self, client: TeachdClient):
        self.client = client

    def _call(self, fn, *args, **kw):
        try:
            return fn(*args, **kw)
        except HttpUnavailable as exc:
            raise Unavailable(str(exc)) from None
        except ApiError as exc:
            if exc.status >= 500 or exc.status == 429:
                raise Unavailable(str(exc)) from None
            raise Refused(exc.status, exc.detail, exc.code) from None

    def put_student(self, student_id: str, body: dict[str, Any]) -> dict[str, Any]:
        """Create or confirm the student; its assignment (as a dict)."""
        student = self._call(self.client.put_student, student_id, **body)
        return {"assignment": _plain(student.assignment), "trial_count": student.trial_count}

    def get_student(self, student_id: str) -> dict[str, Any]:
        student = self._call(self.client.get_student, student_id)
        return {"assignment": _plain(student.assignment), "trial_count": student.trial_count}

    def get_engine(self, student_id: str) -> dict[str, Any]:
        """The student's config and engine state, for the rig's own engine (``local.LocalEngine``)."""
        return self._call(self.client.get_engine, student_id)

    def post_trials(self, student_id: str, trials: list[dict[str, Any]]) -> dict[str, Any]:
        """The answer: assignment, accepted, duplicates, and ``not_counted`` (trial id -> (verdict, reason))."""
        try:
            posted = self._call(self.client.post_trials, student_id, trials)
        except RefusedInARow as exc:
            raise TooManyRefusals(str(exc), None if exc.posted is None else _answer(exc.posted)) from None
        return _answer(posted)

    def close(self) -> None:
        self.client.close()


def _answer(posted: TrialsPosted) -> dict[str, Any]:
    return {"assignment": _plain(posted.assignment), "accepted": posted.accepted, "duplicates": posted.duplicates,
            "not_counted": {t.trial_id: (t.verdict, t.reason) for t in posted.not_counted()}}
