"""Where the tracker's outcomes go and its levels come from: the daemon, or the engine in this process.

Both links take the same student description (the body of
``PUT /v1/students/{id}``: curriculum, teacher, estimator, ``decide_every``,
seed) and give the same decisions for the same trials, because the in-process
link runs the daemon's own engine (``server.teaching.engine.Engine``: blocks of
``decide_every`` counted trials, ``off_level`` trials recorded but not counted).

* ``HttpLink(url, key, student_id, spec)``: ``PUT /v1/students/{id}`` on
  ``open``; ``POST .../trials`` (``{"trials": [{trial_id, level, outcome}]}``,
  at most 1000 a request) on ``post``. Retries connection errors and 5xx with
  the same trial ids, which the daemon applies once.
* ``InProcessLink(spec)``: no daemon, for quick runs and tests.

A link is used from one thread at a time (the poster's).
"""

from __future__ import annotations

import logging
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any

log = logging.getLogger(__name__)

MAX_BATCH = 1000


@dataclass(frozen=True)
class Assignment:
    """The decision in force (the daemon's ``AssignmentPublic``, the fields the tracker uses)."""

    level: int
    decision: str = "init"
    seq: int = 0
    graduated: bool = False
    estimate: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def of(cls, doc: dict[str, Any]) -> Assignment:
        return cls(level=int(doc["level"]), decision=str(doc.get("decision", "init")), seq=int(doc.get("seq", 0)),
                   graduated=bool(doc.get("graduated", False)), estimate=dict(doc.get("estimate") or {}))


class LinkError(RuntimeError):
    """The teacher refused a request (a 4xx): retrying the same request will not help."""


class TeacherLink(ABC):
    @abstractmethod
    def open(self) -> Assignment:
        """Create or confirm the student; its current assignment."""

    @abstractmethod
    def post(self, trials: list[dict[str, Any]]) -> Assignment:
        """Record trials (``trial_id``, ``level``, ``outcome``) in order; the assignment after them."""

    def close(self) -> None:
        pass


class InProcessLink(TeacherLink):
    """The daemon's engine, run here: same decisions, no HTTP, no storage (trial ids deduplicated in memory)."""

    def __init__(self, spec: dict[str, Any]):
        from server.teaching.engine import Engine, StudentConfig, resolve_config

        body = {k: v for k, v in spec.items() if k != "metadata"}
        self.engine = Engine(resolve_config(StudentConfig(**body)))
        self.state: dict[str, Any] | None = None
        self.trials: list[dict[str, Any]] = []  # the transcript, as posted
        self.decisions: list[dict[str, Any]] = []
        self._seen: set[str] = set()

    def open(self) -> Assignment:
        if self.state is None:
            first, self.state = self.engine.start()
            self.decisions.append(first.as_dict())
        return self._assignment()

    def post(self, trials):
        from server.teaching.engine import TrialObservation

        if self.state is None:
            self.open()
        new = [t for t in trials if t["trial_id"] not in self._seen]
        self._seen.update(t["trial_id"] for t in new)
        result = self.engine.observe(self.state, [TrialObservation(int(t["level"]), t["outcome"]) for t in new])
        self.state = result.state
        self.trials.extend(new)
        self.decisions.extend(d.as_dict() for d in result.decisions)
        return self._assignment()

    def snapshot(self) -> dict[str, Any]:
        """Everything needed to continue after a restart (JSON)."""
        return {"state": self.state, "trials": self.trials, "decisions": self.decisions}

    def restore(self, doc: dict[str, Any]) -> None:
        self.state, self.trials, self.decisions = doc["state"], list(doc["trials"]), list(doc["decisions"])
        self._seen = {t["trial_id"] for t in self.trials}

    def _assignment(self) -> Assignment:
        last = self.state["last"]
        return Assignment(level=last["level"], decision=last["action"], seq=last["seq"],
                          graduated=last["graduated"], estimate=last["estimate"])


class HttpLink(TeacherLink):
    """The daemon over HTTP (the API of issue 4), with retries that are safe by construction."""

    def __init__(self, url: str, key: str | None, student_id: str, spec: dict[str, Any], *,
                 timeout_s: float = 30.0, attempts: int = 8):
        import httpx

        headers = {"Authorization": f"Bearer {key}"} if key else {}
        self.client = httpx.Client(base_url=url.rstrip("/"), headers=headers, timeout=timeout_s)
        self.student_id, self.spec, self.attempts = student_id, spec, attempts

    def _request(self, method: str, path: str, body: Any = None) -> dict[str, Any]:
        import httpx

        delay = 0.1
        for attempt in range(1, self.attempts + 1):
            try:
                r = self.client.request(method, path, json=body)
            except httpx.TransportError as exc:
                if attempt == self.attempts:
                    raise
                log.warning("teachd %s %s: %s; retry %d in %.1fs", method, path, exc, attempt, delay)
            else:
                if r.status_code < 400:
                    return r.json()
                if r.status_code < 500:
                    raise LinkError(f"teachd {method} {path}: {r.status_code} {r.text[:500]}")
                if attempt == self.attempts:
                    r.raise_for_status()
                log.warning("teachd %s %s: %d; retry %d in %.1fs", method, path, r.status_code, attempt, delay)
            time.sleep(delay)
            delay = min(delay * 2, 5.0)
        raise AssertionError("unreachable")

    def open(self) -> Assignment:
        doc = self._request("PUT", f"/v1/students/{self.student_id}", self.spec)
        return Assignment.of(doc["assignment"])

    def post(self, trials):
        doc = None
        for i in range(0, len(trials), MAX_BATCH):
            doc = self._request("POST", f"/v1/students/{self.student_id}/trials",
                                {"trials": trials[i:i + MAX_BATCH]})
        if doc is None:
            return self.assignment()
        return Assignment.of(doc["assignment"])

    def assignment(self) -> Assignment:
        return Assignment.of(self._request("GET", f"/v1/students/{self.student_id}/assignment"))

    def trials_stored(self) -> int:
        """How many trials the daemon holds for this student."""
        return int(self._request("GET", f"/v1/students/{self.student_id}")["trial_count"])

    def close(self) -> None:
        self.client.close()
