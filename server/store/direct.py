"""The trial post's read and write as hand-written statements: one statement (one round trip) each.

Through SQLAlchemy the post costs a pool ping, BEGIN, two SELECTs and COMMIT
to read, then BEGIN, UPDATE, one INSERT per table and COMMIT to write: about
ten round trips to the server, each a wait and a few tens of microseconds of
CPU on both sides. Here each half is one statement, run in autocommit (one
statement is its own transaction) and prepared by psycopg:

* ``HEAD``: the student's head and, in a sub-select, which of the batch's
  trial ids are stored (with their bodies' hashes).
* ``APPEND_COMMIT``: a data-modifying CTE. The snapshot UPDATE is conditional
  on the version and transcript length read; the trial and decision INSERTs
  select from its RETURNING, so they insert nothing when it matched no row.
  The rows travel as arrays (``unnest``), so the text is one for any batch
  size and a 1000-trial post is still one statement.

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
          FROM trials t WHERE t.student_pk = s.id AND t.trial_id = ANY(%(ids)s::text[]))
  FROM students s JOIN student_states st ON st.student_pk = s.id
 WHERE s.tenant_id = %(tenant_id)s AND s.student_id = %(student_id)s
"""

APPEND_COMMIT = """
WITH s AS (
  UPDATE student_states
     SET version = %(version)s, state = %(state)s, level = %(level)s, decision_seq = %(decision_seq)s,
         trial_count = %(trial_count)s, appended = %(appended)s, graduated = %(graduated)s, updated_at = %(at)s
   WHERE student_pk = %(pk)s AND version = %(expected)s AND appended = %(expected_appended)s
  RETURNING student_pk
), t AS (
  INSERT INTO trials (student_pk, seq, trial_id, body_sha256, level, difficulty, outcome, verdict, assigned_level,
                      block_end, started_at, ended_at, response_time_s, rig_id, params, received_at, session_id)
  SELECT s.student_pk, u.seq, u.trial_id, u.body_sha256, u.level, u.difficulty, u.outcome, u.verdict,
         u.assigned_level, u.block_end, u.started_at, u.ended_at, u.response_time_s, u.rig_id, u.params::json, %(at)s,
         u.session_id
    FROM s, unnest(%(t_seq)s::int[], %(t_trial_id)s::text[], %(t_body)s::text[], %(t_level)s::int[],
                   %(t_difficulty)s::float8[], %(t_outcome)s::text[], %(t_verdict)s::text[], %(t_assigned)s::int[],
                   %(t_block_end)s::bool[], %(t_started)s::timestamptz[], %(t_ended)s::timestamptz[],
                   %(t_response)s::float8[], %(t_rig)s::text[], %(t_params)s::text[],
                   %(t_session)s::text[])
      AS u(seq, trial_id, body_sha256, level, difficulty, outcome, verdict, assigned_level, block_end, started_at,
           ended_at, response_time_s, rig_id, params, session_id)
), d AS (
  INSERT INTO decisions (student_pk, seq, action, level, previous_level, estimate, graduated, trial_count, reason,
                         difficulty, increment, request_id, created_at)
  SELECT s.student_pk, u.seq, u.action, u.level, u.previous_level, u.estimate::json, u.graduated, u.trial_count,
         u.reason, u.difficulty, u.increment, NULL, %(at)s
    FROM s, unnest(%(d_seq)s::int[], %(d_action)s::text[], %(d_level)s::int[], %(d_previous)s::int[],
                   %(d_estimate)s::text[], %(d_graduated)s::bool[], %(d_trial_count)s::int[], %(d_reason)s::text[],
                   %(d_difficulty)s::float8[], %(d_increment)s::float8[])
      AS u(seq, action, level, previous_level, estimate, graduated, trial_count, reason, difficulty, increment)
)
SELECT count(*) FROM s
"""


def append_commit_params(pk: int, version: int, appended: int, trials: Sequence[tuple[NewTrial, str]],
                         block_end: bool, verdicts: Sequence[tuple[str, int]], decisions: Sequence[DecisionRecord],
                         state: dict[str, Any], state_text: str, at: datetime) -> dict[str, Any]:
    last = len(trials) - 1
    return {
        "pk": pk, "expected": version, "expected_appended": appended, "version": version + 1,
        "state": state_text, "level": state["level"], "decision_seq": state["seq"],
        "trial_count": state["trial_count"], "appended": appended + len(trials), "graduated": state["graduated"],
        "at": at,
        "t_seq": [appended + i + 1 for i in range(len(trials))],
        "t_trial_id": [t.trial_id for t, _ in trials], "t_body": [digest for _, digest in trials],
        "t_level": [t.level for t, _ in trials], "t_difficulty": [t.difficulty for t, _ in trials],
        "t_outcome": [t.outcome for t, _ in trials], "t_verdict": [v for v, _ in verdicts],
        "t_assigned": [level for _, level in verdicts],
        "t_block_end": [block_end and i == last for i in range(len(trials))],
        "t_started": [t.started_at for t, _ in trials], "t_ended": [t.ended_at for t, _ in trials],
        "t_response": [t.response_time_s for t, _ in trials], "t_rig": [t.rig_id for t, _ in trials],
        "t_session": [t.session_id for t, _ in trials],
        "t_params": [None if t.params is None else json.dumps(t.params) for t, _ in trials],
        "d_seq": [d.seq for d in decisions], "d_action": [d.action for d in decisions],
        "d_level": [d.level for d in decisions], "d_previous": [d.previous_level for d in decisions],
        "d_estimate": [json.dumps(d.estimate) for d in decisions], "d_graduated": [d.graduated for d in decisions],
        "d_trial_count": [d.trial_count for d in decisions], "d_reason": [d.reason for d in decisions],
        "d_difficulty": [d.difficulty for d in decisions], "d_increment": [d.increment for d in decisions],
    }
