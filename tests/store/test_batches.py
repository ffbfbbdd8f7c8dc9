"""Batched posts on the one-statement write (``Store.append_commit``; on PostgreSQL ``direct.APPEND_COMMIT``, its
rows as JSON documents): idempotent when ids collide mid-batch, all or nothing, every value stored as the
SQLAlchemy write (``append_tx``) stores it. Every test runs on each backend."""

from __future__ import annotations

import random
from datetime import UTC, datetime, timedelta, timezone

import pytest
from sqlalchemy import text

from server.store import Conflict, InvalidInput, NewTrial

from .test_contract import config, count_rows, trial


def batch(prefix: str, ids, rng: random.Random, level: int = 1) -> list[NewTrial]:
    return [trial(f"{prefix}-{i}", level=level, outcome=rng.choice(["success", "failure"])) for i in ids]


def test_a_batch_colliding_mid_way_with_stored_ids_stores_the_rest_in_order_and_acknowledges_them(
        store, teaching, tenant):
    teaching.create_student(tenant, "m1", config(), {})
    rng = random.Random(3)
    first = batch("b", range(1, 11), rng)
    teaching.post_trials(tenant, "m1", first)  # stored with the head cached: the next post skips the read
    second = batch("b", range(11, 16), rng) + first[2:4] + batch("b", range(16, 21), rng)
    posted = teaching.post_trials(tenant, "m1", second)
    assert (posted.accepted, posted.duplicates) == (10, 2)
    assert [(t.trial_id, t.seq) for t in posted.trials] == [
        *((f"b-{i}", i) for i in range(11, 16)), ("b-3", None), ("b-4", None), *((f"b-{i}", i) for i in range(16, 21))]
    assert [t.verdict for t in posted.trials if t.seq is None] == ["duplicate", "duplicate"]
    assert [t.trial_id for t in store.list_trials(tenant, "m1").items] == [f"b-{i}" for i in range(1, 21)]

    again = teaching.post_trials(tenant, "m1", second)
    assert (again.accepted, again.duplicates) == (0, 12) and again.assignment == posted.assignment
    assert count_rows(store, "trials") == 20
    report = teaching.replay(tenant, "m1")
    assert report.ok, report.mismatches


def test_a_stored_id_with_another_body_mid_batch_refuses_the_batch_and_writes_nothing(store, teaching, tenant):
    teaching.create_student(tenant, "m1", config(), {})
    rng = random.Random(4)
    teaching.post_trials(tenant, "m1", batch("b", range(1, 11), rng))
    before = store.get_student(tenant, "m1")
    changed = trial("b-5", outcome="omission")  # b-5 is stored with another outcome
    with pytest.raises(Conflict, match="b-5"):
        teaching.post_trials(tenant, "m1", [*batch("b", range(11, 20), rng), changed, *batch("b", range(20, 30), rng)])
    after = store.get_student(tenant, "m1")
    assert (after.version, after.trial_count) == (before.version, before.trial_count)
    assert count_rows(store, "trials") == 10


def test_a_thousand_trial_batch_the_database_refuses_mid_way_writes_nothing(store, teaching, tenant):
    if store.dialect != "postgresql":
        pytest.skip("SQLite does not enforce a column's length, the refusal this test provokes")
    teaching.create_student(tenant, "m1", config(), {})
    before = store.get_student(tenant, "m1")
    rng = random.Random(5)
    trials = batch("b", range(1000), rng)
    trials[600] = NewTrial(trial_id="b-600", level=1, outcome="success", rig_id="r" * 200)  # rig_id: 128 at most
    with pytest.raises(InvalidInput, match="out of range for the database"):
        teaching.post_trials(tenant, "m1", trials)
    assert count_rows(store, "trials") == 0 and count_rows(store, "decisions") == 1
    assert store.get_student(tenant, "m1").version == before.version

    trials[600] = trial("b-600")
    posted = teaching.post_trials(tenant, "m1", trials)
    assert posted.accepted == 1000 and count_rows(store, "trials") == 1000


def test_every_value_of_a_trial_is_stored_as_the_sqlalchemy_write_stores_it(store, teaching, tenant):
    """The same trials through the one-statement write and through ``append_tx``: the same values, and the same
    stored JSON text (times with other offsets and microseconds, floats that a decimal form could round, text
    that JSON escapes)."""
    zone = timezone(timedelta(hours=5, minutes=30))
    start = datetime(2026, 1, 5, 9, 0, 0, 123457, tzinfo=zone)
    kinds = [
        {},
        {"started_at": start, "ended_at": start + timedelta(seconds=2.5), "response_time_s": 0.1 + 0.2,
         "rig_id": 'rig "3" \\ é', "session_id": "s-1\u2028x",
         "params": {"z": 1e-7, "a": [1, 2.5, None, True], "nested": {"é": "中文 🐭", "big": 1.5e300}}},
        {"started_at": datetime(2026, 1, 5, 9, 0, tzinfo=UTC), "response_time_s": 3.0, "params": {}},
    ]
    for name in ("fast", "durable"):
        teaching.create_student(tenant, name, config(), {})
    sent = [NewTrial(trial_id=f"t{i}", level=1, outcome="success", **kw) for i, kw in enumerate(kinds)]
    teaching.post_trials(tenant, "fast", sent, block_end=True)
    store.write(store.append_tx(tenant, "durable", [(t, t.body_sha256()) for t in sent], True))

    fast, durable = (store.list_trials(tenant, s).items for s in ("fast", "durable"))
    fields = ("trial_id", "session_id", "level", "difficulty", "outcome", "started_at", "ended_at",
              "response_time_s", "rig_id", "params")
    assert [[getattr(t, f) for f in fields] for t in fast] == [[getattr(t, f) for f in fields] for t in durable]
    assert fast[1].started_at == start and fast[1].params == kinds[1]["params"]
    with store.db.read() as conn:
        rows = conn.execute(text(
            "SELECT s.student_id, t.seq, CAST(t.params AS TEXT), t.body_sha256, t.block_end FROM trials t "
            "JOIN students s ON s.id = t.student_pk ORDER BY t.seq, s.student_id")).all()
    by_student = {who: [r[1:] for r in rows if r[0] == who] for who in ("fast", "durable")}
    assert by_student["fast"] == by_student["durable"] and by_student["fast"][-1][-1]  # the block end is the last


def test_a_many_row_insert_processes_each_value_as_a_single_row_would():
    """``Prepared.executemany`` runs a bind processor once for a value repeated from the row before: the rows it
    sends are those row-by-row processing gives, repeated values or not."""
    from sqlalchemy.dialects import postgresql, sqlite

    from server.store.records import Head
    from server.store.statements import Statements
    from server.store.transcript import _trial_rows

    at = datetime(2026, 1, 5, 9, 0, tzinfo=UTC)
    head = Head(pk=1, config_sha256="x", archived=False, version=1, state="{}", judged=0, appended=0, known={})
    sent = [(NewTrial(trial_id=f"t{i}", level=1, outcome="success", params={"i": i % 2} if i % 3 else None,
                      started_at=at + timedelta(seconds=i // 2), response_time_s=0.5 if i % 4 else None), "h")
            for i in range(12)]
    rows = _trial_rows(head, sent, True, [("counted", 1)] * len(sent), at)
    for dialect in (sqlite.dialect(), postgresql.dialect()):
        insert = Statements(dialect, locks_rows=False).insert_trial
        # (by repr: psycopg's Json wrapper, what PostgreSQL's JSON processor makes, compares by identity)
        assert repr(insert._many(rows)) == repr([insert._params(r) for r in rows])
