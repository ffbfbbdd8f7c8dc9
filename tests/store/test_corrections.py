"""Corrections through the use cases, on every backend: a void recomputes what followed the trial by replay and
keeps the old decisions, superseded; unarchiving undoes an archive."""

from __future__ import annotations

import json
import random

import pytest

from server.store import Conflict, InvalidInput, NewTrial, NotFound, Step, VoidBasis
from server.teaching.engine import Engine, Override, TrialObservation, resolve_config

from .helpers import next_trial
from .test_contract import config, count_rows

FIELDS = ("seq", "action", "level", "previous_level", "estimate", "graduated", "trial_count", "reason",
          "difficulty", "increment")


def engine_fields(decisions) -> list[tuple]:
    return [tuple(getattr(d, f) for f in FIELDS) for d in decisions]


class Transcript:
    """A student driven trial by trial at its assignment, with what the engine's replay needs kept client-side
    (the trials, the overrides and block ends at their positions): the expected decisions come from here, never
    from the store."""

    def __init__(self, teaching, tenant, sid, cfg, seed=3):
        self.teaching, self.tenant, self.sid, self.cfg = teaching, tenant, sid, cfg
        self.rng = random.Random(seed)
        self.trials: list[NewTrial] = []
        self.overrides: list[Override] = []
        self.block_ends: list[int] = []
        teaching.create_student(tenant, sid, cfg, {})
        self.level = teaching.assignment(tenant, sid)[0].level

    def post(self, n: int, block_end_every: int = 0, override_at: int | None = None) -> None:
        for _ in range(n):
            t = NewTrial(**next_trial(self.rng, self.sid, len(self.trials), self.level, 5))
            self.trials.append(t)
            end = bool(block_end_every) and len(self.trials) % block_end_every == 0
            self.level = self.teaching.post_trials(self.tenant, self.sid, [t], block_end=end).assignment.level
            if end:
                self.block_ends.append(len(self.trials))
            if override_at == len(self.trials):
                self.level = self.teaching.override(self.tenant, self.sid, 2, "trainer").level
                self.overrides.append(Override(len(self.trials), 2, "trainer"))

    def expected(self, voided: set[str]):
        engine = Engine(resolve_config(self.cfg))
        obs = [TrialObservation(t.level, t.outcome, voided=t.trial_id in voided) for t in self.trials]
        return engine.replay(obs, self.overrides, self.block_ends)


def snapshot(store, tenant, sid) -> dict:
    with store.db.read() as conn:
        pk = store.require(conn, tenant, sid).id
    return json.loads(store.head_of(pk).state)


@pytest.mark.parametrize("teacher", ["adaptive", "incremental-particle"])
def test_a_void_stores_the_replay_of_the_corrected_transcript_and_keeps_the_old_decisions(
        store, teaching, tenant, teacher):
    cfg = config(teacher, 5)
    s = Transcript(teaching, tenant, "m1", cfg)
    s.post(40, block_end_every=7, override_at=25)
    before = store.list_decisions(tenant, "m1", limit=1000).items
    victim = s.trials[10]
    assert not teaching.replay(tenant, "m1").mismatches

    voided, assignment, pending = teaching.void_trial(tenant, "m1", victim.trial_id, "entered twice", "alice")

    decisions, verdicts, state = s.expected({victim.trial_id})
    stored = store.list_decisions(tenant, "m1", limit=1000).items
    assert engine_fields(stored) == engine_fields(decisions)
    assert snapshot(store, tenant, "m1") == state
    assert (assignment.seq, assignment.level, pending) == (decisions[-1].seq, decisions[-1].level, False)
    # The answer: the decisions after the trial, old and new; those before it untouched.
    first = next(i for i, (old, new) in enumerate(zip(engine_fields(before), engine_fields(decisions),
                                                       strict=False)) if old != new)
    assert all(d.trial_count >= 11 for d in before[first:])
    assert 0 < first < len(before) and voided.superseded and voided.decisions
    assert engine_fields(voided.decisions) == engine_fields(decisions[first:])
    assert engine_fields(voided.superseded) == engine_fields(before[first:])
    assert [d.created_at for d in stored[:first]] == [d.created_at for d in before[:first]]
    assert all(d.superseded_by == victim.trial_id and d.superseded_at == voided.voided_at for d in voided.superseded)
    assert all(d.recomputed_by == victim.trial_id and d.superseded_at is None for d in voided.decisions)
    # Nothing deleted: every decision ever stored is listed with ?superseded, the superseded ones marked.
    history = store.list_decisions(tenant, "m1", limit=1000, superseded=True)
    assert history.count == len(before) + len(voided.decisions) == len(history.items)
    assert sum(d.superseded_at is not None for d in history.items) == len(before) - first
    # The trial stays in place, marked; every trial's verdict is the replay's.
    trials = store.list_trials(tenant, "m1", limit=1000).items
    assert len(trials) == 40 and trials[10].trial_id == victim.trial_id
    assert (trials[10].verdict, trials[10].void_reason, trials[10].voided_by) == ("voided", "entered twice", "alice")
    assert trials[10].voided_at == voided.voided_at
    assert [(t.verdict, t.assigned_level) for t in trials] == [(v.verdict, v.assigned_level) for v in verdicts]
    assert teaching.replay(tenant, "m1").ok
    # The teacher goes on from the corrected state, as a replay of the whole transcript would.
    s.post(9)
    decisions, _, state = s.expected({victim.trial_id})
    assert engine_fields(store.list_decisions(tenant, "m1", limit=1000).items) == engine_fields(decisions)
    assert snapshot(store, tenant, "m1") == state


def test_a_void_counts_as_if_the_trial_had_never_counted(store, teaching, tenant):
    """A voided trial keeps its place but adds nothing: the decisions are those of the transcript without it,
    one trial later (a deterministic teacher, no overrides)."""
    s = Transcript(teaching, tenant, "m1", config("adaptive", 5))
    s.post(30)
    counted = [i for i, t in enumerate(store.list_trials(tenant, "m1").items) if t.verdict == "counted"]
    victim = s.trials[counted[3]]
    teaching.void_trial(tenant, "m1", victim.trial_id, "wrong animal", None)
    without = [TrialObservation(t.level, t.outcome) for t in s.trials if t is not victim]
    decisions, _, _ = Engine(resolve_config(s.cfg)).replay(without)
    stored = store.list_decisions(tenant, "m1").items
    at = counted[3] + 1

    def shifted(d):  # a decision after the voided trial was made one trial later in the transcript
        return (d.action, d.level, d.estimate, d.trial_count + (d.trial_count >= at))
    assert [(d.action, d.level, d.estimate, d.trial_count) for d in stored] == [shifted(d) for d in decisions]


def test_a_void_is_idempotent_and_refuses_what_it_cannot_do_writing_nothing(store, teaching, tenant):
    s = Transcript(teaching, tenant, "m1", config("adaptive", 5))
    s.post(12)
    tid = s.trials[2].trial_id
    first = teaching.void_trial(tenant, "m1", tid, "mistyped", "bob")
    rows = count_rows(store, "decisions")
    again = teaching.void_trial(tenant, "m1", tid, "mistyped", "someone else")
    assert again == first and count_rows(store, "decisions") == rows
    with pytest.raises(Conflict, match="voided already") as refused:
        teaching.void_trial(tenant, "m1", tid, "another reason", None)
    assert refused.value.code == "already-voided"
    with pytest.raises(NotFound, match="no trial 'nope'"):
        teaching.void_trial(tenant, "m1", "nope", "mistyped", None)
    with pytest.raises(NotFound):
        teaching.void_trial(tenant, "ghost", tid, "mistyped", None)
    with pytest.raises(InvalidInput, match="reason"):
        teaching.void_trial(tenant, "m1", s.trials[3].trial_id, "  ", None)
    other = store.ensure_tenant("other-lab")
    with pytest.raises(NotFound):
        teaching.void_trial(other, "m1", s.trials[3].trial_id, "mistyped", None)
    teaching.archive_student(tenant, "m1")
    with pytest.raises(Conflict, match="archived") as refused:
        teaching.void_trial(tenant, "m1", s.trials[3].trial_id, "mistyped", None)
    assert refused.value.code == "archived"
    assert count_rows(store, "decisions") == rows
    assert [t.voided_at is not None for t in store.list_trials(tenant, "m1").items].count(True) == 1


def test_trials_awaiting_the_teacher_at_a_void_are_judged_from_the_corrected_state(store, teaching, tenant):
    s = Transcript(teaching, tenant, "m1", config("adaptive", 5))
    s.post(10)
    late = [NewTrial(**next_trial(s.rng, "late", i, s.level, 5)) for i in range(4)]
    store.write(store.append_tx(tenant, "m1", [(t, t.body_sha256()) for t in late], False))  # durable, unjudged
    s.trials.extend(late)
    teaching.void_trial(tenant, "m1", s.trials[1].trial_id, "mistyped", None)
    decisions, verdicts, state = s.expected({s.trials[1].trial_id})
    assert engine_fields(store.list_decisions(tenant, "m1").items) == engine_fields(decisions)
    assert [t.verdict for t in store.list_trials(tenant, "m1").items] == [v.verdict for v in verdicts]
    assert snapshot(store, tenant, "m1") == state


def _stale_void(store, tenant, s, tid):
    """A void's replay computed at the head as it is now, to be written later (``Store.void_tx``)."""
    with store.db.read() as conn:
        pk = store.require(conn, tenant, s.sid).id
    head = store.head_of(pk)
    seq = next(t.seq for t in store.list_trials(tenant, s.sid, limit=1000).items if t.trial_id == tid)
    decisions, verdicts, state = s.expected({tid})
    stored = store.list_decisions(tenant, s.sid, limit=1000).items
    first = next(i for i, (a, b) in enumerate(zip(engine_fields(stored), engine_fields(decisions), strict=False))
                 if a != b)
    step = Step([(v.verdict, v.assigned_level) for v in verdicts[seq - 1:]], decisions[first:], state)
    basis = VoidBasis(seq=seq, voided=frozenset(), decision_seq=json.loads(head.state)["seq"])
    return head, basis, step


def test_a_void_written_after_more_trials_hands_them_back_to_the_teacher(store, teaching, tenant):
    """The replay of a void holds for the trials judged when it was read: trials posted and judged before it is
    written go back to the teacher, who judges them from the corrected state; the end is a serial replay."""
    s = Transcript(teaching, tenant, "m1", config("adaptive", 5))
    s.post(15)
    tid = s.trials[2].trial_id
    head, basis, step = _stale_void(store, tenant, s, tid)
    s.post(12)  # judged from the uncorrected state, with their decisions
    voided = store.write(store.void_tx(tenant, "m1", head, basis, tid, "late", None, step))
    assert voided is not None
    assert [t.verdict for t in store.list_trials(tenant, "m1", after=15).items] == [None] * 12
    assert teaching.assignment(tenant, "m1", 10)[1] is False  # judged again, from the corrected state
    decisions, verdicts, state = s.expected({tid})
    assert engine_fields(store.list_decisions(tenant, "m1", limit=1000).items) == engine_fields(decisions)
    assert [t.verdict for t in store.list_trials(tenant, "m1", limit=1000).items] == [v.verdict for v in verdicts]
    assert snapshot(store, tenant, "m1") == state
    assert teaching.replay(tenant, "m1").ok


@pytest.mark.parametrize("meanwhile", ["override", "void"])
def test_a_void_written_after_an_override_or_another_void_writes_nothing(store, teaching, tenant, meanwhile):
    s = Transcript(teaching, tenant, "m1", config("adaptive", 5))
    s.post(15)
    head, basis, step = _stale_void(store, tenant, s, s.trials[2].trial_id)
    if meanwhile == "override":
        teaching.override(tenant, "m1", 3, "trainer")
    else:
        teaching.void_trial(tenant, "m1", s.trials[9].trial_id, "other", None)
    rows = count_rows(store, "decisions")
    assert store.write(store.void_tx(tenant, "m1", head, basis, s.trials[2].trial_id, "late", None, step)) is None
    assert count_rows(store, "decisions") == rows
    assert store.list_trials(tenant, "m1").items[2].voided_at is None


def test_voids_compose_and_a_void_of_a_recomputed_stretch_supersedes_it_again(store, teaching, tenant):
    s = Transcript(teaching, tenant, "m1", config("adaptive", 5))
    s.post(30, block_end_every=5)
    a, b = s.trials[20].trial_id, s.trials[4].trial_id
    teaching.void_trial(tenant, "m1", a, "first", None)
    second, _, _ = teaching.void_trial(tenant, "m1", b, "second", None)
    assert any(d.recomputed_by == a for d in second.superseded)  # the first void's decisions, superseded in turn
    decisions, _, state = s.expected({a, b})
    assert engine_fields(store.list_decisions(tenant, "m1").items) == engine_fields(decisions)
    assert snapshot(store, tenant, "m1") == state
    assert teaching.replay(tenant, "m1").ok


def test_a_void_that_changes_nothing_supersedes_nothing(store, teaching, tenant):
    s = Transcript(teaching, tenant, "m1", config("adaptive", 5))
    s.post(6)
    off = NewTrial(trial_id="off", level=4 if s.level != 4 else 3, outcome="failure")  # off level: never counted
    teaching.post_trials(tenant, "m1", [off])
    s.trials.append(off)
    s.post(9)
    before = store.list_decisions(tenant, "m1").items
    voided, _, _ = teaching.void_trial(tenant, "m1", "off", "wrong rig", None)
    assert (voided.superseded, voided.decisions) == ([], [])
    assert store.list_decisions(tenant, "m1").items == before
    assert store.list_trials(tenant, "m1", after=6, limit=1).items[0].verdict == "voided"
    assert teaching.replay(tenant, "m1").ok


def test_unarchive_undoes_an_archive_and_keeps_its_audit(store, teaching, tenant):
    s = Transcript(teaching, tenant, "m1", config("adaptive", 5))
    s.post(3)
    archived = teaching.archive_student(tenant, "m1")
    assert archived.archived_at is not None and archived.last_archived_at == archived.archived_at
    with pytest.raises(Conflict):
        s.post(1)
    s.trials.pop()  # refused: not in the transcript
    back = teaching.unarchive_student(tenant, "m1")
    assert back.archived_at is None and back.last_archived_at == archived.archived_at
    assert back.unarchived_at is not None and back.unarchived_at >= archived.archived_at
    assert back.version > archived.version
    assert teaching.unarchive_student(tenant, "m1") == back  # idempotent
    s.post(4)
    assert store.get_student(tenant, "m1").trial_count == 7
    with pytest.raises(NotFound):
        teaching.unarchive_student(tenant, "ghost")
    assert teaching.replay(tenant, "m1").ok


def test_migration_0004_keeps_every_row_and_records_the_last_archive(db_url):
    """A database at 0002 with an archived student, trials and decisions: after `teachd migrate` every row reads
    back, nothing is voided or superseded, and the archive's time is the last archived."""
    from sqlalchemy import text

    from server.store import Store
    from server.store.migrate import upgrade

    store = Store(db_url)
    try:
        upgrade(store.db, "0002")
        with store.db.write() as conn:
            conn.execute(text("INSERT INTO tenants (id, name, created_at) VALUES (1, 'lab', '2026-01-01 00:00:00')"))
            conn.execute(text("INSERT INTO students (id, tenant_id, student_id, config, config_sha256, metadata, "
                              "created_at, archived_at) VALUES (1, 1, 'old', '{}', 'x', '{}', '2026-01-01 00:00:00', "
                              "'2026-01-02 00:00:00')"))
            conn.execute(text("INSERT INTO student_states (student_pk, version, state, level, decision_seq, "
                              "trial_count, appended, graduated, updated_at) VALUES (1, 2, '{}', 1, 1, 1, 1, false, "
                              "'2026-01-01 00:00:00')"))
            conn.execute(text("INSERT INTO trials (student_pk, seq, trial_id, body_sha256, level, outcome, verdict, "
                              "assigned_level, block_end, received_at) VALUES (1, 1, 't1', 'h', 1, 'success', "
                              "'counted', 1, false, '2026-01-01 00:00:00')"))
            for seq in (0, 1):
                conn.execute(text("INSERT INTO decisions (student_pk, seq, action, level, previous_level, estimate, "
                                  "graduated, trial_count, created_at) VALUES (1, :seq, 'stay', 1, 1, '{}', false, "
                                  ":seq, '2026-01-01 00:00:00')"), {"seq": seq})
        store.migrate()
        record = store.get_student(1, "old")
        assert record.archived_at is not None and record.last_archived_at == record.archived_at
        assert record.unarchived_at is None and record.assignment.seq == 1
        assert [d.superseded_at for d in store.list_decisions(1, "old").items] == [None, None]
        assert store.list_trials(1, "old").items[0].voided_at is None
    finally:
        store.close()
