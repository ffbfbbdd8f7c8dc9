"""Which assignment each of a rig's trials ran under: the spool's memory of the assignments it was given.

A trial record says the level it ran at; the daemon wants the ``seq`` of the
assignment it ran under (``assignment_seq``: the engine's rule 7). The spool
keeps the subject's newest assignments (``remember``, as the daemon returns
them) and, with ``--local-engine``, the decisions of the rig's own engine
during an outage; ``stamped`` gives a record, as it is spooled, the assignment
in force for it then.
"""

from __future__ import annotations

import sqlite3
from typing import Any

from .records import RigTrial

#: How many of a subject's newest assignments the spool keeps, to say which one each trial ran under.
KEEP_ASSIGNMENTS = 16


def stamped(db: sqlite3.Connection, trial: RigTrial) -> dict[str, Any]:
    """The trial's body with the ``assignment_seq`` it ran under: given by the rig, or the newest assignment the
    daemon returned for the subject at the trial's level (or difficulty), as it stood when the trial was
    recorded, or the decision in force of the rig's own engine (``local``); the body as it is when none matches
    (the daemon then judges it against the assignment in force)."""
    body = trial.body
    if body.get("assignment_seq") is not None:
        return body
    local = db.execute("SELECT seq, level, difficulty FROM local_assignments WHERE subject_id = ? ORDER BY seq DESC "
                       "LIMIT 1", (trial.subject_id,)).fetchone()
    if local is not None and _names(local[1], local[2], body):  # the rig's own engine's assignment, in force
        return {**body, "assignment_seq": local[0], "assignment_local": True}
    if body.get("level") is not None:
        row = db.execute("SELECT seq FROM assignments WHERE subject_id = ? AND level = ? ORDER BY seq DESC "
                         "LIMIT 1", (trial.subject_id, body["level"])).fetchone()
    elif body.get("difficulty") is not None:
        row = db.execute("SELECT seq FROM assignments WHERE subject_id = ? AND abs(difficulty - ?) < 1e-9 "
                         "ORDER BY seq DESC LIMIT 1", (trial.subject_id, body["difficulty"])).fetchone()
    else:
        row = None
    return body if row is None else {**body, "assignment_seq": row[0]}


def _names(level: int, difficulty: float | None, body: dict[str, Any]) -> bool:
    if body.get("level") is not None:
        return body["level"] == level
    return (difficulty is not None and body.get("difficulty") is not None
            and abs(body["difficulty"] - difficulty) < 1e-9)


def remember(db: sqlite3.Connection, subject_id: str, assignment: dict[str, Any]) -> None:
    """An assignment the daemon returned: kept among the subject's newest ``KEEP_ASSIGNMENTS``."""
    if assignment.get("seq") is None or assignment.get("level") is None:
        return
    db.execute("INSERT OR IGNORE INTO assignments VALUES (?, ?, ?, ?)",
               (subject_id, assignment["seq"], assignment["level"], assignment.get("difficulty")))
    db.execute("DELETE FROM assignments WHERE subject_id = ? AND seq < (SELECT MIN(seq) FROM (SELECT seq "
               "FROM assignments WHERE subject_id = ? ORDER BY seq DESC LIMIT ?))",
               (subject_id, subject_id, KEEP_ASSIGNMENTS))
