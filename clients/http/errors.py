"""How a call fails: the daemon refused (``ApiError``, with its problem) or could not be reached."""

from __future__ import annotations

from typing import Any


class TeachdError(Exception):
    """Base of every error this client raises."""


class ApiError(TeachdError):
    """The daemon answered 4xx (or 5xx after the retries).

    ``status``, ``code`` and ``detail`` of its problem document (``problem``).
    """

    def __init__(self, status: int, detail: str, code: str | None = None,
                 problem: dict[str, Any] | None = None):
        super().__init__(f"{status} {code or ''}: {detail}".replace("  ", " "))
        self.status, self.detail, self.code, self.problem = status, detail, code, problem or {}


class NotFound(ApiError):
    """404: no such student for this key (or no such resource)."""


class Conflict(ApiError):
    """409: contradicts what is stored (a trial id reused with another body, another student config...)."""


class Unavailable(TeachdError):
    """No answer after every retry (connection refused, timeouts, 5xx). Safe to retry later: trial ids
    make the retry idempotent."""


class RefusedInARow(TeachdError):
    """``count`` trials in a row for ``student_id`` that the teacher did not learn from: run off the assigned
    level (recorded, not counted: ``posted`` is the answer that made the count, its trials stored), or refused
    as trial-id-reused (409: ``posted`` is None, nothing stored). Something is off (a rig running another level
    than assigned, a script posting into another run's transcript): the message says what."""

    def __init__(self, student_id: str, count: int, last: str, posted: Any = None):
        super().__init__(f"{count} trials in a row for {student_id} taught the teacher nothing; the last: {last}")
        self.student_id, self.count, self.last, self.posted = student_id, count, last, posted
