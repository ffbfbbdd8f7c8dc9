"""Cohorts in the shared storage suite (every backend): migration 0006 over stored students, tenant isolation,
the conditional store of a prior, and the automatic refit: off the trial post's answer, and a failed fit
changes nothing else."""

from __future__ import annotations

import logging

import pytest

from server.service import fitting
from server.store import Conflict, NewTrial, NotFound, Store
from server.store import migrate as migrations
from server.store.migrate import upgrade
from server.teaching.engine import StudentConfig

SHARED = {"curriculum": {"kind": "discrete", "levels": 3}, "teacher": {"name": "pomcp", "params": {
    "particles": 64, "simulations": 50}}, "decide_every": 2, "seed": 0}


def cohort(teaching, tenant, cohort_id: str = "line", refit_every: int = 2) -> None:
    teaching.put_cohort(tenant, cohort_id, StudentConfig.model_validate(SHARED), refit_every, {})


def finish(teaching, store, tenant, sid: str, cohort_id: str = "line") -> None:
    """A student of the cohort that finishes: a few trials, then archived by its trainer."""
    teaching.create_cohort_student(tenant, sid, cohort_id, {"seed": 1}, {})
    teaching.post_trials(tenant, sid, [NewTrial(trial_id=f"{sid}-1", level=1, outcome="success")])
    teaching.archive_student(tenant, sid)


def test_migration_0006_keeps_every_student_outside_any_cohort(db_url):
    """A database at 0005 with a student: after `teachd migrate` it reads back in no cohort, with no prior."""
    from sqlalchemy import text

    store = Store(db_url)
    try:
        upgrade(store.db, "0005")
        with store.db.write() as conn:
            conn.execute(text("INSERT INTO tenants (id, name, created_at) VALUES (1, 'lab', '2026-01-01 00:00:00')"))
            conn.execute(text("INSERT INTO students (id, tenant_id, student_id, config, config_sha256, metadata, "
                              "created_at) VALUES (1, 1, 'old', '{}', 'x', '{}', '2026-01-01 00:00:00')"))
            conn.execute(text("INSERT INTO student_states (student_pk, version, state, level, decision_seq, "
                              "trial_count, appended, graduated, updated_at) VALUES (1, 1, '{}', 1, 0, 0, 0, false, "
                              "'2026-01-01 00:00:00')"))
            conn.execute(text("INSERT INTO decisions (student_pk, seq, action, level, previous_level, estimate, "
                              "graduated, trial_count, created_at) VALUES (1, 0, 'init', 1, 1, '{}', false, 0, "
                              "'2026-01-01 00:00:00')"))
        assert store.migrate() == ("0005", migrations.head_revision())
        record = store.get_student(1, "old")
        assert (record.cohort_id, record.prior_version, record.assignment.seq) == (None, None, 0)
        assert [r.student_id for r in store.list_students(1).items] == ["old"]
        assert store.list_students(1, cohort_id="line").items == [] and store.list_cohorts(1).items == []
    finally:
        store.close()


def test_a_cohort_is_its_tenants_only(store, teaching, tenant):
    cohort(teaching, tenant)
    other = store.ensure_tenant("other")
    with pytest.raises(NotFound, match="PUT /v1/cohorts/line"):
        store.get_cohort(other, "line")
    with pytest.raises(NotFound):
        teaching.create_cohort_student(other, "m1", "line", {"seed": 1}, {})
    assert store.list_cohorts(other).items == [] and [c.cohort_id for c in store.list_cohorts(tenant).items] == [
        "line"]


def test_a_conditional_prior_is_stored_only_on_the_version_it_was_fit_after(store, teaching, tenant):
    cohort(teaching, tenant, refit_every=0)
    prior = {"params": ["eps"], "components": [{"weight": 1.0, "mean": [0.0], "sd": [1.0]}], "broad": 0.2}
    assert store.write(store.insert_prior_tx(tenant, "line", prior, [], "cli", None, True)).version == 1
    assert store.write(store.insert_prior_tx(tenant, "line", prior, [], "cli", None, True)) is None  # 1 is there
    assert store.write(store.insert_prior_tx(tenant, "line", prior, [], "cli", 1, True)).version == 2
    assert store.write(store.insert_prior_tx(tenant, "line", prior, [], "cli")).version == 3  # unconditional
    assert [p.version for p in store.prior_history(tenant, "line")] == [1, 2, 3]
    assert store.current_prior(tenant, "line").version == 3 and store.get_cohort(tenant, "line").prior_version == 3


def test_the_automatic_refit_runs_after_the_answer_and_a_failed_fit_changes_nothing(store, teaching, tenant,
                                                                                   monkeypatch, caplog):
    cohort(teaching, tenant, refit_every=2)
    finish(teaching, store, tenant, "a1")
    finish(teaching, store, tenant, "a2")
    teaching._call(teaching.service.wait_refits)
    assert store.current_prior(tenant, "line").version == 1
    assert sorted(s["student_id"] for s in store.current_prior(tenant, "line").fit_on) == ["a1", "a2"]

    def broken(students):
        raise RuntimeError("the fit broke")
    monkeypatch.setattr(fitting, "fit", broken)
    caplog.set_level(logging.ERROR, logger="server.service.cohorts")
    finish(teaching, store, tenant, "a3")
    teaching.create_cohort_student(tenant, "a4", "line", {"seed": 4}, {})
    posted = teaching.post_trials(tenant, "a4", [NewTrial(trial_id="a4-1", level=1, outcome="success")])
    assert posted.accepted == 1  # the post answers as ever
    teaching.archive_student(tenant, "a4")  # the second newly finished: a refit is due, and fails
    teaching._call(teaching.service.wait_refits)
    assert store.current_prior(tenant, "line").version == 1
    assert any("automatic refit" in r.getMessage() for r in caplog.records)
    assert store.get_student(tenant, "a4").trial_count == 1


def test_an_archived_cohort_refuses_new_students_but_confirms_its_existing_ones(store, teaching, tenant):
    cohort(teaching, tenant)
    record, created = teaching.create_cohort_student(tenant, "m1", "line", {"seed": 1}, {})
    assert created
    teaching.archive_cohort(tenant, "line")
    assert teaching.create_cohort_student(tenant, "m1", "line", {"seed": 1}, {}) == (record, False)
    with pytest.raises(Conflict, match="archived"):
        teaching.create_cohort_student(tenant, "m2", "line", {"seed": 1}, {})
    with pytest.raises(Conflict, match="cohort"):
        teaching.create_student(tenant, "m1", StudentConfig.model_validate({**SHARED, "seed": 1}), {})
