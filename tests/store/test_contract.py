"""The storage contract (``server.store.Store``), one suite on every backend (SQLite, PostgreSQL)."""

from __future__ import annotations

import random
import threading

import pytest
from sqlalchemy import text

from server.store import Conflict, InvalidInput, NewTrial, NotFound, SchemaMismatch, Store
from server.store import migrate as migrations
from server.teaching.engine import StudentConfig

from .helpers import next_trial, student_body, teacher_names


def config(name="adaptive", levels=5, **extra) -> StudentConfig:
    body = student_body(name, levels, **extra)
    body.pop("metadata")
    return StudentConfig.model_validate(body)


def trial(tid, level=1, outcome="success", **kw) -> NewTrial:
    return NewTrial(trial_id=tid, level=level, outcome=outcome, **kw)


def count_rows(store: Store, table: str) -> int:
    with store.db.read() as conn:
        return conn.execute(text(f"SELECT count(*) FROM {table}")).scalar_one()


# -- schema ---------------------------------------------------------------------------
def test_migrated_schema_is_the_models(store):
    from alembic.autogenerate import compare_metadata
    from alembic.runtime.migration import MigrationContext

    from server.store.models import Base

    with store.db.read() as conn:
        diff = compare_metadata(MigrationContext.configure(conn, opts={"compare_type": True}), Base.metadata)
    assert diff == []


def test_refuses_a_database_without_schema_and_says_what_to_run(db_url):
    fresh = Store(db_url)
    try:
        with pytest.raises(SchemaMismatch, match="teachd migrate"):
            fresh.check_schema()
    finally:
        fresh.close()


def test_refuses_an_old_schema_and_says_what_to_run(store, monkeypatch):
    assert store.check_schema() == migrations.head_revision()
    monkeypatch.setattr(migrations, "head_revision", lambda: "9999")  # as if this code were newer
    with pytest.raises(SchemaMismatch, match=r"needs '9999'.*teachd migrate"):
        store.check_schema()


def test_refuses_a_newer_schema(store):
    with store.db.write() as conn:
        conn.execute(text("UPDATE alembic_version SET version_num = 'zzzz'"))
    with pytest.raises(SchemaMismatch, match="newer than this teachd"):
        store.check_schema()


# -- students ---------------------------------------------------------------------------
def test_put_student_creates_then_confirms_and_refuses_another_body(store, teaching, tenant):
    record, created = teaching.create_student(tenant, "m1", config(), {"cage": 3})
    assert created and record.assignment.action == "init" and record.assignment.seq == 0
    again, created = teaching.create_student(tenant, "m1", config(), {"cage": 3})
    assert not created and again.config_sha256 == record.config_sha256 and again.version == record.version
    with pytest.raises(Conflict, match="metadata"):
        teaching.create_student(tenant, "m1", config(), {"cage": 4})
    with pytest.raises(Conflict, match="decide_every"):
        teaching.create_student(tenant, "m1", config(decide_every=5), {"cage": 3})


def test_defaults_are_resolved_so_explicit_and_implicit_bodies_match(store, teaching, tenant):
    teaching.create_student(tenant, "m1", config(), {})
    explicit = StudentConfig.model_validate({
        "curriculum": {"kind": "discrete", "levels": 5}, "decide_every": 3, "count_omission": True, "seed": 7,
        "teacher": {"name": "adaptive", "params": {"graduate_tau": 0.95}},
        "estimator": {"name": "ema", "params": {"discount": 0.8}}})
    _, created = teaching.create_student(tenant, "m1", explicit, {})
    assert not created


def test_bad_teacher_parameters_are_refused_naming_them_and_write_nothing(store, teaching, tenant):
    bad = StudentConfig.model_validate({**config().model_dump(), "teacher": {"name": "adaptive",
                                                                             "params": {"splits": [2, 0, 1]}}})
    with pytest.raises(InvalidInput, match=r"teacher\.params: splits"):
        teaching.create_student(tenant, "m1", bad, {})
    unknown = StudentConfig.model_validate({**config().model_dump(), "teacher": {"name": "nope"}})
    with pytest.raises(InvalidInput, match="unknown teacher"):
        teaching.create_student(tenant, "m1", unknown, {})
    assert count_rows(store, "students") == 0


def test_archive_keeps_data_and_refuses_trials(store, teaching, tenant):
    teaching.create_student(tenant, "m1", config(), {})
    teaching.post_trials(tenant, "m1", [trial("t1")])
    archived = teaching.archive_student(tenant, "m1")
    assert archived.archived_at is not None and archived.trial_count == 1
    assert teaching.archive_student(tenant, "m1").archived_at == archived.archived_at  # idempotent
    with pytest.raises(Conflict, match="archived"):
        teaching.post_trials(tenant, "m1", [trial("t2")])
    assert store.list_trials(tenant, "m1").count == 1
    assert store.list_students(tenant).count == 0
    assert store.list_students(tenant, include_archived=True).count == 1


def test_list_students_pages_by_id(store, teaching, tenant):
    for i in range(7):
        teaching.create_student(tenant, f"s{i}", config(), {})
    first = store.list_students(tenant, limit=3)
    assert [r.student_id for r in first.items] == ["s0", "s1", "s2"] and first.count == 7
    rest = store.list_students(tenant, after=first.next_after, limit=10)
    assert [r.student_id for r in rest.items] == ["s3", "s4", "s5", "s6"] and rest.next_after is None


# -- trials -----------------------------------------------------------------------------
def test_same_batch_three_times_is_stored_once(store, teaching, tenant):
    teaching.create_student(tenant, "m1", config(), {})
    batch = [trial(f"t{i}", response_time_s=0.3 + i, params={"contrast": i / 10}) for i in range(3)]
    results = [teaching.post_trials(tenant, "m1", batch) for _ in range(3)]
    assert [(r.accepted, r.duplicates) for r in results] == [(3, 0), (0, 3), (0, 3)]
    assert results[0].assignment == results[1].assignment == results[2].assignment
    assert count_rows(store, "trials") == 3
    assert store.get_student(tenant, "m1").trial_count == 3
    assert [d.seq for d in store.list_decisions(tenant, "m1").items] == [0, 1]


def test_a_repeated_id_with_another_body_is_refused_and_the_batch_writes_nothing(store, teaching, tenant):
    teaching.create_student(tenant, "m1", config(), {})
    teaching.post_trials(tenant, "m1", [trial("t1")])
    before = store.get_student(tenant, "m1")
    with pytest.raises(Conflict, match="t1"):
        teaching.post_trials(tenant, "m1", [trial("t2"), trial("t1", outcome="failure"), trial("t3")])
    with pytest.raises(Conflict, match="twice in this batch"):
        teaching.post_trials(tenant, "m1", [trial("t4"), trial("t4", outcome="failure")])
    after = store.get_student(tenant, "m1")
    assert after.version == before.version and count_rows(store, "trials") == 1


def test_a_level_outside_the_curriculum_is_refused_and_writes_nothing(store, teaching, tenant):
    teaching.create_student(tenant, "m1", config(levels=5), {})
    with pytest.raises(InvalidInput, match=r"trials\[1\].level: 6 is outside"):
        teaching.post_trials(tenant, "m1", [trial("t1"), trial("t2", level=6)])
    assert count_rows(store, "trials") == 0


def continuous_config(**extra) -> StudentConfig:
    return StudentConfig.model_validate({"curriculum": {"kind": "continuous", "high": 3, "resolution": 0.01,
                                                        "increment": 1},
                                         "teacher": {"name": "adaptive-cont"}, "seed": 5, **extra})


def test_a_continuous_trial_reports_its_difficulty_and_counts_at_its_grid_level(store, teaching, tenant):
    teaching.create_student(tenant, "c1", continuous_config(), {})
    first = teaching.assignment(tenant, "c1")[0]
    assert first.difficulty == 1.0 and first.increment == 1.0 and first.level == 100
    batch = [trial("a", level=None, difficulty=1.0), trial("b", level=100, difficulty=0.996),
             trial("c", level=None, difficulty=1.004, outcome="failure")]
    r = teaching.post_trials(tenant, "c1", batch)
    assert r.counted == 3 and len(r.decisions) == 1
    assert r.decisions[0].difficulty is not None and r.assignment.increment is not None
    stored = store.list_trials(tenant, "c1").items
    assert [(t.level, t.difficulty, t.verdict) for t in stored] == [(100, 1.0, "counted"), (100, 0.996, "counted"),
                                                                    (100, 1.004, "counted")]
    assert teaching.post_trials(tenant, "c1", batch).duplicates == 3  # the difficulty is part of the body's hash
    with pytest.raises(Conflict, match="'a'"):
        teaching.post_trials(tenant, "c1", [trial("a", level=None, difficulty=1.001)])
    assert teaching.replay(tenant, "c1").ok


@pytest.mark.parametrize("bad, message", [
    (trial("x", level=None), r"trials\[1\]: give level or difficulty"),
    (trial("x", level=None, difficulty=3.006), r"trials\[1\].difficulty: 3.006 is outside .*\(0, 3\]"),
    (trial("x", level=None, difficulty=0.004), r"trials\[1\].difficulty: 0.004 is outside"),
    (trial("x", level=None, difficulty=-1e308), r"trials\[1\].difficulty: .* is outside"),
    (trial("x", level=None, difficulty=float("inf")), r"trials\[1\].difficulty: inf is not a finite number"),
    (trial("x", level=99, difficulty=1.0), r"trials\[1\]: level 99 and difficulty 1 \(grid level 100\) disagree"),
    (trial("x", level=301), r"trials\[1\].level: 301 is outside"),
])
def test_an_unusable_difficulty_is_refused_naming_the_trial_and_writes_nothing(store, teaching, tenant, bad, message):
    teaching.create_student(tenant, "c1", continuous_config(), {})
    with pytest.raises(InvalidInput, match=message):
        teaching.post_trials(tenant, "c1", [trial("ok", level=None, difficulty=1.0), bad])
    assert count_rows(store, "trials") == 0 and store.get_student(tenant, "c1").version == 1


def test_a_discrete_student_refuses_a_difficulty(store, teaching, tenant):
    teaching.create_student(tenant, "m1", config(levels=5), {})
    with pytest.raises(InvalidInput, match=r"trials\[0\].difficulty: this student's curriculum is discrete: "
                       "report level"):
        teaching.post_trials(tenant, "m1", [trial("t1", level=1, difficulty=0.5)])
    assert count_rows(store, "trials") == 0


def test_a_level_only_body_hashes_as_before_difficulty_existed():
    from server.store.records import sha256_of

    t = trial("t1", level=2, outcome="failure", response_time_s=0.5, params={"k": 1})
    assert t.body_sha256() == sha256_of({"trial_id": "t1", "level": 2, "outcome": "failure", "started_at": None,
                                         "ended_at": None, "response_time_s": 0.5, "rig_id": None,
                                         "params": {"k": 1}})
    assert trial("t1", level=2, difficulty=0.02).body_sha256() != trial("t1", level=2).body_sha256()


def test_a_body_hashes_as_its_canonical_json_whatever_its_values():
    """``body_sha256`` writes the canonical text itself: it must equal ``canonical_json`` of the body dict, for
    every kind of value a field may hold (500 bodies from a fixed seed)."""
    from datetime import UTC, datetime, timedelta, timezone

    from server.store.records import _iso, sha256_of

    rng = random.Random(11)
    texts = ["a", "", 'q"uote\\back', "tab\tnew\nline\x01", "é ü 中文 🐭", "\u2028", "x" * 300]
    numbers = [0.1, 1e-7, 1.5e300, -0.0, 2.0, 3, 0, 123456789.125]
    zones = [UTC, timezone(timedelta(hours=5, minutes=30)), timezone(timedelta(hours=-8))]

    def maybe(values):
        return rng.choice([None, *values])

    for _ in range(500):
        when = datetime(2026, 1, 5, 9, rng.randrange(60), rng.randrange(60), rng.choice([0, 250_000, 7]),
                        tzinfo=rng.choice(zones))
        params = maybe([{"k": rng.choice(numbers), "é": [rng.choice(texts), None, True],
                         "nested": {"b": 1, "a": rng.choice(texts)}}, {}])
        t = NewTrial(trial_id=rng.choice(texts) or "t", level=rng.choice([1, 7, True]),
                     outcome=rng.choice(["success", "failure"]), started_at=maybe([when]), ended_at=maybe([when]),
                     response_time_s=maybe(numbers), rig_id=maybe(texts), params=params,
                     difficulty=maybe(numbers), session_id=maybe(texts))
        body = {"trial_id": t.trial_id, "level": t.level, "outcome": t.outcome, "started_at": _iso(t.started_at),
                "ended_at": _iso(t.ended_at), "response_time_s": t.response_time_s, "rig_id": t.rig_id,
                "params": t.params}
        body.update({k: v for k, v in (("difficulty", t.difficulty), ("session_id", t.session_id)) if v is not None})
        assert t.body_sha256() == sha256_of(body), body
    with pytest.raises(ValueError):  # as canonical_json: no NaN
        trial("t", response_time_s=float("nan")).body_sha256()


def test_a_trials_session_is_stored_on_both_write_paths_and_exported_with_its_place_in_it(store, teaching, tenant):
    teaching.create_student(tenant, "m1", config(), {})
    teaching.post_trials(tenant, "m1", [trial("a", session_id="d1"), trial("b", session_id="d2"), trial("c")])
    late = trial("d", session_id="d1")  # stored before the teacher judges it (the durable-first path)
    store.write(store.append_tx(tenant, "m1", [(late, late.body_sha256())], False))
    assert [t.session_id for t in store.list_trials(tenant, "m1").items] == ["d1", "d2", None, "d1"]
    assert late.body_sha256() != trial("d").body_sha256()  # the session is part of the body

    rows = [r for page in store.export_pages(tenant, "m1", page=1) for r in page]  # a page a row
    assert [(r.trial_id, r.session_id, r.trial_index, r.student_id) for r in rows] == [
        ("a", "d1", 1, "m1"), ("b", "d2", 1, "m1"), ("c", None, 1, "m1"), ("d", "d1", 2, "m1")]
    assert rows[-1].verdict is None and rows[0].verdict == "counted"
    assert [r.trial_index for page in store.export_pages(tenant, "m1", after=3) for r in page] == [2]
    everyone = [r for page in store.export_pages(tenant, page=2) for r in page]
    assert [r.cursor for r in everyone] == [r.cursor for r in rows] and sorted(r.cursor for r in rows) == [
        r.cursor for r in rows]
    other = store.ensure_tenant("other")
    assert [r for page in store.export_pages(other) for r in page] == []
    with pytest.raises(NotFound):
        store.export_pages(other, "m1")

    summaries = store.session_summaries(tenant, "m1")
    assert [(s.session_id, s.trials, s.first_seq, s.last_seq) for s in summaries] == [
        ("d1", 2, 1, 4), ("d2", 1, 2, 2), (None, 1, 3, 3)]


def test_engine_rules_block_counting_and_off_level(store, teaching, tenant):
    teaching.create_student(tenant, "m1", config(count_omission=False), {})
    r = teaching.post_trials(tenant, "m1", [trial("a"), trial("b", level=3), trial("c", outcome="omission"),
                                         trial("d", outcome="abort"), trial("e"), trial("f", outcome="failure")])
    assert r.accepted == 6 and r.counted == 3 and len(r.decisions) == 1 and r.decisions[0].trial_count == 6
    verdicts = [t.verdict for t in store.list_trials(tenant, "m1").items]
    assert verdicts == ["counted", "off_level", "not_counted", "not_counted", "counted", "counted"]


def test_override_is_a_decision_applied_once_per_id(store, teaching, tenant):
    teaching.create_student(tenant, "m1", config(), {})
    teaching.post_trials(tenant, "m1", [trial("a"), trial("b")])
    a = teaching.override(tenant, "m1", 4, "trainer moved it", request_id="o-1")
    assert (a.level, a.action, a.reason, a.previous_level) == (4, "override", "trainer moved it", 1)
    assert teaching.override(tenant, "m1", 4, "trainer moved it", request_id="o-1").seq == a.seq
    r = teaching.post_trials(tenant, "m1", [trial("c", level=4), trial("d", level=4), trial("e", level=4)])
    assert r.counted == 3 and len(r.decisions) == 1  # the pending a, b on level 1 were dropped
    with pytest.raises(InvalidInput, match="outside"):
        teaching.override(tenant, "m1", 9, "too far")
    assert teaching.replay(tenant, "m1").ok


def test_pages_of_trials_and_decisions_are_oldest_first(store, teaching, tenant):
    teaching.create_student(tenant, "m1", config(decide_every=1), {})
    teaching.post_trials(tenant, "m1", [trial(f"t{i}", level=1, outcome="failure") for i in range(25)])
    page = store.list_trials(tenant, "m1", after=0, limit=10)
    assert [t.seq for t in page.items] == list(range(1, 11)) and page.next_after == 10 and page.count == 25
    last = store.list_trials(tenant, "m1", after=20, limit=10)
    assert [t.seq for t in last.items] == list(range(21, 26)) and last.next_after is None
    decisions = store.list_decisions(tenant, "m1", limit=5)
    assert [d.seq for d in decisions.items] == [0, 1, 2, 3, 4] and decisions.count == 26


# -- concurrency ---------------------------------------------------------------------------
def test_concurrent_writers_for_one_student_lose_nothing_and_match_a_replay(store, teaching, tenant):
    teaching.create_student(tenant, "m1", config(), {})
    errors = []

    def poster(w):
        try:
            for i in range(10):
                teaching.post_trials(tenant, "m1", [trial(f"w{w}-{i}-{j}", outcome="success" if (w + i + j) % 3 else
                                                       "failure") for j in range(2)])
        except Exception as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    threads = [threading.Thread(target=poster, args=(w,)) for w in range(16)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    assert store.get_student(tenant, "m1").trial_count == 320 == count_rows(store, "trials")
    report = teaching.replay(tenant, "m1")
    assert report.ok, report.mismatches
    seqs = [t.seq for t in store.list_trials(tenant, "m1", limit=1000).items]
    assert seqs == list(range(1, 321))


# -- tenants and keys -------------------------------------------------------------------------
def test_another_tenant_sees_nothing(store, teaching, tenant):
    other = store.ensure_tenant("elsewhere")
    teaching.create_student(tenant, "m1", config(), {})
    for call in (lambda: store.get_student(other, "m1"), lambda: teaching.post_trials(other, "m1", [trial("x")]),
                 lambda: teaching.override(other, "m1", 2, "no"), lambda: store.list_trials(other, "m1"),
                 lambda: store.list_decisions(other, "m1"), lambda: teaching.archive_student(other, "m1")):
        with pytest.raises(NotFound):
            call()
    assert store.list_students(other).count == 0
    _, created = teaching.create_student(other, "m1", config(), {})  # ids are per tenant
    assert created


def test_keys_are_stored_hashed_and_can_be_revoked(store):
    created = store.create_key("lab", "rig 3")
    secret = created.key.split("_", 2)[2]
    with store.db.read() as conn:
        stored = [tuple(r) for r in conn.execute(text("SELECT * FROM api_keys"))]
    assert secret not in repr(stored)
    principal = store.authenticate(created.key)
    assert principal.tenant == "lab" and principal.key_id == created.info.key_id
    assert store.authenticate(created.key[:-1] + ("A" if created.key[-1] != "A" else "B")) is None
    assert store.authenticate("garbage") is None
    store.revoke_key(created.info.key_id)
    assert store.authenticate(created.key) is None
    assert store.list_keys("lab")[0].revoked_at is not None


# -- replay -----------------------------------------------------------------------------------
@pytest.mark.parametrize("name", teacher_names())
def test_replay_equals_the_snapshot_for_every_teacher(store, teaching, tenant, name):
    body = student_body(name)
    metadata = body.pop("metadata")
    teaching.create_student(tenant, "s", StudentConfig.model_validate(body), metadata)
    n_levels = store.get_student(tenant, "s").assignment.level  # touch the read path
    rng = random.Random(name)
    levels = 50 if body["curriculum"]["kind"] == "continuous" else 5
    for i in range(40):
        assigned = teaching.assignment(tenant, "s")[0].level
        teaching.post_trials(tenant, "s", [NewTrial(**next_trial(rng, "t", i, assigned, levels))],
                          block_end=i % 11 == 4)  # some find outcomes pending and decide early
        if i == 20:
            teaching.override(tenant, "s", 2, "trainer")
    report = teaching.replay(tenant, "s")
    assert report.ok, report.mismatches
    assert report.trials == 40 and n_levels >= 1


def test_replay_detects_and_rebuilds_a_damaged_snapshot(store, teaching, tenant):
    teaching.create_student(tenant, "m1", config(), {})
    teaching.post_trials(tenant, "m1", [trial(f"t{i}") for i in range(5)])
    with store.db.write() as conn:
        conn.execute(text("UPDATE student_states SET state = replace(state, '\"pending\":[1,1]', '\"pending\":[0]')"))
    report = teaching.replay(tenant, "m1")
    assert any(m.startswith("snapshot") for m in report.mismatches)
    rebuilt = teaching.replay(tenant, "m1", rebuild=True)
    assert rebuilt.rebuilt and teaching.replay(tenant, "m1").ok
