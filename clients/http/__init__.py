"""HTTP clients of teachd: ``TeachdClient`` (blocking) and ``AsyncTeachdClient`` (asyncio), over httpx.

Talks to the daemon over HTTP only (never imports ``server``). Retries
connection errors, timeouts, 429 and 5xx with the same request, which is safe
because every request is idempotent: trials carry ids fixed before the first
attempt, overrides an ``override_id``, PUT / archive / unarchive are idempotent,
and so is a void with the same reason.

    with TeachdClient(url, key) as c:
        c.put_student("mouse-7", curriculum=10, teacher="adaptive")
        answer = c.post_trial("mouse-7", level=1, outcome="success")
        next_level = answer.assignment.level
"""

from .client import AsyncTeachdClient, TeachdClient
from .errors import ApiError, Conflict, NotFound, RefusedInARow, TeachdError, Unavailable
from .models import (
    Assignment,
    Cohort,
    CohortPrior,
    Decision,
    FitOn,
    Page,
    PriorVersion,
    Student,
    Trial,
    TrialRecord,
    TrialsPosted,
    TrialVerdict,
    Voided,
)
from .retry import NO_RETRY, RetryPolicy

__all__ = [
           "NO_RETRY",
           "ApiError",
           "Assignment",
           "AsyncTeachdClient",
           "Cohort",
           "CohortPrior",
           "Conflict",
           "Decision",
           "FitOn",
           "NotFound",
           "Page",
           "PriorVersion",
           "RefusedInARow",
           "RetryPolicy",
           "Student",
           "TeachdClient",
           "TeachdError",
           "Trial",
           "TrialRecord",
           "TrialVerdict",
           "TrialsPosted",
           "Unavailable",
           "Voided",
]
