"""Every episode reaches the teacher, judged against the assignment it ran under (issue 28).

The SB3 setup of docs/quickstart/sb3.md (``student_spec``, ``HttpLink``,
``OutcomePoster``, ``CurriculumWrapper``, ``TeacherCallback``) on a fast env
(``ReachEnv``: episodes of one to ten steps, 8 envs, hundreds of episodes a
second), against a real daemon (``local_server``):

* training never stops by itself, and nearly every episode counts (verdict
  ``counted``, or ``late``: run under an assignment the teacher had moved past,
  kept as evidence), with DummyVecEnv and with SubprocVecEnv;
* the daemon killed mid-training and started again: every episode is stored
  exactly once, and the outage is logged once a minute, not once an episode.
  ``TEACHD_PPO_OUTAGE_S`` sets how long the daemon stays down (12 s by
  default; ``TEACHD_PPO_OUTAGE_S=90 .venv/bin/pytest tests/clients/test_ppo_delivery.py -k killed``
  is the issue's outage; ``benchmarks/ppo_outage.py`` reports its numbers);
* a decision slower than the daemon's wait budget blocks no post;
* a rerun under a student id that holds trials is refused, unless it resumes.

The poster's rules (retries forever, Retry-After, the bound, the log lines)
are also checked on stand-in links, where the timing can be set exactly.
"""

from __future__ import annotations

import collections
import logging
import os
import threading
import time
import types

import httpx
import pytest

pytest.importorskip("gymnasium")
pytest.importorskip("stable_baselines3")

from stable_baselines3.common.callbacks import BaseCallback

from clients.http import RetryPolicy, Unavailable
from clients.ppo_tracker import (
    Assignment,
    CurriculumWrapper,
    FatalLinkError,
    HttpLink,
    OutcomePoster,
    TeacherCallback,
    TeacherLink,
    student_spec,
)
from clients.ppo_tracker.links import Posted
from clients.ppo_tracker.reach import ReachEnv, reach_curriculum
from clients.testing import local_server

REACH = reach_curriculum()
N_ENVS = 8
POSTER_LOG = "clients.ppo_tracker.poster"


@pytest.fixture
def one_torch_thread():
    """One torch thread: on a shared 2-core machine two contend, and the daemon needs the other core."""
    import torch

    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def stored(url: str, key: str, student_id: str) -> list[dict]:
    """The student's transcript as ``GET /v1/students/{id}/trials`` gives it, every page."""
    rows, after = [], 0
    with httpx.Client(base_url=url, headers={"Authorization": f"Bearer {key}"}, timeout=30) as http:
        while True:
            page = http.get(f"/v1/students/{student_id}/trials", params={"after": after, "limit": 1000})
            page.raise_for_status()
            doc = page.json()
            rows += doc["items"]
            if doc.get("next_after") is None:
                return rows
            after = doc["next_after"]


class _Until(BaseCallback):
    """Ends ``learn`` once ``event`` is set (the test's controller decides when)."""

    def __init__(self, event: threading.Event):
        super().__init__()
        self.event = event

    def _on_step(self) -> bool:
        return not self.event.is_set()


def quickstart_run(url, key, student_id, *, vec="dummy", timesteps=40_000, teacher="adaptive", params=None,
                   resume=False, until: threading.Event | None = None, on_start=None):
    """docs/quickstart/sb3.md's setup on ``ReachEnv`` with 8 envs; what it did."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import CallbackList
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    spec = student_spec(teacher, REACH, n_envs=N_ENVS, decide_every=4, seed=1, params=params)
    poster = OutcomePoster(HttpLink(url, key, student_id, spec, resume=resume))
    first = poster.start()
    submitted: list[str] = []
    real_submit = poster.submit
    poster.submit = lambda trial: (submitted.append(trial["trial_id"]), real_submit(trial))[1]
    fns = [lambda: CurriculumWrapper(ReachEnv(), REACH, first.level, first.seq)] * N_ENVS
    env = SubprocVecEnv(fns) if vec == "subproc" else DummyVecEnv(fns)
    try:
        model = PPO("MlpPolicy", env, n_steps=64, batch_size=128, n_epochs=2, seed=1, device="cpu")
        callback = TeacherCallback(poster)
        if on_start is not None:
            on_start(poster)
        model.learn(total_timesteps=timesteps,
                    callback=CallbackList([callback, _Until(until)]) if until is not None else callback)
        learned = int(model.num_timesteps)
        poster.close()
    finally:
        env.close()
    return types.SimpleNamespace(poster=poster, callback=callback, submitted=submitted, first=first,
                                 timesteps=learned)


def shares(rows: list[dict]) -> collections.Counter:
    return collections.Counter(r["verdict"] for r in rows)


# -- the quickstart's setup on a fast env ---------------------------------------------------------------------------
@pytest.mark.timeout(300)
@pytest.mark.parametrize(("vec", "timesteps"), [("dummy", 30_000), ("subproc", 20_000)])
def test_the_quickstart_setup_on_a_fast_env_counts_nearly_every_episode(vec, timesteps, one_torch_thread):
    with local_server() as (url, key):
        run = quickstart_run(url, key, f"fast-{vec}", vec=vec, timesteps=timesteps)
        rows = stored(url, key, f"fast-{vec}")
    assert run.timesteps >= timesteps  # training never stopped by itself
    assert run.poster.failed is None and run.poster.stats["unposted"] == 0
    assert len(rows) == len(run.submitted) == run.callback.outcomes_submitted > 2000
    assert {r["trial_id"] for r in rows} == set(run.submitted)
    assert all(r["assignment_seq"] is not None for r in rows)  # each says the assignment it ran under
    verdicts = shares(rows)
    assert (verdicts["counted"] + verdicts["late"]) / len(rows) >= 0.95, verdicts
    assert verdicts["off_level"] == 0, verdicts
    # The envs followed the teacher up the levels (episodes counted at more than one level).
    assert len({r["level"] for r in rows if r["verdict"] == "counted"}) >= 2
    assert run.poster.verdicts == verdicts  # every verdict came back with the answers


# -- a daemon killed mid-training -------------------------------------------------------------------------------------
@pytest.mark.timeout(300)
def test_a_daemon_killed_mid_training_loses_nothing_and_logs_once_a_minute(one_torch_thread, caplog):
    outage_s = float(os.environ.get("TEACHD_PPO_OUTAGE_S", "10"))
    caplog.set_level(logging.INFO, logger="clients")
    done, seen = threading.Event(), {}

    with local_server() as server:
        def controller(poster):
            def run():
                try:
                    _wait(lambda: poster.stats["stored"] >= 1000, 60)
                    server.kill()
                    seen["killed_at"] = poster.stats["stored"]
                    time.sleep(outage_s)
                    seen["queued_at_restart"] = poster.queued
                    server.start()  # the same database file and port
                    _wait(lambda: poster.stats["stored"] >= seen["killed_at"] + seen["queued_at_restart"], 120)
                finally:
                    done.set()
            threading.Thread(target=run, daemon=True).start()

        run = quickstart_run(server.url, server.key, "outage", timesteps=10**8, until=done, on_start=controller)
        rows = stored(server.url, server.key, "outage")

    assert seen["queued_at_restart"] > 500  # training went on through the outage, its outcomes queued
    # Nothing lost, nothing twice: every episode submitted is stored exactly once.
    ids = [r["trial_id"] for r in rows]
    assert len(ids) == len(set(ids)) == len(run.submitted) == run.callback.outcomes_submitted
    assert set(ids) == set(run.submitted)
    assert run.poster.failed is None and run.poster.stats["unposted"] == 0
    assert run.poster.stats["outages"] >= 1
    verdicts = shares(rows)
    assert (verdicts["counted"] + verdicts["late"]) / len(rows) >= 0.95, verdicts
    # A warning when the outage starts and one a minute while it lasts, a line when it ends; no line per trial.
    outage = [r for r in caplog.records if r.name == POSTER_LOG and r.getMessage().startswith("teacher unreachable")]
    assert 1 <= len(outage) <= 1 + outage_s // 60, [r.getMessage() for r in outage]
    back = [r for r in caplog.records if r.getMessage().startswith("teacher reachable again")]
    assert len(back) == run.poster.stats["outages"]
    others = [r for r in caplog.records if r.levelno >= logging.WARNING and r not in outage]
    assert not others, [r.getMessage() for r in others[:5]]


def _wait(predicate, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s} s")
        time.sleep(0.05)


# -- a decision slower than the daemon's wait budget -------------------------------------------------------------------
@pytest.mark.timeout(300)
def test_a_slow_decision_blocks_no_post_and_wastes_no_episode(one_torch_thread):
    # POMCP with this many simulations takes far longer than a 10 ms wait budget (tests/clients/test_pending.py).
    slow = {"simulations": 20000, "particles": 200}
    with local_server(env={"TEACHD_DECISION_WAIT_S": "0.01"}) as (url, key):
        pending: list[bool] = []

        def watch(poster):
            real = poster._took

            def took(result, n):
                pending.append(result.assignment.decision_pending)
                return real(result, n)
            poster._took = took

        run = quickstart_run(url, key, "slow", timesteps=20_000, teacher="pomcp", params=slow, on_start=watch)
        with httpx.Client(base_url=url, headers={"Authorization": f"Bearer {key}"}) as http:
            http.get("/v1/students/slow/assignment", params={"wait": 60})  # let the daemon finish judging
        rows = stored(url, key, "slow")
    assert any(pending), "no answer was pending: the decision was not slower than the wait budget"
    assert len(rows) == run.callback.outcomes_submitted and run.poster.stats["unposted"] == 0
    verdicts = shares(rows)
    assert verdicts["off_level"] == 0 and (verdicts["counted"] + verdicts["late"]) / len(rows) >= 0.95, verdicts
    assert len({(a.seq, a.level) for a in run.poster.history}) >= 2  # the new assignments were picked up


# -- a rerun under a student id that holds trials ----------------------------------------------------------------------
@pytest.mark.timeout(300)
def test_a_rerun_under_a_used_student_id_is_refused_unless_it_resumes(one_torch_thread):
    with local_server() as (url, key):
        first = quickstart_run(url, key, "rerun", timesteps=4000)
        held = len(stored(url, key, "rerun"))
        assert held == first.poster.stats["stored"] > 0
        spec = student_spec("adaptive", REACH, n_envs=N_ENVS, decide_every=4, seed=1)
        with pytest.raises(FatalLinkError) as refused:
            OutcomePoster(HttpLink(url, key, "rerun", spec)).start()
        message = str(refused.value)
        assert f"already holds {held} trials" in message
        assert "new student id" in message and "resume=True" in message
        assert len(stored(url, key, "rerun")) == held  # the refusal wrote nothing

        again = quickstart_run(url, key, "rerun", timesteps=4000, resume=True)
        rows = stored(url, key, "rerun")
    assert again.first.seq == first.poster.latest.seq  # it continued where the first run left the student
    assert len(rows) == held + again.callback.outcomes_submitted == held + again.poster.stats["stored"]
    assert shares(rows[held:])["off_level"] == 0


# -- real errors stop training; timing never does ----------------------------------------------------------------------
def test_only_episodes_at_a_level_their_assignment_never_named_stop_training(caplog):
    caplog.set_level(logging.INFO, logger="clients")
    spec = student_spec("adaptive", REACH, n_envs=2, decide_every=4, seed=3)
    with local_server() as (url, key):
        link = HttpLink(url, key, "levels", spec, max_refusals=5)
        a = link.open()
        # Episodes of the assignment before the one in force, however many: evidence, never an error.
        link.post([{"trial_id": f"a{i}", "level": a.level, "outcome": "success", "assignment_seq": a.seq}
                   for i in range(4)])
        b = link.assignment()
        assert b.seq == a.seq + 1
        # One episode under the new assignment makes it firm; the old one's episodes still ending are late.
        link.post([{"trial_id": "b", "level": b.level, "outcome": "success", "assignment_seq": b.seq}])
        late = link.post([{"trial_id": f"b{i}", "level": a.level, "outcome": "success", "assignment_seq": a.seq}
                          for i in range(40)])
        assert set(late.verdicts) == {"late"}
        # Episodes at a level their assignment never named: the envs are not doing what they are told.
        wrong = b.level % REACH.n_levels + 1
        with pytest.raises(FatalLinkError, match=r"5 episodes in a row .* queue_level\(level, assignment_seq\)"):
            link.post([{"trial_id": f"c{i}", "level": wrong, "outcome": "success", "assignment_seq": b.seq}
                       for i in range(5)])
        link.close()
    assert not [r for r in caplog.records if r.name == "clients.http"]  # no log line per trial


# -- the poster's rules, on stand-in links ---------------------------------------------------------------------------
class _Down(Exception):
    """A stand-in's outage: what the link could not deliver."""

    def __init__(self, retry_after=None):
        super().__init__("connection refused")
        self.retry_after = retry_after


class _FlakyLink(TeacherLink):
    """Down (raising ``_Down``) until ``up`` is set; records every attempt and every trial taken."""

    def __init__(self, retry_after=None, pending_until: threading.Event | None = None):
        self.up = threading.Event()
        self.attempts: list[float] = []
        self.taken: list[str] = []
        self.refreshes = 0
        self.retry_after, self.pending_until = retry_after, pending_until

    def open(self):
        return Assignment(level=1)

    def end_block(self, block_end_id):
        return Assignment(level=1)

    def post(self, trials):
        self.attempts.append(time.monotonic())
        if not self.up.is_set():
            raise _Down(self.retry_after)
        self.taken += [t["trial_id"] for t in trials]
        pending = self.pending_until is not None and not self.pending_until.is_set()
        return Posted(Assignment(level=1, seq=0, decision_pending=pending), ("counted",) * len(trials))

    def refresh(self):
        self.refreshes += 1
        if self.pending_until is not None and self.pending_until.is_set():
            return Assignment(level=2, seq=1, decision="increment")
        return Assignment(level=1, seq=0, decision_pending=True)


def test_the_poster_retries_until_the_teacher_takes_the_trials_and_logs_once(caplog):
    caplog.set_level(logging.INFO, logger=POSTER_LOG)
    link = _FlakyLink()
    poster = OutcomePoster(link, max_batch=16, interval_s=0.01, backoff_s=0.01, max_backoff_s=0.05)
    poster.start()
    for i in range(200):
        poster.submit({"trial_id": f"t{i}", "level": 1, "outcome": "success"})
    time.sleep(1.0)  # many attempts, all failed
    assert len(link.attempts) > 10 and poster.queued == 200 and poster.failed is None
    link.up.set()
    assert poster.flush(10)
    poster.close()
    assert link.taken == [f"t{i}" for i in range(200)]  # every one, once, in order
    assert poster.stats["stored"] == 200 and poster.stats["unposted"] == 0 and poster.stats["outages"] == 1
    lines = [r.getMessage() for r in caplog.records]
    assert len([m for m in lines if m.startswith("teacher unreachable")]) == 1  # not one per attempt
    assert "200 outcomes queued" in lines[0]
    assert len([m for m in lines if m.startswith("teacher reachable again after")]) == 1


def test_a_long_outage_is_summarised_once_a_minute(caplog):
    caplog.set_level(logging.INFO, logger=POSTER_LOG)
    link = _FlakyLink()
    poster = OutcomePoster(link, interval_s=0.01, backoff_s=0.01, max_backoff_s=0.02, log_every_s=0.5)
    poster.start()
    poster.submit({"trial_id": "t0", "level": 1, "outcome": "success"})
    time.sleep(1.6)  # "a minute" is 0.5 s here: the first line, then about three summaries
    link.up.set()
    poster.close()
    down = [r.getMessage() for r in caplog.records if r.getMessage().startswith("teacher unreachable")]
    assert 3 <= len(down) <= 5 and len(link.attempts) > 20
    assert "teacher unreachable for " in down[1] and "1 outcomes queued, none lost" in down[1]


def test_the_poster_waits_as_long_as_the_daemon_says(caplog):
    link = _FlakyLink(retry_after=0.3)
    poster = OutcomePoster(link, interval_s=0.01, backoff_s=0.01)
    poster.start()
    poster.submit({"trial_id": "t0", "level": 1, "outcome": "success"})
    time.sleep(1.0)
    link.up.set()
    poster.close()
    gaps = [b - a for a, b in zip(link.attempts, link.attempts[1:], strict=False)]
    assert len(gaps) >= 2 and min(gaps) >= 0.29  # Retry-After, not the 10 ms backoff


def test_the_http_link_reads_retry_after():
    link = HttpLink("http://teachd.invalid", "k", "s", {}, retry=RetryPolicy(attempts=1))
    link.client.http = httpx.Client(base_url="http://teachd.invalid", transport=httpx.MockTransport(
        lambda request: httpx.Response(503, headers={"Retry-After": "7"}, json={"code": "database-unavailable"})))
    with pytest.raises(Unavailable) as down:
        link.post([{"trial_id": "t0", "level": 1, "outcome": "success", "assignment_seq": 0}])
    assert down.value.retry_after == 7.0 and link.transient(down.value)
    link.close()


def test_at_the_bound_the_trainer_waits_and_nothing_is_dropped(caplog):
    caplog.set_level(logging.WARNING, logger=POSTER_LOG)
    link = _FlakyLink()
    poster = OutcomePoster(link, max_batch=4, interval_s=0.01, backoff_s=0.01, max_backoff_s=0.02, max_queued=8)
    poster.start()
    threading.Timer(1.0, link.up.set).start()
    t0 = time.monotonic()
    for i in range(50):
        poster.submit({"trial_id": f"t{i}", "level": 1, "outcome": "success"})
    assert time.monotonic() - t0 >= 0.9  # submit blocked until the teacher took some
    poster.close()
    assert link.taken == [f"t{i}" for i in range(50)]
    assert poster.stats["blocked_s"] >= 0.9
    assert [r for r in caplog.records if "the most this poster holds (max_queued)" in r.getMessage()]


def test_a_pending_decision_blocks_no_post():
    made = threading.Event()
    link = _FlakyLink(pending_until=made)
    link.up.set()
    poster = OutcomePoster(link, max_batch=8, interval_s=0.01)
    poster.start()
    for i in range(40):
        poster.submit({"trial_id": f"t{i}", "level": 1, "outcome": "success"})
        time.sleep(0.005)
    assert poster.flush(5)  # everything posted while the decision was pending
    assert link.taken == [f"t{i}" for i in range(40)] and poster.latest.decision_pending
    time.sleep(0.1)
    assert link.refreshes > 0  # nothing to post: the poster asks for the assignment
    made.set()
    _wait(lambda: poster.latest.seq == 1, 5)
    assert poster.latest.level == 2
    poster.close()


def test_the_callback_applies_a_reopened_decision_under_the_same_seq():
    """A decision the teacher made again (it took in more episodes of the assignment before it) keeps its seq
    and may name another level: the envs get the new level."""

    class Poster:
        failed = None

        def __init__(self):
            self.latest = Assignment(level=1, seq=0)
            self.submitted = []

        def submit(self, trial):
            self.submitted.append(trial)

    class Envs:
        def __init__(self):
            self.calls = []

        def env_method(self, name, *args):
            self.calls.append((name, *args))

    poster, envs = Poster(), Envs()
    cb = TeacherCallback(poster, run_id="r")
    cb.model = types.SimpleNamespace(logger=types.SimpleNamespace(record=lambda *a, **k: None),
                                     get_env=lambda: envs)
    cb.num_timesteps = 0
    cb.locals = {"infos": [{}, {"curriculum_outcome": {"level": 1, "success": True, "episode": 0,
                                                         "assignment_seq": 0}}]}
    cb._on_training_start()
    poster.latest = Assignment(level=2, seq=1, decision="increment")
    cb._on_step()
    poster.latest = Assignment(level=1, seq=1, decision="stay")  # seq 1 reopened and made again
    cb.locals = {"infos": []}
    cb._on_step()
    assert envs.calls == [("queue_level", 1, 0), ("queue_level", 2, 1), ("queue_level", 1, 1)]
    assert poster.submitted == [{"trial_id": "r.0.1.0", "level": 1, "outcome": "success", "assignment_seq": 0}]
    assert [t[1:3] for t in cb.trajectory] == [(1, 0), (2, 1), (1, 1)]


def test_a_resumed_run_posting_into_another_runs_transcript_stops_with_the_fix():
    """Resuming on purpose under the run id of an earlier run (other outcomes, the same trial ids): the daemon
    refuses them (409 trial-id-reused), which is a real error: training stops with the fix."""
    spec = student_spec("adaptive", REACH, n_envs=2, decide_every=4, seed=3)
    with local_server() as (url, key):
        first = OutcomePoster(HttpLink(url, key, "reused", spec), max_batch=4, interval_s=0.01)
        a = first.start()
        for i in range(4):
            first.submit({"trial_id": f"run.0.0.{i}", "level": a.level, "outcome": "success",
                          "assignment_seq": a.seq})
        assert first.flush(30) and first.failed is None
        first.close()
        again = OutcomePoster(HttpLink(url, key, "reused", spec, resume=True), max_batch=4, interval_s=0.01)
        b = again.start()
        for i in range(4):
            again.submit({"trial_id": f"run.0.0.{i}", "level": b.level, "outcome": "failure",
                          "assignment_seq": b.seq})
        assert again.flush(30)
        assert isinstance(again.failed, FatalLinkError)
        assert "new student id" in str(again.failed) and "new run id" in str(again.failed)
        again.submit({"trial_id": "run.0.0.99", "level": b.level, "outcome": "success", "assignment_seq": b.seq})
        assert again.flush(30) and again.stats["posted"] == 0  # nothing more is posted once it failed
        again.close()
    with pytest.raises(FatalLinkError):
        TeacherCallback(again)._on_step()  # training stops at its next step
