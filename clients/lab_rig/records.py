"""Trial records as labs write them -> the daemon's trial body.

``parse_record(raw, options) -> RigTrial`` accepts one record (a dict from a
JSON line or a CSV row) with the field names lab software uses
(``spec/user-expectations.md`` 3.1-3.2) and returns the subject, a stable trial
id and the body of one trial for ``POST /v1/students/{id}/trials``.

Field names are matched case- and punctuation-insensitively (``feedbackType``,
``feedback_type`` and ``FEEDBACK-TYPE`` are one name), first alias first:

=============  ==============================================================
subject        subject_id, subject, subject_name, nickname, animal_id, mouseID, tagID
session        session_id, session_uuid, session, eid
trial index    trial_index, trial_num, trial_number, trial, trial_idx
outcome        ``outcome`` (success / failure / omission / abort and the usual
               synonyms: the daemon's own table, ``server.teaching.records.
               OUTCOME_ALIASES``, so the rig and the API take the same words),
               else ``correct`` / ``trial_correct`` (bool), else
               IBL ``feedbackType`` / ``trial_feedback_type`` (+1 / -1; -1 with
               ``choice`` 0, a no-go, is an omission)
level          level, stage, training_phase, step, current_stage_actual
               (the level the trial *ran at*; ``level_offset`` maps a rig's
               0-based stages onto teachd's 1-based levels)
difficulty     difficulty, difficulty_delivered, task_difficulty (continuous
               curricula: the difficulty the trial ran at, a number; sent as
               the trial's ``difficulty``, the daemon finds its grid level)
start / stop   start_time, TrialStartTimestamp, TRIAL_START, trial_start_time,
               started_at / stop_time, TRIAL_END, trial_end_time, end_time, ended_at
response time  response_time, response_time_s, rt (seconds)
stimulus       stimulus, stim (a dict, stored verbatim)
rig            rig_id, setup_id, pilot, system_name, rig
=============  ==============================================================

Trial id: ``<session>:<trial index>``, or an explicit ``trial_id`` field. It is
a pure function of the record, so a record read or sent twice is one trial.
A session id teachd ids cannot hold (characters outside ``A-Z a-z 0-9 . _ @ ~ +
= -``, or too long) is replaced by ``s`` + the first 24 hex digits of its
SHA-256: still stable. The session itself is sent as the trial's
``session_id`` (as written, up to 128 printable characters; a longer one is
kept in ``params.session_id``), so exports and ``GET .../sessions`` group by it.

What is refused and what is tolerated (``RecordError`` says which field and
what to do):

* refused: a missing or unusable subject, session, trial index or outcome,
  and a record with neither a usable level nor a usable difficulty (an
  unusable one of either is refused too). Without them the trial cannot be
  identified or counted.
* tolerated: an unusable optional field (a time that is not a time, a negative
  response time). The trial still counts; the typed field is left empty, the
  raw value is kept in ``params`` and the problem is listed in
  ``RigTrial.warnings``.

Times: ISO 8601 strings (no zone: UTC), or numbers. A number of at least 1e9
is Unix seconds; a smaller one is seconds from the session start (Bpod's
``TrialStartTimestamp``) and is kept as ``params.start_time_s`` /
``stop_time_s``, since it names no moment on its own.

Every field not consumed above is kept in ``params`` verbatim (non-finite
numbers become null: JSON, and the daemon, refuse NaN), so nothing the rig
recorded is lost.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any

from server.teaching.records import accepted_outcomes, outcome_word

#: The daemon's id syntax (server/api/schemas/common.py ID_PATTERN).
ID_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._:@~+=-]{0,127}$")
_SESSION_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._@~+=-]{0,99}$")
EPOCH_MIN_S = 1e9  # 2001-09-09: smaller numbers are times relative to the session start

ALIASES: dict[str, tuple[str, ...]] = {
    "subject": ("subject_id", "subject", "subject_name", "nickname", "animal_id", "mouseID", "tagID"),
    "session": ("session_id", "session_uuid", "session", "eid"),
    "trial_index": ("trial_index", "trial_num", "trial_number", "trial", "trial_idx"),
    "trial_id": ("trial_id",),
    "outcome": ("outcome", "trial_outcome"),
    "correct": ("correct", "trial_correct", "is_correct"),
    "feedback": ("feedbackType", "trial_feedback_type", "feedback_type"),
    "choice": ("choice", "response_side"),
    "level": ("level", "stage", "training_phase", "step", "current_stage_actual", "level_delivered"),
    "difficulty": ("difficulty", "difficulty_delivered", "task_difficulty"),
    "start": ("start_time", "TrialStartTimestamp", "TRIAL_START", "trial_start_time", "started_at"),
    "stop": ("stop_time", "TRIAL_END", "trial_end_time", "end_time", "ended_at"),
    "response_time": ("response_time", "response_time_s", "rt"),
    "stimulus": ("stimulus", "stim"),
    "rig": ("rig_id", "setup_id", "pilot", "system_name", "rig"),
}

_TRUE = {"true", "t", "yes", "y", "1", "1.0"}
_FALSE = {"false", "f", "no", "n", "0", "0.0"}


class RecordError(ValueError):
    """A record that cannot become a trial; the message names the field and what to do."""

    def __init__(self, message: str, field_name: str | None = None):
        super().__init__(message)
        self.field = field_name


class RecordConflict(RecordError):
    """A record whose trial id is already taken by another trial (a session id reused for another session)."""


@dataclass(frozen=True)
class RecordOptions:
    """How this rig's records map onto teachd.

    ``level_offset`` is added to the rig's level on the way in (and taken off the
    assignment on the way out): 1 for a rig whose stages start at 0.
    ``student_prefix`` goes before the subject id (one teachd tenant, several labs).
    """

    level_offset: int = 0
    student_prefix: str = ""


@dataclass(frozen=True)
class RigTrial:
    """One parsed record: who, which trial, and the body for the daemon."""

    subject_id: str  # the teachd student id (prefix included)
    trial_id: str
    body: dict[str, Any]  # one element of the POST .../trials "trials" list
    warnings: tuple[str, ...] = field(default=())

    @property
    def level(self) -> int | None:
        """The level reported (None for a trial that reports only its difficulty)."""
        return None if self.body.get("level") is None else int(self.body["level"])

    @property
    def difficulty(self) -> float | None:
        return self.body.get("difficulty")

    @property
    def outcome(self) -> str:
        return str(self.body["outcome"])


def _norm(name: str) -> str:
    return re.sub(r"[^0-9a-z]", "", name.lower())


_ALIAS_NORM = {kind: tuple(_norm(a) for a in names) for kind, names in ALIASES.items()}


def _blank(value: Any) -> bool:
    return value is None or (isinstance(value, str) and not value.strip()) or (
        isinstance(value, float) and math.isnan(value))


class _Fields:
    """A record's fields by normalised name; remembers which ones were consumed."""

    def __init__(self, raw: dict[str, Any]):
        self.raw = raw
        self.by_norm: dict[str, str] = {}
        for name in raw:
            self.by_norm.setdefault(_norm(str(name)), name)
        self.used: set[str] = set()

    def get(self, kind: str, consume: bool = True) -> tuple[str | None, Any]:
        """(the record's own name, value) of the first alias present with a non-blank value.

        Consumed fields are not copied into ``params`` again (the body holds them).
        """
        for alias in _ALIAS_NORM[kind]:
            name = self.by_norm.get(alias)
            if name is not None:
                if consume:
                    self.used.add(name)
                if not _blank(self.raw[name]):
                    return name, self.raw[name]
        return None, None

    def rest(self) -> dict[str, Any]:
        return {str(k): v for k, v in self.raw.items() if k not in self.used}


def parse_record(raw: dict[str, Any], options: RecordOptions = RecordOptions()) -> RigTrial:
    """One record -> ``RigTrial``; ``RecordError`` names what is missing or wrong (module docstring)."""
    if not isinstance(raw, dict):
        raise RecordError(f"a trial record is an object of fields, not {type(raw).__name__}")
    f = _Fields(raw)
    warnings: list[str] = []
    params: dict[str, Any] = {}

    subject = _subject(f, options)
    index_name, index = f.get("trial_index")
    session_name, session = f.get("session")
    trial_id = _trial_id(f, session, index_name, index, params)
    outcome = _outcome(f, params)
    difficulty = _difficulty(f)
    level = _level(f, options, params, required=difficulty is None)

    body: dict[str, Any] = {"trial_id": trial_id, "outcome": outcome}
    if level is not None:
        body["level"] = level
    if difficulty is not None:
        body["difficulty"] = difficulty
    for kind, key in (("start", "started_at"), ("stop", "ended_at")):
        name, value = f.get(kind)
        if name is not None:
            stamp, problem = _time(value)
            if stamp is not None:
                body[key] = stamp
            elif problem is None:  # a time relative to the session start
                params[f"{kind}_time_s"] = float(value)
            else:
                warnings.append(f"{name}: {problem}; kept in params, not as {key}")
                params[name] = _jsonable(value)
    name, value = f.get("response_time")
    if name is not None:
        rt = _number(value)
        if rt is not None and 0.0 <= rt <= 1e7:
            body["response_time_s"] = rt
        else:
            warnings.append(f"{name}: {value!r} is not a response time in seconds (a number >= 0); "
                            "kept in params")
            params[name] = _jsonable(value)
    name, value = f.get("rig")
    if name is not None:
        rig = str(value).strip()
        if 1 <= len(rig) <= 128 and rig.isprintable():
            body["rig_id"] = rig
        else:
            warnings.append(f"{name}: a rig id has 1 to 128 printable characters; kept in params")
            params[name] = _jsonable(value)
    name, value = f.get("stimulus")
    if name is not None:
        params["stimulus"] = _jsonable(_maybe_json(value))
    if session_name is not None:
        text = str(_as_int(session)) if isinstance(session, float) else str(session).strip()
        if 1 <= len(text) <= 128 and text.isprintable():
            body["session_id"] = text
        else:
            params.setdefault("session_id", _jsonable(session))
    if index is not None:
        params["trial_index"] = _as_int(index)
    for key, value in f.rest().items():
        params.setdefault(key, _jsonable(_maybe_json(value)))
    body["params"] = params
    return RigTrial(subject_id=subject, trial_id=trial_id, body=body, warnings=tuple(warnings))


def _subject(f: _Fields, options: RecordOptions) -> str:
    name, value = f.get("subject")
    if name is None:
        raise RecordError("no subject: give subject_id (or subject, subject_name, nickname, animal_id, "
                          "mouseID, tagID)", "subject_id")
    subject = options.student_prefix + (str(_as_int(value)) if isinstance(value, float)
                                        else str(value).strip())
    if not ID_RE.match(subject):
        raise RecordError(f"{name} {subject!r} cannot be a teachd student id (1-128 letters, digits and "
                          ". _ : @ ~ + = -, starting with a letter or digit): rename the subject or map it "
                          "in the rig", "subject_id")
    return subject


def _trial_id(f: _Fields, session: Any, index_name: str | None, index: Any, params: dict[str, Any]) -> str:
    name, explicit = f.get("trial_id")
    if name is not None:
        text = str(explicit).strip()
        return text if ID_RE.match(text) else "t" + hashlib.sha256(text.encode()).hexdigest()[:32]
    if session is None:
        raise RecordError("no session: give session_id (or session_uuid, session, eid); with the trial index "
                          "it makes the trial id that stops a re-sent trial from counting twice",
                          "session_id")
    if index_name is None:
        raise RecordError("no trial index: give trial_index (or trial_num, trial_number, trial, trial_idx)",
                          "trial_index")
    number = _as_int(index)
    if number is None or number < 0:
        raise RecordError(f"{index_name} {index!r} is not a trial number (an integer >= 0)", "trial_index")
    text = str(_as_int(session)) if isinstance(session, float) else str(session).strip()
    if not _SESSION_RE.match(text):
        text = "s" + hashlib.sha256(text.encode()).hexdigest()[:24]
    return f"{text}:{number}"


def _outcome(f: _Fields, params: dict[str, Any]) -> str:
    name, value = f.get("outcome")
    if name is not None:
        word = outcome_word(value.strip() if isinstance(value, str) else value)
        if word is not None:
            if value != word:
                params["rig_outcome"] = _jsonable(value)  # the rig's own word (premature, no_response, ...)
            return word
        raise RecordError(f"{name} {value!r} is not an outcome: use {accepted_outcomes()}", "outcome")
    name, value = f.get("correct", consume=False)  # kept in params: the rig's own word for it
    if name is not None:
        flag = _bool(value)
        if flag is None:
            raise RecordError(f"{name} {value!r} is not a boolean (true/false, 1/0)", "correct")
        return "success" if flag else "failure"
    name, value = f.get("feedback", consume=False)
    if name is not None:
        number = _number(value)
        if number == 1:
            return "success"
        if number == -1:
            _, choice = f.get("choice", consume=False)
            return "omission" if _number(choice) == 0 else "failure"
        raise RecordError(f"{name} {value!r} is not IBL feedback (+1 rewarded, -1 not)", "outcome")
    raise RecordError("no outcome: give outcome (success, failure, omission, abort), or correct (a boolean), "
                      "or feedbackType (+1/-1)", "outcome")


def _difficulty(f: _Fields) -> float | None:
    name, value = f.get("difficulty")
    if name is None:
        return None
    number = _number(value)
    if number is None:
        raise RecordError(f"{name} {value!r} is not a difficulty (a finite number)", "difficulty")
    return number


def _level(f: _Fields, options: RecordOptions, params: dict[str, Any], required: bool = True) -> int | None:
    name, value = f.get("level")
    if name is None:
        if not required:
            return None
        raise RecordError("no level: give the level the trial ran at as level (or stage, training_phase, "
                          "step, current_stage_actual), or for a continuous curriculum the difficulty it ran "
                          "at as difficulty; the teacher counts a trial only on the level it assigned",
                          "level")
    number = _as_int(value)
    if number is None:
        raise RecordError(f"{name} {value!r} is not a level (an integer)", "level")
    level = number + options.level_offset
    if level < 1:
        hint = " (a rig whose levels start at 0 needs a level offset of 1)" if number == 0 else ""
        raise RecordError(f"{name} {value!r} is level {level} for teachd, whose levels start at 1{hint}",
                          "level")
    if options.level_offset:
        params["rig_level"] = number
    return level


def _as_int(value: Any) -> int | None:
    if isinstance(value, bool):
        return None
    if isinstance(value, int):
        return value
    number = _number(value)
    if number is None or not number.is_integer():
        return None
    return int(number)


def _number(value: Any) -> float | None:
    if isinstance(value, bool) or value is None:
        return None
    try:
        number = float(value)
    except (TypeError, ValueError):
        return None
    return number if math.isfinite(number) else None


def _bool(value: Any) -> bool | None:
    if isinstance(value, bool):
        return value
    text = str(value).strip().lower()
    return True if text in _TRUE else False if text in _FALSE else None


def _time(value: Any) -> tuple[str | None, str | None]:
    """(ISO 8601 UTC, None), (None, None) for a session-relative number, or (None, what is wrong)."""
    number = _number(value)
    if number is not None:
        if number >= EPOCH_MIN_S:
            try:
                return datetime.fromtimestamp(number, tz=UTC).isoformat(), None
            except (OverflowError, OSError, ValueError):
                return None, f"{value!r} is beyond the representable Unix times"
        return (None, None) if number >= 0 else (None, f"{value!r} is a negative time")
    try:
        stamp = datetime.fromisoformat(str(value).strip())
    except ValueError:
        return None, f"{value!r} is not an ISO 8601 time nor a number of seconds"
    if stamp.tzinfo is None:
        stamp = stamp.replace(tzinfo=UTC)
    return stamp.astimezone(UTC).isoformat(), None


def _maybe_json(value: Any) -> Any:
    """CSV cells holding JSON (a stimulus dict) become the value they hold."""
    if isinstance(value, str) and value[:1] in "{[":
        try:
            return json.loads(value)
        except ValueError:
            return value
    return value


def _jsonable(value: Any) -> Any:
    """Strict JSON: NaN and infinities become null; tuples lists; anything else its string."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if value is None or isinstance(value, (str, int, bool)):
        return value
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    return str(value)
