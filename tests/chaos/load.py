"""A bounded load of trial posts and its exact accounting by trial id, for the chaos tests.

``TrialLoad`` runs ``clients`` threads against a real server, each posting one new trial id at a time to its
own student (or to a shared one) until stopped, and records every answer. ``Accounting`` compares what was
acknowledged with what the database holds afterwards:

* acknowledged (a 200) ⊆ stored: *lost* counts the acknowledged ids missing;
* no id stored twice: *doubled*;
* an id answered ``database-unavailable`` ("nothing was written") must not be stored: *lied*;
* the stored ids not acknowledged are all ids answered ``outcome-unknown`` or ``shutting-down`` (a graceful
  stop cut the request short) or given no answer (a timeout, or the connection lost: a server killed);
* every answer is a 200 or a documented 503 (with Retry-After): *undocumented* counts the others (a 500...).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

import httpx
from sqlalchemy import text

from server.store import Store

DOCUMENTED_503 = {"database-unavailable", "outcome-unknown", "shutting-down"}
UNKNOWN_OUTCOME = {"outcome-unknown", "shutting-down"}
STUDENT = {"curriculum": {"kind": "discrete", "levels": 5}, "teacher": {"name": "incremental"}, "seed": 1}


def mark(trial_id: str) -> str:
    return f"mark-{trial_id}-"


@dataclass
class Answer:
    trial_id: str
    status: int | None  # None: no answer (within the client's timeout, or the connection was lost)
    code: str | None  # the problem's code; with no answer, None (a timeout) or "connection-lost"
    retry_after: str | None
    started: float
    seconds: float


@dataclass
class TrialLoad:
    url: str
    key: str
    clients: int = 8
    #: Students the clients share (client i posts to student i mod students); None: one each. Shared, posts
    #: race for a student's head and take the durable-first path (``server.service.trials``) too.
    students: int | None = None
    timeout_s: float = 15.0
    pause_after_503_s: float = 0.1
    answers: list[Answer] = field(default_factory=list)

    def __post_init__(self) -> None:
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._threads = [threading.Thread(target=self._client, args=(i,), daemon=True) for i in range(self.clients)]

    def create_students(self) -> None:
        with httpx.Client(base_url=self.url, headers=self._headers(), timeout=self.timeout_s) as http:
            for i in range(self.students or self.clients):
                r = http.put(f"/v1/students/s{i}", json=STUDENT)
                assert r.status_code in (200, 201), r.text

    def start(self) -> None:
        for t in self._threads:
            t.start()

    def stop(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(self.timeout_s + 5)
            assert not t.is_alive(), "a client is stuck past its timeout"

    def wait_for_answers(self, prefix: str, count: int, timeout_s: float) -> int:
        """Wait until ``count`` answers to ids starting with ``prefix`` are in; how many there are then."""
        deadline = time.monotonic() + timeout_s
        while True:
            with self._lock:
                n = sum(a.trial_id.startswith(prefix) for a in self.answers)
            if n >= count:
                return n
            assert time.monotonic() < deadline, f"fewer than {count} answers to {prefix}* in {timeout_s} s"
            time.sleep(0.05)

    def first_200_after(self, t: float) -> float | None:
        """Seconds from ``t`` to the end of the first 200 answer that started after ``t``."""
        ends = [a.started + a.seconds for a in self.answers if a.status == 200 and a.started >= t]
        return min(ends) - t if ends else None

    def _headers(self) -> dict[str, str]:
        return {"Authorization": f"Bearer {self.key}"}

    def _client(self, i: int) -> None:
        with httpx.Client(base_url=self.url, headers=self._headers(), timeout=self.timeout_s) as http:
            n = 0
            while not self._stop.is_set():
                n += 1
                trial_id = f"c{i}-{n}"
                # A mark only the write carries (the head read sends ids, not params): ``FaultProxy.cut_reply_to``
                body = {"trials": [{"trial_id": trial_id, "level": 1, "outcome": "success",
                                    "params": {"mark": mark(trial_id)}}]}
                started = time.monotonic()
                try:
                    r = http.post(f"/v1/students/s{i % (self.students or self.clients)}/trials", json=body)
                    status, code = r.status_code, (r.json().get("code") if r.status_code != 200 else None)
                    retry_after = r.headers.get("retry-after")
                except httpx.TimeoutException:
                    status = code = retry_after = None
                except httpx.TransportError:  # refused, reset, closed before an answer: a process fault
                    status, code, retry_after = None, "connection-lost", None
                with self._lock:
                    self.answers.append(Answer(trial_id, status, code, retry_after, started,
                                               time.monotonic() - started))
                if status != 200:
                    self._stop.wait(self.pause_after_503_s)


@dataclass
class Accounting:
    clients: int
    answers: int
    acknowledged: int
    stored: int
    lost: int
    doubled: int
    lied: int
    unexplained: int
    undocumented: int
    by_answer: dict[str, int]
    longest_s: float

    @classmethod
    def of(cls, load: TrialLoad, db_url: str) -> Accounting:
        store = Store(db_url)
        try:
            with store.db.read() as conn:
                rows = conn.execute(text("SELECT trial_id, count(*) FROM trials GROUP BY trial_id")).all()
        finally:
            store.close()
        stored = {tid for tid, _ in rows}
        acked = {a.trial_id for a in load.answers if a.status == 200}
        unknown = {a.trial_id for a in load.answers if a.status is None or a.code in UNKNOWN_OUTCOME}
        nothing = {a.trial_id for a in load.answers if a.code == "database-unavailable"}
        by_answer: dict[str, int] = {}
        undocumented = 0
        for a in load.answers:
            name = (a.code or "timeout") if a.status is None else str(a.status) + (f" {a.code}" if a.code else "")
            by_answer[name] = by_answer.get(name, 0) + 1
            documented = a.status == 200 or (a.status == 503 and a.code in DOCUMENTED_503 and a.retry_after)
            undocumented += not documented and a.status is not None
        return cls(clients=load.clients, answers=len(load.answers), acknowledged=len(acked), stored=len(stored),
                   lost=len(acked - stored), doubled=sum(n > 1 for _, n in rows), lied=len(nothing & stored),
                   unexplained=len(stored - acked - unknown), undocumented=undocumented, by_answer=by_answer,
                   longest_s=max((a.seconds for a in load.answers), default=0.0))

    def check(self) -> None:
        assert self.acknowledged > 0, self
        assert self.lost == 0, f"acknowledged trials missing: {self}"
        assert self.doubled == 0, self
        assert self.lied == 0, f"answered 'nothing was written' but stored: {self}"
        assert self.unexplained == 0, f"stored without an acknowledgement or an outcome-unknown: {self}"
        assert self.undocumented == 0, f"answers other than 200 and the documented 503s: {self}"
