"""Must-show 1: the rig client end to end, with the daemon crashing mid-run.

A real ``teachd serve`` (uvicorn, loopback, SQLite file) teaches one simulated
animal (``teachd animal``: lapses, omissions, daily sessions, forgetting) that
writes rig-style JSON lines to a growing file and reads its next level from the
file the rig client writes. ``teachd rig --follow`` sits between them. Mid-run
the daemon is SIGKILLed and kept down while the animal goes on (its trials are
spooled); the rig client itself is SIGKILLed and restarted during that time
(its spool and its place in the file must survive); then the daemon is started
again on the same database file and port.

Checked at the end:

* every trial the animal wrote is stored exactly once: the database's row
  count equals the number of lines written, and the trial ids are the file's;
* the levels the rig client received (its JSON lines on stdout, both runs)
  equal the in-process replay of the transcript (``server.teaching.engine``):
  each answer is the replay's assignment after the trial it acknowledges;
* the daemon's own decisions equal the replay's.
"""

from __future__ import annotations

import json
import signal
import sqlite3
import subprocess
import time
from pathlib import Path

import pytest

from clients.http import TeachdClient
from clients.lab_rig.records import parse_record
from server.teaching.config import StudentConfig, resolve_config
from server.teaching.engine import Engine
from server.teaching.records import TrialObservation

testing = pytest.importorskip("clients.testing")

SUBJECT = "mouse-e2e"
TRIALS = 420


def _teachd(*args: str, out=subprocess.DEVNULL, err=subprocess.DEVNULL) -> subprocess.Popen:
    return subprocess.Popen([*testing.teachd_command(), *args], stdout=out, stderr=err,
                            start_new_session=True)


def _wait(what, predicate, timeout_s: float, step_s: float = 0.05):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(step_s)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


def _lines(path: Path) -> int:
    return path.read_text().count("\n") if path.exists() else 0


def _stop(proc: subprocess.Popen | None, sig=signal.SIGTERM) -> None:
    if proc is not None and proc.poll() is None:
        proc.send_signal(sig)
        try:
            proc.wait(15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)


@pytest.mark.timeout(180)
def test_rig_client_survives_a_daemon_crash_and_its_own(tmp_path):
    trials_file, level_file = tmp_path / "trials.jsonl", tmp_path / "level.txt"
    answers, spool = tmp_path / "answers.jsonl", tmp_path / "spool.sqlite"
    animal = rig = None
    with testing.local_server(tenant="lab") as server:
        rig_args = ["rig", str(trials_file), "--follow", "--url", server.url, "--key", server.key,
                    "--spool", str(spool), "--levels", "5", "--teacher", "adaptive", "--seed", "11",
                    "--subject", SUBJECT, "--level-file", str(level_file), "--stdout", "--json",
                    "--poll", "0.02", "--retry-max", "0.3", "--timeout", "2"]
        try:
            with answers.open("ab") as out, (tmp_path / "rig.log").open("ab") as log:
                rig = _teachd(*rig_args, out=out, err=log)
            _wait("the first level", lambda: level_file.exists(), 60)
            animal = _teachd("animal", "--subject", SUBJECT, "--levels", "5", "--eps", "0", "--seed", "5",
                             "--trials", str(TRIALS), "--trials-per-session", "150",
                             "--out", str(trials_file), "--level-file", str(level_file), "--delay", "0.008")
            with TeachdClient(server.url, server.key) as client:
                # Mid-run: the daemon holds some trials and the animal has hundreds still to write.
                _wait("a run under way", lambda: _lines(trials_file) >= 100
                      and client.get_student(SUBJECT).trial_count >= 30, 60)

            server.kill()  # SIGKILL, mid-run
            written_at_kill = _lines(trials_file)
            time.sleep(1.0)
            _stop(rig, signal.SIGKILL)  # the client dies too, holding undelivered trials
            time.sleep(0.5)
            with answers.open("ab") as out, (tmp_path / "rig.log").open("ab") as log:
                rig = _teachd(*rig_args, out=out, err=log)
            time.sleep(1.0)
            written_during_outage = _lines(trials_file) - written_at_kill
            server.start()  # same database file, same port

            assert animal.wait(120) == 0
            written = _lines(trials_file)
            with TeachdClient(server.url, server.key) as client:
                _wait("every trial stored", lambda: client.get_student(SUBJECT).trial_count >= written, 60)
                student = client.get_student(SUBJECT)
                stored_decisions = list(client.iter_decisions(SUBJECT))
                history = client.list_decisions(SUBJECT, limit=1000, superseded=True).items
            _wait("the rig's last answer", lambda: _last_after(answers) == _last_id(trials_file), 30)
        finally:
            _stop(animal)
            _stop(rig)
        db_path = server.db_url.removeprefix("sqlite:///")
        with sqlite3.connect(db_path) as db:
            rows = db.execute("SELECT trial_id FROM trials").fetchall()
            stored = db.execute("SELECT trial_id, level, outcome, assignment_seq FROM trials ORDER BY seq").fetchall()

    assert written == TRIALS and written_during_outage > 20  # the animal went on while the daemon was down
    records = [parse_record(json.loads(line)) for line in trials_file.read_text().splitlines()]
    ids = [r.trial_id for r in records]
    assert len(rows) == written and sorted(r[0] for r in rows) == sorted(ids)  # exactly once, each of them
    assert student.trial_count == written

    # The in-process replay of the transcript, in the order the animal wrote it, each trial under the assignment
    # the rig said it ran under; where a decision was reopened (the backlog of the outage), where each earlier
    # version was made.
    assert [r[0] for r in stored] == ids and all(r[3] is not None for r in stored)
    config = resolve_config(StudentConfig(curriculum=student.curriculum, teacher=student.teacher,
                                          estimator=student.estimator, decide_every=student.decide_every,
                                          count_omission=student.count_omission,
                                          count_abort=student.count_abort, seed=student.seed))
    settles = sorted({d.trial_count for d in history if d.superseded_at is not None})
    decisions, verdicts, _ = Engine(config).replay(
        [TrialObservation(level, outcome, assignment_seq=seq) for _, level, outcome, seq in stored], settles=settles)
    assert ([(d.seq, d.level, d.action) for d in stored_decisions]
            == [(d.seq, d.level, d.action) for d in decisions])
    assert any(v.verdict != "counted" for v in verdicts)  # omissions and earlier levels' trials were really there
    assert sum(v.verdict == "off_level" for v in verdicts) <= len(verdicts) // 100  # every outcome counts

    received = [json.loads(line) for line in answers.read_text().splitlines()]
    position = {tid: k + 1 for k, tid in enumerate(ids)}
    assert len(received) > 20
    told = sorted(history, key=lambda d: (d.trial_count, d.created_at))  # every version a client was told
    for a in received:
        after = 0 if a["after_trial"] is None else position[a["after_trial"]]
        expected = [d for d in told if d.trial_count <= after][-1]
        assert (a["level"], a["seq"]) == (expected.level, expected.seq), a
    log = (tmp_path / "rig.log").read_text()
    assert "daemon unreachable" in log and "resuming" in log  # it spooled, and the restarted client went on


def _last_id(path: Path) -> str:
    return parse_record(json.loads(path.read_text().splitlines()[-1])).trial_id


def _last_after(path: Path) -> str | None:
    lines = path.read_text().splitlines() if path.exists() else []
    return json.loads(lines[-1])["after_trial"] if lines else None
