"""The storage contract of teachd, on SQLAlchemy 2 (SQLite or PostgreSQL): persistence primitives only.

``Store`` reads and writes; it runs no teacher and decides nothing (the use
cases live in ``server.service``). Its parts, one concern each:
``tenants`` (tenants and keys), ``students`` (create, read, list, archive,
unarchive), ``cohorts`` (cohorts, their finished students, the versions of
their learned prior), ``transcript`` (the write head, appends, conditional snapshot
writes, the transcript's pages), ``corrections`` (voiding a trial, with its
audit trail), ``exports`` (trials with their sessions, per student or per
tenant; per-session summaries), ``roster`` (reads over many students: the
dashboard's).

Contract (the shared suite in ``tests/store`` checks it on every backend):

* **One transaction per call.** Every write either commits all it writes or
  nothing: a refusal (``StoreError``) or any failure leaves no row behind.
* **Versioned snapshots.** A student's snapshot (engine state, counters) has a
  ``version``; a decision is written with ``commit`` / ``append_commit`` only
  if the version it was computed from is still the stored one, else the call
  writes nothing and answers False (the caller recomputes). So no lock is held
  while a teacher computes, and concurrent writers never lose an update.
* **Per-student order.** Appends to one student run one at a time (row locks
  on PostgreSQL, the one group-committing writer on SQLite); a trial's ``seq``
  is its place in the transcript, and every decision is computed over the
  transcript in that order.
* **Idempotent trials.** A trial id already stored for the student is
  acknowledged (counted in ``duplicates``) and not stored again; the same id
  with a different body is a ``Conflict`` and nothing of the batch is written.
* **Nothing is deleted.** A void marks its trial and supersedes the decisions
  it recomputes (they stay, marked); archiving is undone by unarchiving.
* **Tenant isolation.** Every student call takes the tenant; a student of
  another tenant is ``NotFound``, exactly as one that does not exist.
* **Returned records are copies** and never change (``records``).
* **Thread-safe.** One ``Store`` serves all threads of a process; it caches
  nothing read from the database.
"""

from __future__ import annotations

from .cohorts import Cohorts
from .corrections import Corrections
from .exports import Exports
from .roster import Roster
from .students import Students
from .tenants import Tenants
from .transcript import MAX_PAGE

__all__ = ["MAX_PAGE", "Store"]


class Store(Tenants, Students, Cohorts, Corrections, Exports, Roster):
    """See the module docstring for the contract."""
