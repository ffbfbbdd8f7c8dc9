"""Storage of tenants, keys, students and their transcripts (SQLAlchemy 2; SQLite or PostgreSQL).

``Store`` is the one storage contract (its docstring states the invariants);
``records`` what it takes and returns; ``errors`` what it refuses.
"""

from .database import DatabaseOptions, display_url, normalise_url
from .errors import Conflict, InvalidInput, NotFound, SchemaMismatch, StoreError, Unavailable
from .records import (
                      Assignment,
                      CreatedKey,
                      DecisionEntry,
                      KeyInfo,
                      NewTrial,
                      Page,
                      Principal,
                      ReplayReport,
                      StudentRecord,
                      TrialRecord,
                      TrialsPosted,
)
from .store import MAX_PAGE, Store

__all__ = [
                      "MAX_PAGE",
                      "Assignment",
                      "Conflict",
                      "CreatedKey",
                      "DatabaseOptions",
                      "DecisionEntry",
                      "InvalidInput",
                      "KeyInfo",
                      "NewTrial",
                      "NotFound",
                      "Page",
                      "Principal",
                      "ReplayReport",
                      "SchemaMismatch",
                      "Store",
                      "StoreError",
                      "StudentRecord",
                      "TrialRecord",
                      "TrialsPosted",
                      "Unavailable",
                      "display_url",
                      "normalise_url",
]
