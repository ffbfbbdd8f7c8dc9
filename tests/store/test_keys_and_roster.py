"""The store's key scopes, dashboard sessions and reads over many students, on every backend."""

from __future__ import annotations

from datetime import UTC, datetime

import pytest

from server.store import InvalidInput, NewTrial
from server.store import keys as keyring
from server.store.roster import STUCK_DECISIONS

from .test_contract import config


def test_a_key_carries_its_scope(store):
    made = {scope: store.create_key("lab", scope, scope) for scope in ("read", "write", "admin")}
    for scope, created in made.items():
        assert store.authenticate(created.key).scope == scope
    assert store.create_key("lab").info.scope == "admin"  # the default: what keys could always do
    assert {k.key_id: k.scope for k in store.list_keys("lab")}[made["read"].info.key_id] == "read"
    with pytest.raises(InvalidInput, match="read, write, admin"):
        store.create_key("lab", "x", "owner")


def test_a_session_stands_for_its_key_until_it_expires_or_the_key_is_revoked(store):
    created = store.create_key("lab", "trainer", "write")
    token, principal = store.open_session(created.key, 3600)
    assert created.key not in token and created.info.key_id in token
    assert store.authenticate_session(token) == principal and principal.scope == "write"
    key_id, expires, mac = keyring.parse_session(token)
    assert store.authenticate_session(f"tds_{key_id}_{expires + 1}_{mac}") is None  # a later expiry: forged
    assert store.authenticate_session(f"tds_{key_id}_{expires}_{'0' * 64}") is None
    assert store.authenticate_session(token.replace("tds_", "tdk_")) is None
    assert store.authenticate(token) is None  # a session is not a key
    row = store._key_row(key_id)
    past = int(datetime.now(UTC).timestamp()) - 1
    assert store.authenticate_session(keyring.new_session(key_id, row.secret_sha256, past)) is None  # expired
    store.revoke_key(key_id)
    assert store.authenticate_session(token) is None
    assert store.open_session(created.key, 3600) is None
    assert store.open_session("tdk_000000000000_nope", 3600) is None


def test_the_roster_reads_one_tenants_students_with_their_last_trial_and_progress(store, teaching, tenant):
    other = store.ensure_tenant("other lab")
    teaching.create_student(tenant, "m1", config("incremental", decide_every=1), {"cohort": "A"})
    teaching.create_student(tenant, "m2", config("adaptive"), {})
    teaching.create_student(other, "o1", config(), {})
    ended = datetime(2026, 3, 1, 10, 0, 4, tzinfo=UTC)
    for i in range(STUCK_DECISIONS + 2):  # failures at level 1: never higher, so stuck
        teaching.post_trials(tenant, "m1", [NewTrial(trial_id=f"t{i}", level=1, outcome="failure",
                                                     ended_at=ended)], False)
    rows = {r.student_id: r for r in store.roster(tenant)}
    assert sorted(rows) == ["m1", "m2"]
    m1, m2 = rows["m1"], rows["m2"]
    assert (m1.teacher, m1.levels, m1.trials, m1.decisions, m1.metadata) == ("incremental", 5, 12, 13, {"cohort": "A"})
    assert m1.last_trial_at == ended and m1.level_before == 1 and m1.level == 1
    assert (m2.trials, m2.last_trial_at, m2.level_before) == (0, None, None)
    histories = store.histories(tenant, [m1.pk, m2.pk, store.roster(other)[0].pk])
    assert set(histories) == {m1.pk, m2.pk}  # another tenant's student is never read
    assert histories[m2.pk].trials == [] and [d[1] for d in histories[m2.pk].decisions] == ["init"]
    assert [t[0] for t in histories[m1.pk].trials] == list(range(1, 13))
    assert histories[m1.pk].decisions[0][1] == "init"
    before = store.activity(tenant)
    assert before[:2] == (2, 12)
    assert {t[5] for t in histories[m1.pk].trials} == {None}  # sent without a session
    teaching.post_trials(tenant, "m2", [NewTrial(trial_id="x", level=1, outcome="success", session_id="d1")], False)
    assert store.activity(tenant) != before
    assert [(t[0], t[5]) for t in store.histories(tenant, [m2.pk])[m2.pk].trials] == [(1, "d1")]
    assert store.activity(other)[:2] == (1, 0)
