"""The PPO tracker client: wrapper, links, poster, callback; PPO smoke tests in-process and via a daemon."""

from __future__ import annotations

import threading
import time

import pytest

pytest.importorskip("gymnasium")
pytest.importorskip("stable_baselines3")

import itertools

from clients.ppo_tracker import (
    Assignment,
    CurriculumWrapper,
    InProcessLink,
    LinkError,
    OutcomePoster,
    TeacherLink,
    student_spec,
)
from sim.tracking import TrailEnv, TrailParams, trail_curriculum

# Short episodes and a small observation: the smoke tests check plumbing, not learning.
SMOKE_CURRICULUM = trail_curriculum(base=TrailParams(max_steps=40))
SMOKE_PPO = {"n_steps": 128, "batch_size": 64, "n_epochs": 1}
SMOKE_ENV = {"obs_size": 64}


@pytest.fixture
def one_torch_thread():
    """One torch thread.

    On a shared 2-core machine, two threads contend and run the smoke tests ~5x slower.
    """
    import torch

    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def test_wrapper_applies_a_queued_level_at_the_next_reset_only():
    cur = trail_curriculum(base=TrailParams(max_steps=3))
    env = CurriculumWrapper(TrailEnv(), cur, level=2, assignment_seq=5)
    _, info = env.reset(seed=0)
    assert info["curriculum_level"] == 2 and env.unwrapped.params.length == 30
    env.queue_level(4, 6)
    _, _, _, _, info = env.step(1)
    assert info["curriculum_level"] == 2 and env.unwrapped.params.length == 30  # not mid-episode
    env.step(1)
    _, _, _term, trunc, info = env.step(1)
    # The episode ran under the assignment applied when it began, though a newer one was queued meanwhile.
    assert trunc and info["curriculum_outcome"] == {"level": 2, "success": False, "episode": 0, "assignment_seq": 5}
    _, info = env.reset()
    assert info["curriculum_level"] == 4 and env.unwrapped.params.length == 70
    env.queue_level(4, 7)  # a new assignment at the same level: only the seq changes, at the next reset
    for _ in range(3):
        *_, info = env.step(1)
    assert info["curriculum_outcome"] == {"level": 4, "success": False, "episode": 1, "assignment_seq": 6}
    env.reset()
    for _ in range(3):
        *_, info = env.step(1)
    assert info["curriculum_outcome"]["assignment_seq"] == 7
    with pytest.raises(ValueError):
        env.queue_level(9)


def _spec(teacher="adaptive", decide_every=4, **kw):
    return student_spec(teacher, trail_curriculum(), n_envs=2, decide_every=decide_every, seed=3, **kw)


def test_student_spec_resolves_for_every_daemon_teacher():
    from server.teaching.config import StudentConfig, resolve_config
    from server.teaching.teachers import PRESETS, TEACHERS

    for name in [*TEACHERS, *PRESETS]:
        cls = TEACHERS[PRESETS.get(name, {}).get("teacher", name)]
        if name == "oracle" or getattr(cls, "curriculum_kind", "discrete") != "discrete":
            continue  # simulation-only (needs the true student), or for continuous curricula
        # The fixed teacher has no default schedule: it needs one (steps a multiple of decide_every).
        spec = _spec(name, params={"schedule": [[1, 8], [2, None]]} if name == "fixed" else None)
        resolved = resolve_config(StudentConfig(**{k: v for k, v in spec.items() if k != "metadata"}))
        assert resolved.teacher.params["graduate_tau"] == 0.95
    from sim.tracking.curricula import ContinuousGrid

    grid = ContinuousGrid(trail_curriculum())
    for name in ("adaptive-cont", "incremental-cont", "adaptive-cont-thesis"):
        spec = student_spec(name, grid, n_envs=2)
        resolved = resolve_config(StudentConfig(**{k: v for k, v in spec.items() if k != "metadata"}))
        assert resolved.curriculum.kind == "continuous"
    adp = _spec("adaptive")
    assert adp["teacher"]["params"]["splits"] == [0.675, 0.0]
    assert adp["teacher"]["params"]["band"] == [0.65, 0.70]
    assert adp["estimator"] == {"name": "ema", "params": {"discount": pytest.approx(0.975 ** 0.5)}}


def test_in_process_link_follows_the_daemon_rules():
    link = InProcessLink(_spec("random", decide_every=2))
    first = link.open()
    assert first.seq == 0 and first.decision == "init"
    level = first.level
    # An episode run on another level is recorded but not counted; two counted ones make a decision.
    posted = link.post([{"trial_id": "x0", "level": level % 5 + 1, "outcome": "success"},
                        {"trial_id": "x1", "level": level, "outcome": "success"}])
    assert posted.assignment.seq == 0 and posted.verdicts == ("off_level", "counted")
    a = link.post([{"trial_id": "x2", "level": level, "outcome": "failure"}]).assignment
    assert a.seq == 1 and len(link.trials) == 3
    again = link.post([{"trial_id": "x2", "level": level, "outcome": "failure"}])  # a retry: applied once
    assert again.assignment == a and again.verdicts == ("duplicate",) and len(link.trials) == 3
    # Run under the assignment before the one in force: evidence about its level, not an error.
    late = link.post([{"trial_id": "x3", "level": level, "outcome": "success", "assignment_seq": 0}])
    assert late.verdicts == ("late",)
    restored = InProcessLink(_spec("random", decide_every=2))
    restored.restore(link.snapshot())
    assert restored.open() == link.open()


class _SlowLink(TeacherLink):
    """Records what it is sent; each post takes a while, as a daemon over a network would."""

    def __init__(self, refuse_after: int | None = None):
        self.batches: list[list[dict]] = []
        self.threads: set[str] = set()
        self.refuse_after = refuse_after

    def open(self):
        return Assignment(level=1)

    def end_block(self, block_end_id):
        return Assignment(level=1)

    def post(self, trials):
        self.threads.add(threading.current_thread().name)
        time.sleep(0.05)
        if self.refuse_after is not None and len(self.batches) >= self.refuse_after:
            raise LinkError("409 conflict")
        self.batches.append(list(trials))
        n = sum(len(b) for b in self.batches)
        return Assignment(level=1 + n // 10, seq=n // 10, decision="increment")


def test_poster_batches_in_order_off_the_calling_thread():
    link = _SlowLink()
    poster = OutcomePoster(link, max_batch=16, interval_s=0.02)
    poster.start()
    t0 = time.perf_counter()
    for i in range(100):
        poster.submit({"trial_id": f"t{i}", "level": 1, "outcome": "success"})
    assert time.perf_counter() - t0 < 0.05  # submitting never waits for the network
    assert poster.flush(10)
    sent = [t["trial_id"] for b in link.batches for t in b]
    assert sent == [f"t{i}" for i in range(100)]
    assert len(link.batches) < 100 and max(len(b) for b in link.batches) <= 16
    assert link.threads == {"teachd-poster"}
    assert poster.latest.level == 11 and poster.stats["posted"] == 100
    poster.close()


def test_poster_counts_refused_batches_and_keeps_going():
    link = _SlowLink(refuse_after=1)
    poster = OutcomePoster(link, max_batch=5, interval_s=0.01)
    poster.start()
    for i in range(20):
        poster.submit({"trial_id": f"t{i}", "level": 1, "outcome": "failure"})
    assert poster.flush(10)
    assert poster.stats["posted"] == 5 and poster.stats["refused"] == 15
    poster.close()


def test_a_block_end_makes_the_teacher_decide_after_the_outcomes_before_it():
    """Through the poster, in process and through a daemon: the same decisions, the mark applied once."""
    from clients.ppo_tracker import HttpLink
    from clients.testing import local_server

    spec = student_spec("adaptive", SMOKE_CURRICULUM, n_envs=2, decide_every=50, seed=3)
    outcomes = ["success", "success", "failure", "success", "success"]
    results = {}
    with local_server() as (url, key):
        links = (("in-process", InProcessLink(spec)), ("daemon", HttpLink(url, key, "blocks", spec)))
        for name, link in links:
            poster = OutcomePoster(link, max_batch=4, interval_s=0.01)
            level = poster.start().level
            for rollout in range(3):
                for i, o in enumerate(outcomes):
                    poster.submit({"trial_id": f"r{rollout}.{i}", "level": level, "outcome": o})
                poster.mark_block_end(f"rollout{rollout}")
                poster.mark_block_end(f"rollout{rollout}")  # a repeat: applied once
                assert poster.flush(30)
                level = poster.latest.level
            results[name] = [(a.seq, a.level, a.decision) for a in poster.history]
            assert poster.stats["block_ends"] == 6 and poster.latest.seq == 3  # one decision per rollout
            poster.close()
    assert results["in-process"] == results["daemon"]


def test_the_callback_marks_a_block_end_every_n_rollouts():
    from clients.ppo_tracker.callback import TeacherCallback

    class Marks:
        def __init__(self):
            self.ids = []

        def mark_block_end(self, block_end_id):
            self.ids.append(block_end_id)
    marks = Marks()
    cb = TeacherCallback(marks, run_id="run7", segment=2, block_end_rollouts=3)
    for _ in range(7):
        cb._on_rollout_end()
    assert marks.ids == ["run7.2.rollout3", "run7.2.rollout6"]
    off = TeacherCallback(marks, block_end_rollouts=0)
    off._on_rollout_end()
    assert len(marks.ids) == 2


def _check_plumbing(tracker, posted_trials, decisions):
    """Every finished episode reached the teacher; every level the teacher assigned reached the envs."""
    cb = tracker.callback
    assert cb.outcomes_submitted > 20
    assert len(posted_trials) == cb.outcomes_submitted
    assert len({t["trial_id"] for t in posted_trials}) == len(posted_trials)
    assigned = [d["level"] for d in decisions]
    assert len(set(assigned)) >= 2, "the teacher never changed the level"
    # A decision needs decide_every episodes counted on the level in force (episodes run on an older
    # level are recorded, not counted), so every assignment but the last was run by later episodes.
    ran = [t["level"] for t in posted_trials]
    for d, nxt in itertools.pairwise(decisions):
        window = ran[d["trial_count"]:nxt["trial_count"]]
        assert window.count(d["level"]) >= 2, (f"level {d['level']} (decision {d['seq']}) did not reach "
                                               "the envs")


def test_ppo_smoke_in_process(one_torch_thread):
    from clients.ppo_tracker import Tracker

    link = InProcessLink(student_spec("random", SMOKE_CURRICULUM, n_envs=2, decide_every=2, seed=5))
    tracker = Tracker("trail", SMOKE_CURRICULUM, link, n_envs=2, vec="dummy", device="cpu", seed=5,
                      env_kwargs=SMOKE_ENV, ppo_overrides=SMOKE_PPO)
    try:
        tracker.learn(1024)
        assert tracker.poster.flush(30)
        _check_plumbing(tracker, link.trials, link.decisions)
    finally:
        tracker.close()


def test_ppo_smoke_through_the_daemon(one_torch_thread):
    """PPO on the trail world with 2 envs for a few thousand steps, taught by a real daemon on loopback."""
    from clients.http import TeachdClient
    from clients.ppo_tracker import HttpLink, Tracker
    from clients.testing import local_server

    with local_server() as (url, key):
        spec = student_spec("random", SMOKE_CURRICULUM, n_envs=2, decide_every=2, seed=9)
        link = HttpLink(url, key, "ppo-smoke", spec)
        posted: list[dict] = []
        real_post = link.post
        link.post = lambda trials: (posted.extend(trials), real_post(trials))[1]
        tracker = Tracker("trail", SMOKE_CURRICULUM, link, n_envs=2, vec="dummy", device="cpu", seed=9,
                          env_kwargs=SMOKE_ENV, ppo_overrides=SMOKE_PPO)
        try:
            tracker.learn(4096)
            assert tracker.poster.flush(60)
            with TeachdClient(url, key) as client:
                assert client.get_student("ppo-smoke").trial_count == tracker.callback.outcomes_submitted
                assert len(posted) == tracker.callback.outcomes_submitted
                decisions = [{"seq": d.seq, "level": d.level, "trial_count": d.trial_count}
                             for d in client.iter_decisions("ppo-smoke")]
                verdicts = [t.verdict for t in client.iter_trials("ppo-smoke")]
            # Episodes counted on the level they were assigned: at least decide_every per decision.
            assert verdicts.count("counted") >= 2 * (len(decisions) - 1)
            assert tracker.assignment.seq == decisions[-1]["seq"]
            _check_plumbing(tracker, posted, decisions)
        finally:
            tracker.close()


def test_a_continuous_teacher_drives_the_wrapper_through_the_grid():
    from sim.tracking.curricula import make_curriculum

    grid = make_curriculum("trail", "continuous")
    link = InProcessLink(student_spec("incremental-cont", grid, n_envs=1, decide_every=3))
    a = link.open()
    env = CurriculumWrapper(TrailEnv(), grid, level=a.level)
    env.reset(seed=0)
    assert env.unwrapped.params.length == pytest.approx(10 + 80 * a.level * grid.resolution)
    for i in range(30):
        a = link.post([{"trial_id": f"c{i}", "level": a.level, "outcome": "success"}]).assignment
    assert a.level > 1  # all successes: the continuous Incremental teacher moved up the grid
    env.queue_level(a.level)
    env.reset()
    assert env.unwrapped.params.length == pytest.approx(10 + 80 * a.level * grid.resolution)
