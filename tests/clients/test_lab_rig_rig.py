"""``Rig`` (the Python API) and ``teachd rig`` against an in-memory daemon: registration, spooling while the
daemon is down, order, trials the daemon refuses, bad records, outputs."""

from __future__ import annotations

import json

import pytest

from clients.lab_rig import RecordError, RecordOptions, Rig, RigError, Spool, SubjectConfig
from clients.lab_rig import daemon as rig_daemon
from server.cli import main as teachd
from server.teaching.config import StudentConfig, resolve_config
from server.teaching.engine import Engine
from server.teaching.records import TrialObservation

from .fake_daemon import FakeDaemon

CONFIG = SubjectConfig.discrete(4, teacher="incremental", seed=7)


def record(i: int, level: int, ok: bool = True, subject: str = "m1"):
    return {"subject_id": subject, "session_id": "d1", "trial_index": i, "correct": ok, "level": level}


@pytest.fixture
def rig(tmp_path):
    daemon = FakeDaemon()
    r = Rig(daemon.client(), Spool(tmp_path / "spool.sqlite"), CONFIG)
    r.fake = daemon
    yield r
    r.close()


def replay_levels(n_levels: int, trials) -> list[int]:
    """The assignment after each trial, by the engine in this process."""
    engine = Engine(resolve_config(StudentConfig(curriculum={"kind": "discrete", "levels": n_levels},
                                                 teacher={"name": "incremental"}, seed=7)))
    observations = [TrialObservation(lv, "success" if ok else "failure") for lv, ok in trials]
    decisions, _, _ = engine.replay(observations)
    out = []
    for k in range(1, len(trials) + 1):
        out.append([d for d in decisions if d.trial_count <= k][-1].level)
    return out


def test_first_sight_registers_and_report_answers_with_the_next_level(rig):
    first = rig.start("m1")
    assert (first.level, first.decision, first.stale) == (1, "init", False)
    level, sent = first.level, []
    for i in range(30):
        sent.append((level, True))
        a = rig.report(record(i, level))
        assert not a.stale and a.after_trial == f"d1:{i}"
        level = a.level
    assert [lv for lv, _ in sent][1:] == replay_levels(4, sent)[:-1]
    assert rig.spool.counts() == {"pending": 0, "delivered": 30, "rejected": 0}


def test_daemon_down_spools_and_answers_stale_then_delivers_in_order(rig):
    rig.start("m1")
    rig.report(record(0, 1))
    rig.fake.down = True
    for i in range(1, 7):
        a = rig.report(record(i, 1))
        assert a.stale and a.level == 1  # the last level the daemon gave
    assert rig.spool.counts()["pending"] == 6
    calls = len(rig.fake.calls)
    rig.fake.down = False
    # it failed just now: not asked again yet
    assert rig.deliver().backing_off and len(rig.fake.calls) == calls
    assert rig.deliver(force=True).sent == 6
    assert rig.fake.students["m1"]["order"] == [f"d1:{i}" for i in range(7)]
    assert not rig.current("m1").stale


def test_a_trial_the_daemon_refuses_is_set_aside_and_the_rest_delivered(rig):
    rig.fake.down = True
    for i in range(5):
        rig.submit(record(i, 1))
    rig.fake.down = False
    rig.fake.refuse = {"d1:2"}
    result = rig.deliver()
    assert (result.sent, result.refused) == (4, 1)
    assert rig.fake.students["m1"]["order"] == ["d1:0", "d1:1", "d1:3", "d1:4"]
    assert rig.spool.rejected()[0]["trial_id"] == "d1:2" and rig.spool.rejected()[0]["stage"] == "daemon"


def test_a_lost_student_is_registered_again(rig):
    rig.report(record(0, 1))
    rig.fake.students.clear()  # a new, empty database
    a = rig.report(record(1, 1))
    assert not a.stale and rig.fake.students["m1"]["order"] == ["d1:1"]


def test_a_refused_key_keeps_everything_spooled(rig):
    rig.report(record(0, 1))
    rig.fake.key_ok = False
    with pytest.raises(RigError, match="refused the key"):
        rig.report(record(1, 1))
    assert rig.spool.counts()["pending"] == 1


def test_bad_records_raise_and_are_not_spooled(rig):
    with pytest.raises(RecordError, match="no outcome"):
        rig.report({"subject_id": "m1", "session_id": "d", "trial_index": 0, "level": 1})
    assert rig.spool.counts() == {"pending": 0, "delivered": 0, "rejected": 0}


def test_level_offset_round_trip(tmp_path):
    daemon = FakeDaemon()
    options = RecordOptions(level_offset=1)
    with Rig(daemon.client(), Spool(tmp_path / "s.sqlite"), CONFIG, options=options) as r:
        assert r.start("m1").level == 0  # teachd's level 1 is the rig's stage 0
        r.report({"subject_id": "m1", "session_id": "d", "trial_index": 0, "correct": True, "stage": 0})
        assert daemon.students["m1"]["trials"]["d:0"]["level"] == 1


# -- teachd rig ----------------------------------------------------------------------------------------------
@pytest.fixture
def fake(monkeypatch):
    daemon = FakeDaemon()
    monkeypatch.setattr(rig_daemon, "make_client", lambda url, key, timeout_s=5.0, max_refusals=None: daemon.client())
    return daemon


def test_cli_file_with_bad_lines_delivers_the_rest_and_writes_the_level_file(tmp_path, fake, capsys):
    lines = [json.dumps(record(i, 1)) for i in range(3)]
    lines.insert(1, "{not json")
    lines.insert(2, json.dumps({"subject_id": "m1", "session_id": "d1", "trial_index": 9, "level": 1}))
    (tmp_path / "t.jsonl").write_text("\n".join(lines) + "\n")
    args = ["rig", str(tmp_path / "t.jsonl"), "--spool", str(tmp_path / "s.sqlite"), "--levels", "4",
            "--seed", "7", "--level-file", str(tmp_path / "level.txt"), "--stdout"]
    assert teachd(args) == 0
    assert fake.students["m1"]["order"] == ["d1:0", "d1:1", "d1:2"]
    assert (tmp_path / "level.txt").read_text().strip() == "1"
    assert capsys.readouterr().out.split() == ["1", "1"]  # one line per answer
    with Spool(tmp_path / "s.sqlite"):  # a client holds the spool: --status reads it all the same
        assert teachd(["rig", "--status", "--spool", str(tmp_path / "s.sqlite")]) == 0
    status = capsys.readouterr().out
    assert "3 delivered, 2 refused" in status and "line 2" in status and "no outcome" in status
    assert teachd(args) == 0  # run again: resumes after the last line, sends nothing twice
    assert len(fake.students["m1"]["order"]) == 3


def test_cli_daemon_down_exits_1_and_a_later_run_delivers(tmp_path, fake, capsys):
    (tmp_path / "t.jsonl").write_text("".join(json.dumps(record(i, 1)) + "\n" for i in range(4)))
    args = ["rig", str(tmp_path / "t.jsonl"), "--spool", str(tmp_path / "s.sqlite"), "--levels", "4",
            "--deliver-timeout", "0.3", "--retry-max", "0.1"]
    fake.down = True
    assert teachd(args) == 1
    assert "4 trials" in capsys.readouterr().err
    fake.down = False
    assert teachd(args) == 0
    assert fake.students["m1"]["order"] == [f"d1:{i}" for i in range(4)]


def test_cli_needs_a_curriculum(tmp_path, fake, capsys):
    assert teachd(["rig", "-", "--spool", str(tmp_path / "s.sqlite")]) == 2
    assert "--levels N" in capsys.readouterr().err


def test_cli_reads_stdin_csv_and_runs_a_level_command(tmp_path, fake, monkeypatch):
    import io
    import sys

    rows = "subject,session,trial_num,feedbackType,training_phase\n" + "".join(
        f"m9,7,{i},1,0\n" for i in range(6))
    monkeypatch.setattr(sys, "stdin", io.StringIO(rows))
    out = tmp_path / "levels.txt"
    script = "import sys; open(sys.argv[1], 'a').write(sys.argv[2] + '\\n')"
    command = f"{sys.executable} -c \"{script}\" {out} {{level}}"
    assert teachd(["rig", "-", "--format", "csv", "--spool", str(tmp_path / "s.sqlite"), "--levels", "4",
                   "--level-offset", "1", "--level-command", command]) == 0
    assert fake.students["m9"]["order"] == [f"7:{i}" for i in range(6)]
    assert out.read_text().split()[0] == "0"  # the rig's own numbering: teachd level 1 is stage 0


def test_a_reused_trial_id_with_other_fields_is_refused(rig):
    from clients.lab_rig import RecordConflict

    rig.report(record(0, 1, ok=True))
    with pytest.raises(RecordConflict, match="already recorded with other fields"):
        rig.report(record(0, 1, ok=False))
    assert rig.fake.students["m1"]["order"] == ["d1:0"]
