"""Many students, fast: clones of one student made by SQL (benchmarks only).

Creating 10^5 students through ``PUT /v1/students/{id}`` takes 12 minutes on SQLite and half an hour on
PostgreSQL on a 2-core machine; what a benchmark of "cost flat with 10^5 students in the database" needs is
the rows, not the requests. ``clone_students`` copies a template student (its ``students`` row, its
snapshot and its first decision) ``count`` times in a few statements, with the ids ``{prefix}{n}``. The
clones are what PUT would have made for the same body, except for their id (their config and seed are the
template's).
"""

from __future__ import annotations

from sqlalchemy import create_engine, text

from server.store.models import TABLES

_CHUNK = 20_000


def _columns(table: str, *without: str) -> list[str]:
    return [c.name for c in TABLES[table].columns if c.name not in without]


def clone_students(db_url: str, template: str, prefix: str, count: int) -> None:
    """``count`` copies of student ``template`` (ids ``{prefix}0``..), in chunks of ``_CHUNK``; ``prefix``
    must not contain LIKE's wildcards (``_``, ``%``)."""
    if "_" in prefix or "%" in prefix:
        raise ValueError(f"prefix {prefix!r}: no _ or % (LIKE wildcards)")
    engine = create_engine(db_url.replace("postgresql://", "postgresql+psycopg://", 1)
                           if db_url.startswith("postgresql://") else db_url)
    pg = engine.dialect.name == "postgresql"
    student = _columns("students", "id", "student_id")
    state = _columns("student_states", "student_pk")
    decision = _columns("decisions", "id", "student_pk")
    series = ("SELECT generate_series(:lo, :hi - 1) AS n" if pg else
              "WITH RECURSIVE s(n) AS (SELECT :lo UNION ALL SELECT n + 1 FROM s WHERE n + 1 < :hi) SELECT n FROM s")
    concat = "CAST(n AS TEXT)"
    try:
        with engine.begin() as conn:
            pk = conn.execute(text("SELECT id FROM students WHERE student_id = :t"), {"t": template}).scalar_one()
            for lo in range(0, count, _CHUNK):
                hi = min(count, lo + _CHUNK)
                names = {"lo": lo, "hi": hi, "pk": pk, "prefix": prefix, "like": f"{prefix}%"}
                cols = ", ".join(student)
                conn.execute(text(
                    f"INSERT INTO students (student_id, {cols}) SELECT :prefix || {concat}, "
                    f"{', '.join('t.' + c for c in student)} FROM ({series}) AS g, students t "
                    "WHERE t.id = :pk"), names)
                # The clones still without a row: NOT EXISTS (an anti-join), where NOT IN over a subquery was
                # rechecked row by row on PostgreSQL once the subquery outgrew work_mem (at 10^5 clones, minutes).
                def without(table: str) -> str:
                    return (f"s.student_id LIKE :like AND NOT EXISTS (SELECT 1 FROM {table} x "
                            "WHERE x.student_pk = s.id)")
                conn.execute(text(
                    f"INSERT INTO student_states (student_pk, {', '.join(state)}) SELECT s.id, "
                    f"{', '.join('t.' + c for c in state)} FROM students s, student_states t "
                    f"WHERE t.student_pk = :pk AND {without('student_states')}"), names)
                conn.execute(text(
                    f"INSERT INTO decisions (student_pk, {', '.join(decision)}) SELECT s.id, "
                    f"{', '.join('t.' + c for c in decision)} FROM students s, decisions t "
                    f"WHERE t.student_pk = :pk AND t.seq = 0 AND {without('decisions')}"), names)
    finally:
        engine.dispose()
