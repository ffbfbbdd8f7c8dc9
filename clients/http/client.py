"""``TeachdClient`` and ``AsyncTeachdClient``: the daemon's API over httpx, typed, retrying safely.

Both build the same requests (``_Requests``) and parse the same answers; they
differ only in how they send and sleep. Retries (connection errors, timeouts,
429 and 5xx) resend the *same* request: trial ids and override ids are fixed
before the first attempt, so a retry of a request that did reach the daemon is
acknowledged as a duplicate, never applied twice.

Each trial says which assignment it ran under (``assignment_seq``), so the
daemon judges it against that one, not the one in force when it arrives (a
rig offline for a session, a rollout posted at once, an env that switches a
few episodes late). A trial that does not say is given, by the client, the
newest assignment it was answered for that student at the trial's level (or
difficulty): the one a client that runs what it is told was running
(``Assignments``). A trial at a level none of them named is sent without it.

What became of each trial: ``TrialsPosted.trials`` (a verdict and, for a trial
not counted, the reason in words; filled in once a pending decision came).
Each off-level trial is logged as a warning (``logging``, logger
``clients.http``: a rig or a trainer runs for days, and its log is where an
operator looks; Python's ``warnings`` would show each message once). After
``max_refusals`` trials in a row that the client got wrong (off_level
verdicts, or refused with 409 trial-id-reused) the post raises
``RefusedInARow``, whose message names the last one's reason; ``None`` never.
A counted trial starts the run again; a duplicate, or an omission or abort the
config does not count (``not_counted``: the student's doing, as a mouse that
stops responding near a session's end, not the client's), leaves it be.
"""

from __future__ import annotations

import asyncio
import logging
import time
import uuid
from collections.abc import AsyncIterator, Callable, Iterable, Iterator
from dataclasses import dataclass, replace
from typing import Any, Self

import httpx

from .errors import ApiError, Conflict, NotFound, RefusedInARow, Unavailable
from .models import (
    REFUSED_VERDICTS,
    Assignment,
    Cohort,
    CohortPrior,
    Decision,
    Page,
    PriorVersion,
    Student,
    Trial,
    TrialRecord,
    TrialsPosted,
    Voided,
)
from .retry import DEFAULT_RETRY, RetryPolicy, retryable_error, retryable_status

#: How long ``post_trials`` waits, by default, for a decision the server had not made when it answered.
DEFAULT_WAIT_PENDING_S = 30.0
#: Trials in a row that teach the teacher nothing before a post raises ``RefusedInARow``.
DEFAULT_MAX_REFUSALS = 20

log = logging.getLogger("clients.http")

TrialLike = Trial | dict[str, Any]
#: What a run posting under reused trial ids is told to do.
REUSED_FIX = ("These trial ids are stored for this student with other bodies: this run is posting into another "
              "run's transcript (a script re-run under the same student id and run id?). Use a new student id, "
              "or new trial ids (a new run id)")


@dataclass(frozen=True)
class _Call:
    method: str
    path: str
    parse: Callable[[httpx.Response], Any]
    json: Any = None
    params: dict[str, Any] | None = None
    #: Statuses handed to ``parse`` as they are (no retry, no error).
    accept: tuple[int, ...] = ()
    #: The student whose assignment the answer carries, to remember (``Assignments``).
    student_id: str | None = None


class Assignments:
    """The assignments a client was answered, per student: the newest ``KEEP`` (seq, level, difficulty)."""

    KEEP = 16

    def __init__(self) -> None:
        self._seen: dict[str, list[tuple[int, int, float | None]]] = {}

    def saw(self, student_id: str, assignment: Assignment) -> None:
        seen = self._seen.setdefault(student_id, [])
        entry = (assignment.seq, assignment.level, assignment.difficulty)
        if entry not in seen:
            seen.append(entry)
            seen.sort(key=lambda e: e[0])
            del seen[:-self.KEEP]

    def seq_for(self, student_id: str, level: int | None, difficulty: float | None) -> int | None:
        """The newest assignment seen that named this level (or difficulty); None: none did."""
        for seq, lv, diff in reversed(self._seen.get(student_id, ())):
            if (level is not None and level == lv) or (level is None and difficulty is not None
                                                          and diff is not None and abs(difficulty - diff) < 1e-9):
                return seq
        return None

    def filled(self, student_id: str, trials: Iterable[TrialLike]) -> list[dict[str, Any]]:
        """The trials as sent: each with its ``assignment_seq``, given or found here."""
        out = []
        for trial in trials:
            doc = _trial_json(trial)
            if doc.get("assignment_seq") is None:
                seq = self.seq_for(student_id, doc.get("level"), doc.get("difficulty"))
                if seq is not None:
                    doc["assignment_seq"] = seq
            out.append(doc)
        return out


def _json(r: httpx.Response) -> Any:
    return r.json()


def _cohort(r: httpx.Response) -> Cohort:
    return Cohort.from_json(r.json())


def _text(r: httpx.Response) -> str:
    return r.text


def _page(item: Callable[[dict], Any]) -> Callable[[httpx.Response], Page]:
    def parse(r: httpx.Response) -> Page:
        doc = r.json()
        return Page(items=[item(x) for x in doc["items"]], count=doc["count"],
                    next_after=doc.get("next_after"))
    return parse


def _trial_json(trial: TrialLike) -> dict[str, Any]:
    if isinstance(trial, Trial):
        return trial.to_json()
    doc = dict(trial)
    doc.setdefault("trial_id", uuid.uuid4().hex)  # fixed now: every retry resends this id
    return doc


class _Requests:
    """Every call of the API as a request description (one place for paths and bodies)."""

    @staticmethod
    def _taught_with(curriculum: dict[str, Any] | int | None, teacher: str | dict[str, Any] | None,
                     teacher_params: dict[str, Any] | None, estimator: str | dict[str, Any] | None,
                     optional: dict[str, Any]) -> dict[str, Any]:
        """The part of a body that says how a student is taught (a student's or a cohort's), shorthands expanded;
        ``optional``: the other fields, sent only when not None."""
        if isinstance(curriculum, int):
            curriculum = {"kind": "discrete", "levels": curriculum}
        if isinstance(teacher, str):
            teacher = {"name": teacher, "params": teacher_params or {}}
        if isinstance(estimator, str):
            estimator = {"name": estimator, "params": {}}
        body = {"curriculum": curriculum, "teacher": teacher, "estimator": estimator}
        return {k: v for k, v in {**body, **optional}.items() if v is not None}

    @staticmethod
    def put_student(student_id: str, curriculum: dict[str, Any] | int | None = None,
                    teacher: str | dict[str, Any] | None = None, *, cohort: str | None = None,
                    teacher_params: dict[str, Any] | None = None,
                    estimator: str | dict[str, Any] | None = None, decide_every: int | None = None,
                    count_omission: bool | None = None, count_abort: bool | None = None, seed: int | None = None,
                    metadata: dict[str, Any] | None = None, count_late: bool | None = None,
                    applies: str | None = None) -> _Call:
        if cohort is None:
            if curriculum is None or teacher is None:
                raise ValueError("put_student: curriculum and teacher, or a cohort whose students share them")
            # Outside a cohort every field goes as it always did (a daemon from before count_late and applies
            # takes the body: those two only when set).
            body = _Requests._taught_with(curriculum, teacher, teacher_params, estimator, {
                "decide_every": 3 if decide_every is None else decide_every,
                "count_omission": bool(count_omission), "count_abort": bool(count_abort)})
            body["estimator"] = body.get("estimator")
            body.update(seed=seed, metadata=metadata or {})
            if count_late:
                body["count_late"] = True
            if applies is not None:
                body["applies"] = applies
        else:
            # In a cohort only what is given goes: the cohort's shared config fills the rest, and a field sent at
            # its default where the cohort says otherwise would be a 409 cohort-config.
            body = _Requests._taught_with(curriculum, teacher, teacher_params, estimator, {
                "decide_every": decide_every, "count_omission": count_omission, "count_abort": count_abort,
                "count_late": count_late, "applies": applies, "seed": seed})
            body.update(cohort=cohort, metadata=metadata or {})
        return _Call("PUT", f"/v1/students/{student_id}", lambda r: Student.from_json(r.json()), json=body,
                     student_id=student_id)

    @staticmethod
    def get_student(student_id: str) -> _Call:
        return _Call("GET", f"/v1/students/{student_id}", lambda r: Student.from_json(r.json()),
                     student_id=student_id)

    @staticmethod
    def list_students(after: str | None = None, limit: int = 100, archived: bool = False) -> _Call:
        params: dict[str, Any] = {"limit": limit, "archived": str(archived).lower()}
        if after is not None:
            params["after"] = after
        return _Call("GET", "/v1/students", _page(Student.from_json), params=params)

    @staticmethod
    def archive_student(student_id: str) -> _Call:
        return _Call("POST", f"/v1/students/{student_id}/archive", lambda r: Student.from_json(r.json()))

    @staticmethod
    def unarchive_student(student_id: str) -> _Call:
        return _Call("POST", f"/v1/students/{student_id}/unarchive", lambda r: Student.from_json(r.json()))

    @staticmethod
    def void_trial(student_id: str, trial_id: str, reason: str, by: str | None = None) -> _Call:
        body: dict[str, Any] = {"reason": reason}
        if by is not None:
            body["by"] = by
        return _Call("POST", f"/v1/students/{student_id}/trials/{trial_id}/void",
                     lambda r: Voided.from_json(r.json()), json=body)

    @staticmethod
    def post_trials(student_id: str, trials: list[dict[str, Any]], block_end: bool = False) -> _Call:
        body: dict[str, Any] = {"trials": trials}
        if block_end:
            body["block_end"] = True
        return _Call("POST", f"/v1/students/{student_id}/trials", lambda r: TrialsPosted.from_json(r.json()),
                     json=body, student_id=student_id)

    @staticmethod
    def get_engine(student_id: str) -> _Call:
        return _Call("GET", f"/v1/students/{student_id}/engine", _json)

    @staticmethod
    def get_assignment(student_id: str, wait_s: float = 0.0) -> _Call:
        params = {"wait": f"{wait_s:g}"} if wait_s > 0 else None
        return _Call("GET", f"/v1/students/{student_id}/assignment", lambda r: Assignment.from_json(r.json()),
                     params=params, student_id=student_id)

    @staticmethod
    def override(student_id: str, level: int | None, reason: str, override_id: str | None = None,
                 difficulty: float | None = None) -> _Call:
        body: dict[str, Any] = {"reason": reason, "override_id": override_id or uuid.uuid4().hex}
        if level is not None:
            body["level"] = level
        if difficulty is not None:
            body["difficulty"] = difficulty
        return _Call("POST", f"/v1/students/{student_id}/override", lambda r: Assignment.from_json(r.json()),
                     json=body, student_id=student_id)

    @staticmethod
    def end_block(student_id: str, block_end_id: str | None = None) -> _Call:
        return _Call("POST", f"/v1/students/{student_id}/block-end", lambda r: Assignment.from_json(r.json()),
                     json={"block_end_id": block_end_id or uuid.uuid4().hex}, student_id=student_id)

    @staticmethod
    def list_trials(student_id: str, after: int = 0, limit: int = 100) -> _Call:
        return _Call("GET", f"/v1/students/{student_id}/trials", _page(TrialRecord.from_json),
                     params={"after": after, "limit": limit})

    @staticmethod
    def list_decisions(student_id: str, after: int | None = None, limit: int = 100,
                       superseded: bool = False) -> _Call:
        params: dict[str, Any] = {"limit": limit}
        if after is not None:
            params["after"] = after
        if superseded:
            params["superseded"] = "true"
        return _Call("GET", f"/v1/students/{student_id}/decisions", _page(Decision.from_json), params=params)

    @staticmethod
    def export(student_id: str, what: str = "trials", format: str = "jsonl") -> _Call:
        if what not in ("trials", "decisions") or format not in ("jsonl", "csv"):
            raise ValueError("export what='trials'|'decisions', format='jsonl'|'csv'")
        return _Call("GET", f"/v1/students/{student_id}/{what}", _text, params={"format": format})

    @staticmethod
    def put_cohort(cohort_id: str, curriculum: dict[str, Any] | int, teacher: str | dict[str, Any], *,
                   teacher_params: dict[str, Any] | None = None, estimator: str | dict[str, Any] | None = None,
                   decide_every: int | None = None, count_omission: bool | None = None,
                   count_abort: bool | None = None, count_late: bool | None = None, applies: str | None = None,
                   refit_every: int | None = None, metadata: dict[str, Any] | None = None) -> _Call:
        body = _Requests._taught_with(curriculum, teacher, teacher_params, estimator, {
            "decide_every": decide_every, "count_omission": count_omission, "count_abort": count_abort,
            "count_late": count_late, "applies": applies, "refit_every": refit_every})
        body["metadata"] = metadata or {}
        return _Call("PUT", f"/v1/cohorts/{cohort_id}", _cohort, json=body)

    @staticmethod
    def get_cohort(cohort_id: str) -> _Call:
        return _Call("GET", f"/v1/cohorts/{cohort_id}", _cohort)

    @staticmethod
    def list_cohorts(after: str | None = None, limit: int = 100, archived: bool = False) -> _Call:
        params: dict[str, Any] = {"limit": limit, "archived": str(archived).lower()}
        if after is not None:
            params["after"] = after
        return _Call("GET", "/v1/cohorts", _page(Cohort.from_json), params=params)

    @staticmethod
    def archive_cohort(cohort_id: str, archived: bool = True) -> _Call:
        return _Call("POST", f"/v1/cohorts/{cohort_id}/{'archive' if archived else 'unarchive'}", _cohort)

    @staticmethod
    def get_prior(cohort_id: str) -> _Call:
        return _Call("GET", f"/v1/cohorts/{cohort_id}/prior", lambda r: CohortPrior.from_json(r.json()))

    @staticmethod
    def fit_prior(cohort_id: str) -> _Call:
        return _Call("POST", f"/v1/cohorts/{cohort_id}/prior/fit", lambda r: PriorVersion.from_json(r.json()))

    @staticmethod
    def teachers() -> _Call:
        return _Call("GET", "/v1/teachers", _json)

    @staticmethod
    def ready() -> _Call:
        return _Call("GET", "/readyz", lambda r: r.status_code == 200, accept=(200, 503))


def _raise_for(r: httpx.Response) -> None:
    try:
        problem = r.json()
        detail, code = str(problem.get("detail", r.text)), problem.get("code")
    except ValueError:
        problem, detail, code = None, r.text[:500], None
    cls = NotFound if r.status_code == 404 else Conflict if r.status_code == 409 else ApiError
    raise cls(r.status_code, detail, code, problem)


def _with(posted: TrialsPosted, assignment: Assignment) -> TrialsPosted:
    """A pending post's answer with the assignment waited for."""
    return replace(posted, assignment=assignment, decision_pending=assignment.decision_pending)


def _made(posted: TrialsPosted, decisions: list[Decision]) -> TrialsPosted:
    """A pending post's answer, completed once the decision came: the teacher's decisions since the assignment
    that stood (those these trials led to, when this client is the student's only writer). ``counted`` stays
    what the server knew when it answered (0): the stored trials' verdicts say it."""
    return replace(posted, decisions=decisions)


def _awaited(posted: TrialsPosted) -> tuple[int, int] | None:
    """(after, limit): the page of the transcript holding the trials of ``posted`` that awaited the teacher."""
    seqs = [t.seq for t in posted.trials if t.verdict is None and t.seq is not None]
    return (min(seqs) - 1, max(seqs) - min(seqs) + 1) if seqs else None


def _judged_now(posted: TrialsPosted, stored: list[TrialRecord]) -> TrialsPosted:
    """A pending post's answer with its trials' verdicts, read from the transcript once the decision came."""
    by_seq = {r.seq: r for r in stored}
    trials = [replace(t, verdict=r.verdict, assigned_level=r.assigned_level, reason=r.reason)
              if t.verdict is None and (r := by_seq.get(t.seq)) is not None else t for t in posted.trials]
    return replace(posted, trials=trials, counted=sum(t.verdict == "counted" for t in trials))


class _Base:
    def _wait_slice(self, left: float) -> float:
        """How long one long poll may wait: within what is left, and within the request timeout."""
        return max(0.1, min(left, self._timeout - 1.0, 60.0))

    def __init__(self, url: str, key: str | None, timeout_s: float, retry: RetryPolicy,
                 max_refusals: int | None = DEFAULT_MAX_REFUSALS):
        self.url = url.rstrip("/")
        self.retry = retry
        self.max_refusals = max_refusals
        self._headers = {"Authorization": f"Bearer {key}"} if key else {}
        self._timeout = timeout_s
        self._refused: dict[str, int] = {}  # per student: trials in a row that taught the teacher nothing
        #: The assignments this client was answered, which fill in the trials' ``assignment_seq``.
        self.assignments = Assignments()

    def _tally(self, student_id: str, refused: int, counted: bool, last: str, posted: TrialsPosted | None
               ) -> None:
        run = 0 if counted else self._refused.get(student_id, 0)
        run += refused
        self._refused[student_id] = run
        if refused and self.max_refusals is not None and run >= self.max_refusals:
            self._refused[student_id] = 0
            raise RefusedInARow(student_id, run, last, posted)

    def _judge(self, student_id: str, posted: TrialsPosted) -> TrialsPosted:
        """Log each trial not counted (off-level ones as warnings) and keep the count of refusals in a row."""
        for t in posted.trials:
            if t.verdict in REFUSED_VERDICTS:
                off = t.verdict == "off_level"
                (log.warning if off else log.info)(
                    "%s: trial %s not counted: %s", student_id, t.trial_id, t.reason,
                    extra={"student_id": student_id, "trial_id": t.trial_id, "verdict": t.verdict})
                if off:  # an omission not counted is the student's doing, not the client's: it leaves the run be
                    self._tally(student_id, 1, False, f"trial {t.trial_id}: {t.reason}", posted)
            elif t.verdict not in (None, "duplicate"):
                self._tally(student_id, 0, True, "", posted)
        return posted

    def _reused(self, student_id: str, call: _Call, exc: Conflict) -> Exception:
        """A 409 to a post: counted as refusals when it is trial-id-reused (``RefusedInARow`` at the limit)."""
        if exc.code != "trial-id-reused":
            return exc
        try:
            self._tally(student_id, len(call.json["trials"]), False, f"409 {exc.detail}. " + REUSED_FIX, None)
        except RefusedInARow as many:
            many.__cause__ = exc
            return many
        return exc

    def _finish(self, call: _Call, r: httpx.Response) -> Any:
        if r.status_code in call.accept:
            return call.parse(r)
        if r.status_code >= 400:
            _raise_for(r)
        answer = call.parse(r)
        if call.student_id is not None:
            assignment = answer if isinstance(answer, Assignment) else getattr(answer, "assignment", None)
            if isinstance(assignment, Assignment):
                self.assignments.saw(call.student_id, assignment)
        return answer

    def _give_up(self, call: _Call, last: Exception | httpx.Response) -> Exception:
        if isinstance(last, httpx.Response):
            what = f"HTTP {last.status_code}"
        else:
            what = f"{type(last).__name__}: {last}"
        return Unavailable(f"{call.method} {self.url}{call.path}: no answer after {self.retry.attempts} "
                           f"attempts (last: {what})")


class TeachdClient(_Base):
    """Blocking client. Use as a context manager, or call ``close()``."""

    def __init__(self, url: str, key: str | None = None, *, timeout_s: float = 10.0,
                 retry: RetryPolicy = DEFAULT_RETRY, http: httpx.Client | None = None,
                 max_refusals: int | None = DEFAULT_MAX_REFUSALS):
        super().__init__(url, key, timeout_s, retry, max_refusals)
        self.http = http or httpx.Client(base_url=self.url, headers=self._headers, timeout=timeout_s)

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        self.http.close()

    def _run(self, call: _Call) -> Any:
        last: Exception | httpx.Response | None = None
        for attempt in range(1, self.retry.attempts + 1):
            try:
                r = self.http.request(call.method, call.path, json=call.json, params=call.params)
            except Exception as exc:
                if not retryable_error(exc):
                    raise
                last, retry_after = exc, None
            else:
                if r.status_code in call.accept or not retryable_status(r.status_code):
                    return self._finish(call, r)
                last, retry_after = r, r.headers.get("retry-after")
            if attempt < self.retry.attempts:
                time.sleep(self.retry.delay(attempt, retry_after))
        raise self._give_up(call, last)

    # -- the API ---------------------------------------------------------------------
    def put_student(self, student_id: str, curriculum: dict[str, Any] | int | None = None,
                    teacher: str | dict[str, Any] | None = None, **config: Any) -> Student:
        """Create or confirm a student. ``curriculum``: a dict, or N for discrete levels 1..N. ``config``:
        teacher_params, estimator, decide_every, count_omission, count_abort, seed, metadata, applies. A discrete
        curriculum dict may carry ``params``: the task parameters of each level, returned with its assignment.
        ``cohort=ID``: a student of that cohort (``put_cohort``), which gives the curriculum, teacher and the rest:
        leave them out (only what is given is sent, and must agree with the cohort); the answer's
        ``prior_version`` says which version of the cohort's prior it starts from."""
        return self._run(_Requests.put_student(student_id, curriculum, teacher, **config))

    def get_student(self, student_id: str) -> Student:
        return self._run(_Requests.get_student(student_id))

    def list_students(self, after: str | None = None, limit: int = 100,
                      archived: bool = False) -> Page[Student]:
        return self._run(_Requests.list_students(after, limit, archived))

    def iter_students(self, archived: bool = False) -> Iterator[Student]:
        after = None
        while True:
            page = self.list_students(after, 1000, archived)
            yield from page.items
            if page.next_after is None:
                return
            after = page.next_after

    def archive_student(self, student_id: str) -> Student:
        return self._run(_Requests.archive_student(student_id))

    def unarchive_student(self, student_id: str) -> Student:
        """Undo an archive (idempotent): the student takes trials again."""
        return self._run(_Requests.unarchive_student(student_id))

    def void_trial(self, student_id: str, trial_id: str, reason: str, by: str | None = None) -> Voided:
        """Take a wrongly entered trial out of the count (kept, marked); the decisions after it are recomputed.
        A retry with the same reason answers the same void."""
        return self._run(_Requests.void_trial(student_id, trial_id, reason, by))

    def post_trials(self, student_id: str, trials: Iterable[TrialLike], *,
                    block_end: bool = False, wait_pending_s: float = DEFAULT_WAIT_PENDING_S) -> TrialsPosted:
        """Post trials in order; ids missing from dicts are made now, so retries resend the same ones.
        ``block_end``: they end a block, so the teacher decides now on what is pending.
        ``wait_pending_s``: when the server answers before its decision (``decision_pending``), wait up to
        this long for the new assignment (0: return at once)."""
        call = _Requests.post_trials(student_id, self.assignments.filled(student_id, trials), block_end)
        try:
            first = self._run(call)
        except Conflict as exc:
            raise self._reused(student_id, call, exc) from None
        posted, deadline = first, time.monotonic() + wait_pending_s
        while posted.decision_pending and (left := deadline - time.monotonic()) > 0:
            posted = _with(posted, self.get_assignment(student_id, wait_s=self._wait_slice(left)))
        if first.decision_pending and not posted.decision_pending:
            since = self.list_decisions(student_id, after=first.assignment.seq, limit=1000).items
            posted = _made(posted, [d for d in since if d.action != "override"])
            if (page := _awaited(posted)) is not None:
                posted = _judged_now(posted, self.list_trials(student_id, *page).items)
        return self._judge(student_id, posted)

    def post_trial(self, student_id: str, level: int | None, outcome: str, **fields: Any) -> TrialsPosted:
        """One trial; a continuous curriculum's may give ``level=None, difficulty=...``."""
        return self.post_trials(student_id, [Trial(level=level, outcome=outcome, **fields)])

    def get_engine(self, student_id: str) -> dict[str, Any]:
        """The student's config and engine state (``config``, ``state``, ``trial_count``, ``appended``, ``version``):
        what a client needs to run the same engine itself while the daemon is unreachable."""
        return self._run(_Requests.get_engine(student_id))

    def get_assignment(self, student_id: str, wait_s: float = 0.0) -> Assignment:
        """The assignment; ``wait_s``: if a decision is pending, wait up to that long for it (server-side)."""
        return self._run(_Requests.get_assignment(student_id, wait_s))

    def override(self, student_id: str, level: int | None, reason: str, override_id: str | None = None, *,
                 difficulty: float | None = None) -> Assignment:
        """Set the level, or (continuous curricula) the difficulty; a retry with the same override_id is
        applied once (one is made when not given)."""
        return self._run(_Requests.override(student_id, level, reason, override_id, difficulty))

    def end_block(self, student_id: str, block_end_id: str | None = None) -> Assignment:
        """The end of a block: the teacher decides now on what is pending (one is made when no id is given, so
        a retry is applied once)."""
        return self._run(_Requests.end_block(student_id, block_end_id))

    def list_trials(self, student_id: str, after: int = 0, limit: int = 100) -> Page[TrialRecord]:
        return self._run(_Requests.list_trials(student_id, after, limit))

    def iter_trials(self, student_id: str) -> Iterator[TrialRecord]:
        after = 0
        while True:
            page = self.list_trials(student_id, after, 1000)
            yield from page.items
            if page.next_after is None:
                return
            after = page.next_after

    def list_decisions(self, student_id: str, after: int | None = None, limit: int = 100, *,
                       superseded: bool = False) -> Page[Decision]:
        """The decisions in force; ``superseded``: every decision stored, those a void superseded too (in the
        order stored; ``after`` is then the page's ``next_after``)."""
        return self._run(_Requests.list_decisions(student_id, after, limit, superseded))

    def iter_decisions(self, student_id: str) -> Iterator[Decision]:
        after = None
        while True:
            page = self.list_decisions(student_id, after, 1000)
            yield from page.items
            if page.next_after is None:
                return
            after = page.next_after

    def export(self, student_id: str, what: str = "trials", format: str = "jsonl") -> str:
        return self._run(_Requests.export(student_id, what, format))

    # -- cohorts ----------------------------------------------------------------------
    def put_cohort(self, cohort_id: str, curriculum: dict[str, Any] | int, teacher: str | dict[str, Any],
                   **config: Any) -> Cohort:
        """Create or confirm a cohort (the same body again is a no-op, another ``Conflict`` cohort-exists).
        ``config``: teacher_params, estimator, decide_every, count_omission, count_abort, count_late, applies,
        refit_every (the daemon's default 5; 0: refit only when asked), metadata; those not given are left to the
        daemon's defaults. Its students: ``put_student(id, cohort=cohort_id)``."""
        return self._run(_Requests.put_cohort(cohort_id, curriculum, teacher, **config))

    def get_cohort(self, cohort_id: str) -> Cohort:
        return self._run(_Requests.get_cohort(cohort_id))

    def list_cohorts(self, after: str | None = None, limit: int = 100, archived: bool = False) -> Page[Cohort]:
        """One page of the tenant's cohorts by id (``archived``: the archived ones too); ``iter_cohorts``: all."""
        return self._run(_Requests.list_cohorts(after, limit, archived))

    def iter_cohorts(self, archived: bool = False, page_size: int = 1000) -> Iterator[Cohort]:
        """Every cohort, by id, following the pages (``page_size`` each)."""
        after = None
        while True:
            page = self.list_cohorts(after, page_size, archived)
            yield from page.items
            if page.next_after is None:
                return
            after = page.next_after

    def archive_cohort(self, cohort_id: str) -> Cohort:
        """Archive (idempotent): the cohort takes no new students; everything else stays."""
        return self._run(_Requests.archive_cohort(cohort_id))

    def unarchive_cohort(self, cohort_id: str) -> Cohort:
        return self._run(_Requests.archive_cohort(cohort_id, False))

    def get_prior(self, cohort_id: str) -> CohortPrior:
        """The cohort's learned prior: the current version, the students it was fit on, every version."""
        return self._run(_Requests.get_prior(cohort_id))

    def fit_prior(self, cohort_id: str) -> PriorVersion:
        """Fit the cohort's prior now on its finished students; the new version. ``Conflict`` too-few-finished
        (under 2) or no-belief (a teacher without one)."""
        return self._run(_Requests.fit_prior(cohort_id))

    def teachers(self) -> dict[str, Any]:
        return self._run(_Requests.teachers())

    def ready(self) -> bool:
        """True when the daemon answers /readyz with 200 (False on 503)."""
        return self._run(_Requests.ready())


class AsyncTeachdClient(_Base):
    """The same API for asyncio. Use ``async with``, or ``await aclose()``."""

    def __init__(self, url: str, key: str | None = None, *, timeout_s: float = 10.0,
                 retry: RetryPolicy = DEFAULT_RETRY, http: httpx.AsyncClient | None = None,
                 max_connections: int = 100, max_refusals: int | None = DEFAULT_MAX_REFUSALS):
        super().__init__(url, key, timeout_s, retry, max_refusals)
        self.http = http or httpx.AsyncClient(base_url=self.url, headers=self._headers, timeout=timeout_s,
                                              limits=httpx.Limits(max_connections=max_connections))

    async def __aenter__(self) -> Self:
        return self

    async def __aexit__(self, *exc) -> None:
        await self.aclose()

    async def aclose(self) -> None:
        await self.http.aclose()

    async def _run(self, call: _Call) -> Any:
        last: Exception | httpx.Response | None = None
        for attempt in range(1, self.retry.attempts + 1):
            try:
                r = await self.http.request(call.method, call.path, json=call.json, params=call.params)
            except Exception as exc:
                if not retryable_error(exc):
                    raise
                last, retry_after = exc, None
            else:
                if r.status_code in call.accept or not retryable_status(r.status_code):
                    return self._finish(call, r)
                last, retry_after = r, r.headers.get("retry-after")
            if attempt < self.retry.attempts:
                await asyncio.sleep(self.retry.delay(attempt, retry_after))
        raise self._give_up(call, last)

    async def put_student(self, student_id: str, curriculum: dict[str, Any] | int | None = None,
                          teacher: str | dict[str, Any] | None = None, **config: Any) -> Student:
        return await self._run(_Requests.put_student(student_id, curriculum, teacher, **config))

    async def get_student(self, student_id: str) -> Student:
        return await self._run(_Requests.get_student(student_id))

    async def list_students(self, after: str | None = None, limit: int = 100, archived: bool = False
                            ) -> Page[Student]:
        return await self._run(_Requests.list_students(after, limit, archived))

    async def iter_students(self, archived: bool = False) -> AsyncIterator[Student]:
        after = None
        while True:
            page = await self.list_students(after, 1000, archived)
            for item in page.items:
                yield item
            if page.next_after is None:
                return
            after = page.next_after

    async def archive_student(self, student_id: str) -> Student:
        return await self._run(_Requests.archive_student(student_id))

    async def unarchive_student(self, student_id: str) -> Student:
        return await self._run(_Requests.unarchive_student(student_id))

    async def void_trial(self, student_id: str, trial_id: str, reason: str, by: str | None = None) -> Voided:
        return await self._run(_Requests.void_trial(student_id, trial_id, reason, by))

    async def post_trials(self, student_id: str, trials: Iterable[TrialLike], *, block_end: bool = False,
                          wait_pending_s: float = DEFAULT_WAIT_PENDING_S) -> TrialsPosted:
        """``TeachdClient.post_trials``, awaited."""
        call = _Requests.post_trials(student_id, self.assignments.filled(student_id, trials), block_end)
        try:
            first = await self._run(call)
        except Conflict as exc:
            raise self._reused(student_id, call, exc) from None
        posted, deadline = first, time.monotonic() + wait_pending_s
        while posted.decision_pending and (left := deadline - time.monotonic()) > 0:
            posted = _with(posted, await self.get_assignment(student_id, wait_s=self._wait_slice(left)))
        if first.decision_pending and not posted.decision_pending:
            since = (await self.list_decisions(student_id, after=first.assignment.seq, limit=1000)).items
            posted = _made(posted, [d for d in since if d.action != "override"])
            if (page := _awaited(posted)) is not None:
                posted = _judged_now(posted, (await self.list_trials(student_id, *page)).items)
        return self._judge(student_id, posted)

    async def post_trial(self, student_id: str, level: int | None, outcome: str,
                         **fields: Any) -> TrialsPosted:
        return await self.post_trials(student_id, [Trial(level=level, outcome=outcome, **fields)])

    async def get_engine(self, student_id: str) -> dict[str, Any]:
        return await self._run(_Requests.get_engine(student_id))

    async def get_assignment(self, student_id: str, wait_s: float = 0.0) -> Assignment:
        return await self._run(_Requests.get_assignment(student_id, wait_s))

    async def override(self, student_id: str, level: int | None, reason: str,
                       override_id: str | None = None, *, difficulty: float | None = None) -> Assignment:
        return await self._run(_Requests.override(student_id, level, reason, override_id, difficulty))

    async def end_block(self, student_id: str, block_end_id: str | None = None) -> Assignment:
        return await self._run(_Requests.end_block(student_id, block_end_id))

    async def list_trials(self, student_id: str, after: int = 0, limit: int = 100) -> Page[TrialRecord]:
        return await self._run(_Requests.list_trials(student_id, after, limit))

    async def list_decisions(self, student_id: str, after: int | None = None, limit: int = 100, *,
                             superseded: bool = False) -> Page[Decision]:
        return await self._run(_Requests.list_decisions(student_id, after, limit, superseded))

    async def export(self, student_id: str, what: str = "trials", format: str = "jsonl") -> str:
        return await self._run(_Requests.export(student_id, what, format))

    async def put_cohort(self, cohort_id: str, curriculum: dict[str, Any] | int, teacher: str | dict[str, Any],
                         **config: Any) -> Cohort:
        return await self._run(_Requests.put_cohort(cohort_id, curriculum, teacher, **config))

    async def get_cohort(self, cohort_id: str) -> Cohort:
        return await self._run(_Requests.get_cohort(cohort_id))

    async def list_cohorts(self, after: str | None = None, limit: int = 100, archived: bool = False
                           ) -> Page[Cohort]:
        return await self._run(_Requests.list_cohorts(after, limit, archived))

    async def iter_cohorts(self, archived: bool = False, page_size: int = 1000) -> AsyncIterator[Cohort]:
        after = None
        while True:
            page = await self.list_cohorts(after, page_size, archived)
            for item in page.items:
                yield item
            if page.next_after is None:
                return
            after = page.next_after

    async def archive_cohort(self, cohort_id: str) -> Cohort:
        return await self._run(_Requests.archive_cohort(cohort_id))

    async def unarchive_cohort(self, cohort_id: str) -> Cohort:
        return await self._run(_Requests.archive_cohort(cohort_id, False))

    async def get_prior(self, cohort_id: str) -> CohortPrior:
        return await self._run(_Requests.get_prior(cohort_id))

    async def fit_prior(self, cohort_id: str) -> PriorVersion:
        return await self._run(_Requests.fit_prior(cohort_id))

    async def teachers(self) -> dict[str, Any]:
        return await self._run(_Requests.teachers())

    async def ready(self) -> bool:
        return await self._run(_Requests.ready())
