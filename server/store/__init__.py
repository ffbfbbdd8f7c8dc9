"""Storage of tenants, keys, students and their transcripts (SQLAlchemy 2; SQLite or PostgreSQL).

``Store`` is the one storage contract (its docstring states the invariants);
``records`` what it takes and returns; ``errors`` what it refuses.
"""

from .corrections import VoidBasis
from .database import DatabaseOptions, display_url, normalise_url
from .errors import (
    AlreadyStored,
    Conflict,
    InvalidInput,
    NotFound,
    OutcomeUnknown,
    SchemaMismatch,
    StoreError,
    Unavailable,
)
from .records import (
    SCOPES,
    Appended,
    CohortRecord,
    CreatedKey,
    ExportedTrial,
    FinishedStudent,
    Head,
    KeyInfo,
    NewTrial,
    Page,
    PendingTrial,
    Principal,
    PriorRecord,
    ReplayReport,
    SessionSummary,
    Step,
    StudentRecord,
    TrialRecord,
    Voided,
)
from .store import MAX_PAGE, Store
from .transcript import new_trials

__all__ = [
    "MAX_PAGE",
    "SCOPES",
    "AlreadyStored",
    "Appended",
    "CohortRecord",
    "Conflict",
    "CreatedKey",
    "DatabaseOptions",
    "ExportedTrial",
    "FinishedStudent",
    "Head",
    "InvalidInput",
    "KeyInfo",
    "NewTrial",
    "NotFound",
    "OutcomeUnknown",
    "Page",
    "PendingTrial",
    "Principal",
    "PriorRecord",
    "ReplayReport",
    "SchemaMismatch",
    "SessionSummary",
    "Step",
    "Store",
    "StoreError",
    "StudentRecord",
    "TrialRecord",
    "Unavailable",
    "VoidBasis",
    "Voided",
    "display_url",
    "new_trials",
    "normalise_url",
]
