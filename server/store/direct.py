"""The trial post's read and write as hand-written statements: one statement (one round trip) each.

Through SQLAlchemy the post costs a pool ping, BEGIN, two SELECTs and COMMIT
to read, then BEGIN, UPDATE, one INSERT per table and COMMIT to write: about
ten round trips to the server, each a wait and a few tens of microseconds of
CPU on both sides. Here each half is one statement, run in autocommit (one
statement is its own transaction) and prepared by psycopg:

* ``HEAD``: the student's head and, in a sub-select, which of the batch's
  trial ids are stored (with their bodies' hashes); the ids travel as one
  JSON array, unpacked into the array an index scan takes.
* ``APPEND_COMMIT``: a data-modifying CTE. The snapshot UPDATE is conditional
  on the version and transcript length read; the trial and decision INSERTs
  select from its RETURNING, so they insert nothing when it matched no row.
  The rows travel as two JSON documents (``jsonb_array_elements``), so the
  text is one for any batch size and a 1000-trial post is still one
  statement.

Parameters are scalars and JSON text, never Python lists: psycopg adapts a
list element by element in Python, and works out the array's type anew for
every statement: half the server's CPU of a 1000-trial post
(docs/benchmarks.md, "B, again").

SQLite reads the head with ``SQLITE_HEAD`` on the group-committing writer's
connection (whose page cache stays warm) and writes with its ``Prepared``
statements there.

Values are stored exactly as the SQLAlchemy models store them (JSON as
``json.dumps`` text, aware UTC timestamps), so every other query reads them
back unchanged; the shared suite runs through both paths.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from datetime import datetime
from typing import Any

from ..teaching.engine import DecisionRecord
from .records import NewTrial

SQLITE_HEAD = """
SELECT s.id, s.config_sha256, s.archived_at, st.version, st.state, st.trial_count, st.appended,
       (SELECT json_group_array(json_array(t.trial_id, t.body_sha256))
          FROM trials t WHERE t.student_pk = s.id AND t.trial_id IN (SELECT value FROM json_each(?)))
  FROM students s JOIN student_states st ON st.student_pk = s.id
 WHERE s.tenant_id = ? AND s.student_id = ?
"""

HEAD = """
SELECT s.id, s.config_sha256, s.archived_at, st.version, st.state, st.trial_count, st.appended,
       (SELECT coalesce(json_agg(json_build_array(t.trial_id, t.body_sha256)), '[]'::json)
          FROM trials t WHERE t.student_pk = s.id
           AND t.trial_id = ANY(ARRAY(SELECT jsonb_array_elements_text(%(ids)s::jsonb))))
  FROM students s JOIN student_states st ON st.student_pk = s.id
 WHERE s.tenant_id = %(tenant_id)s AND s.student_id = %(student_id)s
"""

#: The columns of a trial row and of a decision row in ``APPEND_COMMIT``'s documents, in order, with their types.
TRIAL_FIELDS = (("seq", "int"), ("trial_id", "text"), ("body_sha256", "text"), ("level", "int"),
                ("difficulty", "float8"), ("outcome", "text"), ("verdict", "text"), ("assigned_level", "int"),
                ("block_end", "bool"), ("started_at", "timestamptz"), ("ended_at", "timestamptz"),
                ("response_time_s", "float8"), ("rig_id", "text"), ("params", "json"), ("session_id", "text"),
                ("assignment_seq", "int"), ("assignment_local", "bool"), ("local_decision_seq", "int"),
                ("local_decision_level", "int"))
DECISION_FIELDS = (("seq", "int"), ("action", "text"), ("level", "int"), ("previous_level", "int"),
                   ("estimate", "json"), ("graduated", "bool"), ("trial_count", "int"), ("reason", "text"),
                   ("difficulty", "float8"), ("increment", "float8"))


def _columns(fields: Sequence[tuple[str, str]]) -> tuple[str, str]:
    """The column list, and the expressions that take each column from a row ``u`` of the document."""
    return (", ".join(name for name, _ in fields),
            ", ".join(f"(u->>{i})::{sql}" for i, (_, sql) in enumerate(fields)))


_T_COLUMNS, _T_VALUES = _columns(TRIAL_FIELDS)
_D_COLUMNS, _D_VALUES = _columns(DECISION_FIELDS)

APPEND_COMMIT = f"""
WITH s AS (
  UPDATE student_states
     SET version = %(version)s, state = %(state)s, level = %(level)s, decision_seq = %(decision_seq)s,
         trial_count = %(trial_count)s, appended = %(appended)s, graduated = %(graduated)s, updated_at = %(at)s
   WHERE student_pk = %(pk)s AND version = %(expected)s AND appended = %(expected_appended)s
  RETURNING student_pk
), t AS (
  INSERT INTO trials (student_pk, {_T_COLUMNS}, received_at)
  SELECT s.student_pk, {_T_VALUES}, %(at)s FROM s, jsonb_array_elements(%(trials)s::jsonb) AS u
), d AS (
  INSERT INTO decisions (student_pk, {_D_COLUMNS}, request_id, created_at)
  SELECT s.student_pk, {_D_VALUES}, NULL, %(at)s FROM s, jsonb_array_elements(%(decisions)s::jsonb) AS u
)
SELECT count(*) FROM s
"""

#: ``APPEND_COMMIT`` for a step that reopened a stored decision (the engine's rule 7): the stored version of
#: decision ``%(reopened)s`` is superseded in the same statement, as the new one is inserted (the UPDATE sees
#: the statement's snapshot, which holds the old row only).
APPEND_COMMIT_REOPENING = APPEND_COMMIT.replace("""
SELECT count(*) FROM s""", """, r AS (
  UPDATE decisions SET superseded_at = %(at)s
   WHERE student_pk = (SELECT student_pk FROM s) AND seq = %(reopened)s AND superseded_at IS NULL
)
SELECT count(*) FROM s""")


def append_commit_params(pk: int, version: int, appended: int, trials: Sequence[tuple[NewTrial, str]],
                         block_end: bool, verdicts: Sequence[tuple[str, int]], decisions: Sequence[DecisionRecord],
                         state: dict[str, Any], state_text: str, at: datetime, reopened: int | None = None
                         ) -> dict[str, Any]:
    """``APPEND_COMMIT``'s parameters. The rows travel as one JSON document each (arrays in ``TRIAL_FIELDS`` /
    ``DECISION_FIELDS`` order), made by the C encoder in one call: psycopg adapts a list parameter element by
    element in Python, which cost more than the rest of a 1000-trial post. Free-form JSON values (a trial's
    params, a decision's estimate) travel as their stored text, a JSON string inside the document, so they are
    stored byte for byte as ``json.dumps`` writes them (a missing one as ``null``, as SQLAlchemy stores it); times as
    ISO 8601 with their offset."""
    last = len(trials) - 1
    rows = [(appended + i + 1, t.trial_id, digest, t.level, t.difficulty, t.outcome, verdict, assigned,
             block_end and i == last, t.started_at and t.started_at.isoformat(),
             t.ended_at and t.ended_at.isoformat(), t.response_time_s, t.rig_id,
             "null" if t.params is None else json.dumps(t.params), t.session_id, t.assignment_seq,
             t.assignment_local, t.local_decision and t.local_decision[0], t.local_decision and t.local_decision[1])
            for i, ((t, digest), (verdict, assigned)) in enumerate(zip(trials, verdicts, strict=True))]
    made = [(d.seq, d.action, d.level, d.previous_level, json.dumps(d.estimate), d.graduated, d.trial_count,
             d.reason, d.difficulty, d.increment) for d in decisions]
    return {
        "pk": pk, "expected": version, "expected_appended": appended, "version": version + 1,
        "state": state_text, "level": state["level"], "decision_seq": state["seq"],
        "trial_count": state["trial_count"], "appended": appended + len(trials), "graduated": state["graduated"],
        "at": at, "trials": _ENCODE(rows), "decisions": _ENCODE(made), "reopened": reopened,
    }


#: JSON for the row documents: no NaN (a store of it would fail later, in the database, less clearly).
_ENCODE = json.JSONEncoder(allow_nan=False, separators=(",", ":")).encode
