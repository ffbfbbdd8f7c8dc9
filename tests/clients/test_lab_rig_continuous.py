"""The rig client on a continuous curriculum: a lab's difficulty field becomes the trial's ``difficulty``, and
the outputs give the difficulty to run (a real daemon, ``clients.testing.local_server``)."""

from __future__ import annotations

import io
import json
import math

import pytest

from clients.lab_rig import RecordError, Rig, SubjectConfig
from clients.lab_rig.records import parse_record
from clients.lab_rig.sinks import CommandSink, LineSink, RigAssignment

BASE = {"subject_id": "m1", "session_id": "d1", "trial_index": 4, "outcome": "success"}
CURRICULUM = {"kind": "continuous", "high": 3, "resolution": 0.01, "increment": 1}


@pytest.mark.parametrize("name", ["difficulty", "Difficulty", "difficulty_delivered", "task-difficulty"])
def test_a_difficulty_field_becomes_the_trials_difficulty(name):
    t = parse_record({**BASE, name: "1.25"})
    assert t.body["difficulty"] == 1.25 and "level" not in t.body and t.level is None and t.difficulty == 1.25
    assert name not in t.body["params"]  # consumed, not copied


def test_level_and_difficulty_are_both_sent_when_both_are_recorded():
    t = parse_record({**BASE, "level": 125, "difficulty": 1.25})
    assert (t.body["level"], t.body["difficulty"]) == (125, 1.25)


@pytest.mark.parametrize("value", ["hard", float("nan"), float("inf")])
def test_an_unusable_difficulty_is_refused_naming_it(value):
    if isinstance(value, float) and math.isnan(value):  # NaN is a blank cell: then there is neither field
        with pytest.raises(RecordError, match=r"no level.*difficulty"):
            parse_record({**BASE, "difficulty": value})
        return
    with pytest.raises(RecordError, match="not a difficulty") as info:
        parse_record({**BASE, "difficulty": value})
    assert info.value.field == "difficulty"


def test_outputs_give_the_difficulty_of_a_continuous_assignment(tmp_path):
    a = RigAssignment(subject_id="m1", level=152, decision="decrement", seq=3, difficulty=1.52,
                      increment=0.975)
    assert a.text(as_json=False) == "1.52"
    assert json.loads(a.text(as_json=True))["increment"] == 0.975
    assert RigAssignment(subject_id="m1", level=2).text(as_json=False) == "2"
    out = tmp_path / "args.txt"
    CommandSink(["sh", "-c", f'echo "$1 $TEACHD_DIFFICULTY" > {out}', "-", "{difficulty}"]).emit(a)
    assert out.read_text().split() == ["1.52", "1.52"]


def test_the_rig_client_teaches_a_continuous_subject_through_the_daemon(tmp_path):
    testing = pytest.importorskip("clients.testing")
    lines = io.StringIO()
    subject = SubjectConfig(curriculum=CURRICULUM, teacher={"name": "adaptive-cont"}, seed=3)
    with testing.local_server() as (url, key), Rig.connect(url, key, spool=tmp_path / "spool.sqlite",
                                                            subject=subject, sinks=[LineSink(lines)]) as rig:
        a = rig.start("m1")
        assert (a.level, a.difficulty, a.increment) == (100, 1.0, 1.0)
        for i in range(9):
            a = rig.report({**BASE, "trial_index": i, "difficulty": a.difficulty})
            assert not a.stale and a.difficulty is not None and a.increment is not None
        from clients.http import TeachdClient

        with TeachdClient(url, key) as client:
            stored = list(client.iter_trials("m1"))
    assert len(stored) == 9 and all(t.difficulty is not None and t.verdict == "counted" for t in stored)
    printed = lines.getvalue().split()
    assert printed[0] == "1" and len(printed) == 10  # the first assignment, then one per acknowledged trial
    assert len(set(printed)) > 1 and printed[-1] == f"{a.difficulty:.12g}"  # difficulties, not grid levels
    assert all(float(p) == pytest.approx(round(float(p) / 0.01) * 0.01) for p in printed)
