"""What the store refuses, by kind. Each message says what was wrong and what to do.

The API turns each kind into one HTTP status (``server.api.problems``); the
store knows nothing of HTTP.
"""

from __future__ import annotations


class StoreError(Exception):
    """Base of the store's refusals. ``code`` is a stable slug for clients and problem types."""

    code = "store-error"

    def __init__(self, message: str, code: str | None = None):
        super().__init__(message)
        self.message = message
        if code is not None:
            self.code = code


class NotFound(StoreError):
    code = "not-found"


class Conflict(StoreError):
    """The request contradicts what is stored (another body under the same id, an archived student)."""

    code = "conflict"


class AlreadyStored(Conflict):
    """A write that assumed its trials new met one already stored (the database's unique key); nothing was
    written. The caller reads which are stored, and acknowledges those as repeats."""

    code = "trial-already-stored"


class InvalidInput(StoreError):
    """Well-formed but impossible for this student (a level beyond its curriculum, a bad teacher parameter)."""

    code = "invalid-input"


class Unavailable(StoreError):
    """The database is busy or unreachable: nothing was written; retry later."""

    code = "database-unavailable"


class OutcomeUnknown(Unavailable):
    """The connection failed after a write was sent (during its COMMIT, or while the one autocommit statement
    ran): the write may or may not be stored, and no one can tell until the database answers again. The caller
    retries with the same trial ids, which is safe because trials are idempotent by id (a stored one is
    acknowledged again, never applied twice)."""

    code = "outcome-unknown"


class SchemaMismatch(StoreError):
    """The database schema is not the one this code needs; the message names the command to run."""

    code = "schema-mismatch"
