"""The rig client's spool (durable outbox), sources and sinks.

Sources: files, followed files, stdin. Sinks: stdout, a file, a command.
"""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import textwrap

import pytest

from clients.lab_rig.records import parse_record
from clients.lab_rig.sinks import CommandSink, FileSink, LineSink, RigAssignment
from clients.lab_rig.sources import FileSource, StreamSource
from clients.lab_rig.spool import Position, Refusal, Spool, SpoolLocked


def trial(i: int, subject: str = "m1", outcome: str = "success", session: str = "s1"):
    return parse_record({"subject_id": subject, "session_id": session, "trial_index": i, "outcome": outcome,
                         "level": 1})


# -- spool ---------------------------------------------------------------------------------------------------
def test_spool_keeps_order_per_subject_and_marks_delivery(tmp_path):
    with Spool(tmp_path / "s.sqlite") as spool:
        spool.record([trial(0), trial(0, "m2"), trial(1), trial(1, "m2"), trial(2)])
        assert spool.subjects_pending() == ["m1", "m2"]
        batch = spool.pending("m1", limit=2)
        assert [p.trial_id for p in batch] == ["s1:0", "s1:1"]
        spool.delivered([p.id for p in batch], "m1", {"level": 2, "seq": 1})
        assert [p.trial_id for p in spool.pending("m1")] == ["s1:2"]
        assert spool.assignment("m1") == {"level": 2, "seq": 1}
        assert spool.counts() == {"pending": 3, "delivered": 2, "rejected": 0}


def test_spool_same_trial_twice_is_one_and_another_body_is_a_conflict(tmp_path):
    with Spool(tmp_path / "s.sqlite") as spool:
        assert spool.record([trial(0)]).added == 1
        again = spool.record([trial(0)])
        assert (again.added, again.known, again.conflicts) == (0, 1, [])
        clash = spool.record([trial(0, outcome="failure")])
        assert clash.added == 0 and "already recorded with other fields" in clash.conflicts[0].error
        assert spool.counts()["pending"] == 1 and spool.counts()["rejected"] == 1


def test_spool_records_position_with_the_trials_and_refusals(tmp_path):
    with Spool(tmp_path / "s.sqlite") as spool:
        spool.record([trial(0)], [Refusal(text="{bad", error="not JSON", line=2)], source="file:x",
                     position=Position(inode=7, offset=120, line=2))
        assert spool.position("file:x") == Position(7, 120, 2)
        assert spool.rejected()[0]["error"] == "not JSON" and spool.rejected()[0]["line"] == 2


def test_one_client_per_spool(tmp_path):
    with Spool(tmp_path / "s.sqlite"), pytest.raises(SpoolLocked, match="in use by another"):
        Spool(tmp_path / "s.sqlite")
    Spool(tmp_path / "s.sqlite").close()  # free again once closed


def test_spool_survives_sigkill_right_after_record(tmp_path):
    """What ``record`` returned is on disk: the process is killed with no chance to close anything."""
    script = textwrap.dedent(f"""
        import os, signal
        from clients.lab_rig.records import parse_record
        from clients.lab_rig.spool import Spool
        spool = Spool({str(tmp_path / "s.sqlite")!r})
        for i in range(50):
            spool.record([parse_record({{"subject_id": "m1", "session_id": "s", "trial_index": i,
                                         "outcome": "success", "level": 1}})])
        print("recorded", flush=True)
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    done = subprocess.run([sys.executable, "-c", script], check=False, capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == -9 and "recorded" in done.stdout
    with Spool(tmp_path / "s.sqlite") as spool:  # the lock died with the process
        assert [p.trial_id for p in spool.pending("m1", 100)] == [f"s:{i}" for i in range(50)]


# -- sources -------------------------------------------------------------------------------------------------
def test_followed_file_gives_complete_lines_only_and_resumes(tmp_path):
    path = tmp_path / "t.jsonl"
    path.write_text('{"a": 1}\n{"a": 2')
    src = FileSource(path, "jsonl", follow=True)
    assert [i.record for i in src.poll()] == [{"a": 1}]
    with path.open("a") as f:
        f.write('}\nnot json\n')
    items = src.poll()
    assert items[0].record == {"a": 2} and items[1].error is not None and "line 3" in str(items[1].error)
    resumed = FileSource(path, "jsonl", follow=True, offset=items[0].offset, inode=src.inode, line=2)
    assert [i.number for i in resumed.poll()] == [3]


def test_followed_file_replaced_is_read_from_its_start(tmp_path):
    path = tmp_path / "t.jsonl"
    path.write_text('{"a": 1}\n{"a": 2}\n')
    src = FileSource(path, "jsonl", follow=True)
    assert len(src.poll()) == 2
    (tmp_path / "new").write_text('{"b": 1}\n')
    os.replace(tmp_path / "new", path)
    assert [i.record for i in src.poll()] == [{"b": 1}]


def test_csv_with_header_resumed_mid_file(tmp_path):
    path = tmp_path / "t.csv"
    path.write_text('subject_id,session_id,trial_index,correct,level,stimulus\n'
                    'm1,s,0,True,1,"{""contrast"": 0.5}"\nm1,s,1,False,1,\n')
    items = FileSource(path, "csv").poll()
    assert [parse_record(i.record).outcome for i in items] == ["success", "failure"]
    assert parse_record(items[0].record).body["params"]["stimulus"] == {"contrast": 0.5}
    with path.open("a") as f:
        f.write("m1,s,2,True,1,\nm1,s,3\n")
    later = FileSource(path, "csv", offset=items[-1].offset, line=3).poll()
    assert parse_record(later[0].record).trial_id == "s:2"
    assert later[1].error is not None and "has 3 cells; the header has 6" in str(later[1].error)


def test_a_file_read_once_takes_a_last_line_without_newline(tmp_path):
    path = tmp_path / "t.jsonl"
    path.write_text('{"a": 1}\n\n{"a": 2}')
    src = FileSource(path, "jsonl")
    assert [i.record for i in src.poll()] == [{"a": 1}, {"a": 2}] and src.done


def test_stdin_source():
    src = StreamSource("jsonl", io.StringIO('{"a": 1}\n[1]\n'))
    items = []
    while not src.done:
        items += src.poll(wait_s=0.5)
    assert items[0].record == {"a": 1} and "not an object" in str(items[1].error)


# -- sinks ---------------------------------------------------------------------------------------------------
A = RigAssignment(subject_id="m1", level=3, decision="increment", seq=4)


def test_line_sink_level_or_json():
    out = io.StringIO()
    LineSink(out).emit(A)
    LineSink(out, as_json=True).emit(A)
    first, second = out.getvalue().splitlines()
    assert first == "3" and json.loads(second)["decision"] == "increment"


def test_file_sink_writes_atomically_per_subject(tmp_path):
    sink = FileSink(tmp_path / "levels" / "{subject}.txt")
    sink.emit(A)
    sink.emit(RigAssignment(subject_id="m1", level=4))
    assert (tmp_path / "levels" / "m1.txt").read_text() == "4\n"
    assert os.listdir(tmp_path / "levels") == ["m1.txt"]  # no temporary files left behind


def test_command_sink_gets_the_level_and_never_raises(tmp_path, caplog):
    out = tmp_path / "cmd.txt"
    script = "import os, sys; open(sys.argv[1], 'w').write(sys.argv[2] + ' ' + os.environ['TEACHD_SUBJECT'])"
    CommandSink([sys.executable, "-c", script, str(out), "{level}"]).emit(A)
    assert out.read_text() == "3 m1"
    CommandSink([sys.executable, "-c", "raise SystemExit(3)"]).emit(A)
    CommandSink(["/no/such/program"]).emit(A)
    assert "exited 3" in caplog.text and "could not run" in caplog.text
