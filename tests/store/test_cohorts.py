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


def _teach_to_graduation(teaching, tenant, sid: str, extra: int = 0) -> int:
    """Successes at the level assigned, one post each, until graduated, then ``extra`` more: the trials posted."""
    level, graduated, n = teaching.store.get_student(tenant, sid).assignment.level, False, 0
    while not graduated or extra:
        if graduated:
            extra -= 1
        n += 1
        posted = teaching.post_trials(tenant, sid, [NewTrial(trial_id=f"{sid}-{n}", level=level, outcome="success")])
        level, graduated = posted.assignment.level, posted.assignment.graduated
        assert n < 300
    return n


def _replayed(store, s) -> dict:
    from server.teaching.config import stored_config
    from server.teaching.engine import Engine

    trials, stored = store.transcript(s.pk, s.trials)
    return fitting.state_at_finish(Engine(stored_config(s.config)), trials, stored, s)


def test_a_finished_students_belief_is_kept_at_its_finish_and_equals_the_replay_to_it(store, teaching, tenant):
    """The belief a fit reads: at the first graduation (kept from the live step), or at the archive (kept from the
    snapshot); either equals the replay of the transcript to that point. A void before a graduation recomputes it:
    the kept belief no longer names the finish, and the next fit replays and keeps the new one."""
    import json

    cohort(teaching, tenant, refit_every=0)
    teaching.create_cohort_student(tenant, "g", "line", {"seed": 3}, {})
    total = _teach_to_graduation(teaching, tenant, "g", extra=4)  # two decisions after its graduation
    teaching.create_cohort_student(tenant, "r", "line", {"seed": 4}, {})
    teaching.post_trials(tenant, "r", [NewTrial(trial_id="r-1", level=1, outcome="failure")])
    teaching.archive_student(tenant, "r")
    teaching._call(teaching.service.wait_refits)
    finished = {s.student_id: s for s in store.finished_students(tenant, "line")}
    g, r = finished["g"], finished["r"]
    assert (g.how, g.trials < total, r.how, r.trials) == ("graduated", True, "archived", 1)
    assert g.state and r.state  # both kept when they finished
    for s in (g, r):
        assert json.loads(s.state)["teacher"] == _replayed(store, s)["teacher"]

    # Unarchived, taught one more trial, archived again: the finish moves to the second archive.
    teaching.unarchive_student(tenant, "r")
    teaching.post_trials(tenant, "r", [NewTrial(trial_id="r-2", level=1, outcome="success")])
    teaching.archive_student(tenant, "r")
    r2 = next(s for s in store.finished_students(tenant, "line") if s.student_id == "r")
    assert r2.trials == 2 and r2.finished_at > r.finished_at and r2.state
    assert json.loads(r2.state)["teacher"] == _replayed(store, r2)["teacher"]

    # A void after g's graduation leaves its finish be; a void of its first trial recomputes its decisions (it no
    # longer graduates where it did): taught on to a graduation again, that is its finish, kept from the live step.
    teaching.void_trial(tenant, "g", f"g-{total}", "entered twice", None)
    assert next(s for s in store.finished_students(tenant, "line") if s.student_id == "g") == g
    teaching.void_trial(tenant, "g", "g-1", "entered twice", None)
    assert "g" not in {s.student_id for s in store.finished_students(tenant, "line")}
    level = store.get_student(tenant, "g").assignment.level
    for n in range(300):
        posted = teaching.post_trials(tenant, "g", [NewTrial(trial_id=f"g-again-{n}", level=level,
                                                             outcome="success")])
        level = posted.assignment.level
        if posted.assignment.graduated:
            break
    teaching._call(teaching.service.wait_refits)
    g2 = next(s for s in store.finished_students(tenant, "line") if s.student_id == "g")
    assert g2.trials > total and g2.finished_at > g.finished_at and g2.state
    assert json.loads(g2.state)["teacher"] == _replayed(store, g2)["teacher"]

    # The fit on the kept beliefs equals the fit on beliefs replayed from the transcripts (the cache emptied).
    kept = teaching.fit_cohort(tenant, "line", "cli")
    assert {f["student_id"]: (f["finished"], f["trials"]) for f in kept.fit_on} == {
        "g": ("graduated", g2.trials), "r": ("archived", 2)}
    from server.store.statements import FINISHES
    with store.db.write() as conn:
        conn.execute(FINISHES.delete())
    assert {s.state for s in store.finished_students(tenant, "line")} == {""}
    replayed = teaching.fit_cohort(tenant, "line", "cli")
    assert (replayed.prior, replayed.fit_on) == (kept.prior, kept.fit_on)
    assert all(s.state for s in store.finished_students(tenant, "line"))  # kept by that fit
