"""Trial records as labs write them.

Field aliases, outcome vocabularies, ids, tolerated and refused fields.
"""

from __future__ import annotations

import math

import pytest

from clients.lab_rig.records import RecordError, RecordOptions, parse_record

BASE = {"subject_id": "m1", "session_id": "2026-01-05", "trial_index": 4, "outcome": "success", "level": 2}


def test_the_canonical_record():
    t = parse_record({**BASE, "start_time": "2026-01-05T09:00:00+01:00", "stop_time": "2026-01-05T09:00:03",
                      "response_time": 0.41, "stimulus": {"contrast": 0.25}, "rig_id": "rig-3"})
    assert (t.subject_id, t.trial_id, t.level, t.outcome) == ("m1", "2026-01-05:4", 2, "success")
    assert t.body["started_at"] == "2026-01-05T08:00:00+00:00"  # converted to UTC
    assert t.body["ended_at"] == "2026-01-05T09:00:03+00:00"  # no zone: UTC
    assert t.body["response_time_s"] == 0.41 and t.body["rig_id"] == "rig-3"
    assert t.body["session_id"] == "2026-01-05"  # a field of its own, for exports and per-session summaries
    assert t.body["params"] == {"stimulus": {"contrast": 0.25}, "trial_index": 4}
    assert t.warnings == ()


@pytest.mark.parametrize("raw, outcome", [
    ({"correct": True}, "success"), ({"correct": False}, "failure"),
    ({"correct": "True"}, "success"), ({"correct": "0"}, "failure"),  # CSV cells
    ({"trial_correct": 1}, "success"),
    ({"feedbackType": 1}, "success"), ({"feedbackType": -1}, "failure"),
    ({"feedbackType": "-1.0"}, "failure"),
    ({"feedbackType": -1, "choice": 0}, "omission"),  # IBL no-go: no response
    ({"outcome": "Correct"}, "success"), ({"outcome": "incorrect"}, "failure"),
    ({"outcome": "no response"}, "omission"), ({"outcome": "premature"}, "abort"),
    ({"outcome": "bailed"}, "abort"),
])
def test_outcome_aliases(raw, outcome):
    rec = {k: v for k, v in BASE.items() if k != "outcome"} | raw
    t = parse_record(rec)
    assert t.outcome == outcome
    params = t.body["params"]
    if "outcome" in raw:  # the rig's own word is kept when it is not teachd's
        assert params.get("rig_outcome") == (None if raw["outcome"] == outcome else raw["outcome"])
    else:  # correct / feedbackType / choice stay in params as the rig wrote them
        assert all(params[k] == v for k, v in raw.items())


def test_outcome_field_wins_over_correct():
    rec = {**BASE, "outcome": "omission", "correct": False}
    assert parse_record(rec).outcome == "omission"


@pytest.mark.parametrize("raw", [
    {"subject": "m1", "session": 3, "trial_num": 4, "correct": True, "step": 2},  # Autopilot
    # IBL-ish
    {"SUBJECT_NAME": "m1", "session_uuid": "3", "TRIAL": 4, "feedbackType": 1, "training_phase": 2},
    {"mouseID": "m1", "eid": "3", "trial": "4", "outcome": "hit", "stage": "2"},
    {"Subject-ID": "m1", "SESSION_ID": "3", "Trial Index": 4.0, "Outcome": "success", "LEVEL": 2.0},
])
def test_field_aliases_and_spellings(raw):
    t = parse_record(raw)
    assert (t.subject_id, t.trial_id, t.level, t.outcome) == ("m1", "3:4", 2, "success")


def test_trial_ids_are_stable_and_hash_what_ids_cannot_hold():
    a = parse_record({**BASE, "session_id": "2026-01-05/001 (rig 2)"})
    b = parse_record({**BASE, "session_id": "2026-01-05/001 (rig 2)", "response_time": 1.0})
    assert a.trial_id == b.trial_id and a.trial_id.startswith("s") and a.trial_id.endswith(":4")
    assert a.body["session_id"] == "2026-01-05/001 (rig 2)" and "session_id" not in a.body["params"]
    assert parse_record({**BASE, "session_id": "x" * 200}).body["params"]["session_id"] == "x" * 200
    assert parse_record({**BASE, "trial_id": "my-own-7"}).trial_id == "my-own-7"
    assert parse_record(BASE).body == parse_record(dict(BASE)).body  # a pure function of the record


def test_level_offset_maps_zero_based_stages():
    t = parse_record({**BASE, "training_phase": 0, "level": None}, RecordOptions(level_offset=1))
    assert t.level == 1 and t.body["params"]["rig_level"] == 0
    with pytest.raises(RecordError, match="level offset of 1"):
        parse_record({**BASE, "level": 0})


def test_times_epoch_and_session_relative():
    t = parse_record({**BASE, "TrialStartTimestamp": 12.5, "TRIAL_END": 1767603600.0})
    assert "started_at" not in t.body and t.body["params"]["start_time_s"] == 12.5
    assert t.body["ended_at"] == "2026-01-05T09:00:00+00:00"


def test_tolerated_fields_keep_the_trial_and_say_why():
    t = parse_record({**BASE, "response_time": -3, "start_time": "yesterday", "rt_extra": float("nan")})
    assert t.outcome == "success"
    assert "response_time_s" not in t.body and "started_at" not in t.body
    assert t.body["params"]["response_time"] == -3 and t.body["params"]["start_time"] == "yesterday"
    assert t.body["params"]["rt_extra"] is None  # NaN is not JSON
    assert len(t.warnings) == 2 and any("response time" in w for w in t.warnings)


def test_unknown_fields_are_kept_verbatim_and_csv_json_cells_decoded():
    t = parse_record({**BASE, "reward_volume_ul": 2.5, "stimulus": '{"contrast": 0.5}', "debias_trial": "0"})
    assert t.body["params"]["reward_volume_ul"] == 2.5 and t.body["params"]["stimulus"] == {"contrast": 0.5}
    assert t.body["params"]["debias_trial"] == "0"


@pytest.mark.parametrize("change, field, words", [
    ({"subject_id": None}, "subject_id", "no subject"),
    ({"subject_id": "mouse 1"}, "subject_id", "cannot be a teachd student id"),
    ({"session_id": ""}, "session_id", "no session"),
    ({"trial_index": None}, "trial_index", "no trial index"),
    ({"trial_index": 2.5}, "trial_index", "not a trial number"),
    ({"outcome": None}, "outcome", "no outcome"),
    ({"outcome": "meh"}, "outcome", "not an outcome"),
    ({"outcome": None, "correct": "maybe"}, "correct", "not a boolean"),
    ({"outcome": None, "feedbackType": 0}, "outcome", "IBL feedback"),
    ({"level": None}, "level", "no level"),
    ({"level": "two"}, "level", "not a level"),
])
def test_refused_records_name_the_field(change, field, words):
    with pytest.raises(RecordError, match=words) as info:
        parse_record({**BASE, **change})
    assert info.value.field == field


def test_not_an_object():
    with pytest.raises(RecordError, match="object of fields"):
        parse_record([1, 2])  # type: ignore[arg-type]


def test_prefix_and_numeric_subjects():
    t = parse_record({**BASE, "subject_id": 1234.0}, RecordOptions(student_prefix="labA:"))
    assert t.subject_id == "labA:1234"
    assert not any(isinstance(v, float) and math.isnan(v) for v in t.body["params"].values())
