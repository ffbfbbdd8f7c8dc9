"""The daemon's student and trial endpoints, in memory, on the real engine: for fast tests of the rig client.

``client()`` is a ``clients.http.TeachdClient`` whose transport is this fake (``httpx.MockTransport``).
``down = True`` makes every call fail as a dead server does (a connection error); ``refuse`` holds trial ids
answered with 422; ``key_ok = False`` answers 401.
"""

from __future__ import annotations

import json as jsonlib
from typing import Any

import httpx

from clients.http import TeachdClient
from clients.lab_rig.daemon import RIG_RETRY
from server.teaching.config import StudentConfig, resolve_config
from server.teaching.engine import Engine
from server.teaching.records import TrialObservation


class FakeDaemon:
    def __init__(self):
        self.students: dict[str, dict[str, Any]] = {}
        self.down = False
        self.refuse: set[str] = set()
        self.key_ok = True
        self.calls: list[tuple[str, str]] = []

    def client(self) -> TeachdClient:
        http = httpx.Client(base_url="http://fake", transport=httpx.MockTransport(self.handle))
        return TeachdClient("http://fake", retry=RIG_RETRY, http=http)

    def _answer(self, method: str, path: str, status: int, body: Any) -> httpx.Response:
        return httpx.Response(status, json=body)

    def handle(self, request: httpx.Request) -> httpx.Response:
        method, path = request.method, request.url.path
        json = jsonlib.loads(request.content) if request.content else None
        self.calls.append((method, path))
        if self.down:
            raise httpx.ConnectError("connection refused", request=request)
        if not self.key_ok:
            return self._answer(method, path, 401, {"detail": "unknown key", "code": "unauthorized"})
        parts = path.strip("/").split("/")
        sid = parts[2]
        s = self.students.get(sid)
        if method == "PUT":
            if s is not None:
                same = s["body"] == json
                return self._answer(method, path, 200 if same else 409, self._public(sid) if same else
                                    {"detail": "another config"})
            body = {k: v for k, v in json.items() if k != "metadata" and v is not None}
            body.setdefault("seed", 7)
            engine = Engine(resolve_config(StudentConfig(**body)))
            first, state = engine.start()
            self.students[sid] = {"body": json, "engine": engine, "state": state, "trials": {}, "order": [],
                                  "decisions": [first.as_dict()]}
            return self._answer(method, path, 201, self._public(sid))
        if s is None:
            return self._answer(method, path, 404, {"detail": f"no student {sid}"})
        if method == "GET":
            return self._answer(method, path, 200, self._public(sid))
        trials = json["trials"]
        if any(t["trial_id"] in self.refuse for t in trials):
            return self._answer(method, path, 422, {"detail": "refused trial"})
        new = [t for t in trials if t["trial_id"] not in s["trials"]]
        for t in new:
            s["trials"][t["trial_id"]] = t
            s["order"].append(t["trial_id"])
        result = s["engine"].observe(s["state"], [TrialObservation(t["level"], t["outcome"]) for t in new])
        s["state"] = result.state
        s["decisions"].extend(d.as_dict() for d in result.decisions)
        return self._answer(method, path, 200, {"accepted": len(new), "duplicates": len(trials) - len(new),
                                                "counted": len(new),
                                                "decisions": [d.as_dict() for d in result.decisions],
                                                "assignment": self._assignment(s)})

    def _assignment(self, s) -> dict[str, Any]:
        last = s["state"]["last"]
        keys = ("level", "previous_level", "estimate", "seq", "graduated", "trial_count")
        return {**{k: last[k] for k in keys}, "decision": last["action"]}

    def _public(self, sid: str) -> dict[str, Any]:
        s = self.students[sid]
        body = s["body"]
        return {"student_id": sid, "curriculum": body["curriculum"], "teacher": body["teacher"],
                "estimator": None, "decide_every": body.get("decide_every", 3), "seed": body.get("seed") or 7,
                "metadata": {},
                "config_sha256": "0" * 64, "archived": False, "version": 1, "trial_count": len(s["order"]),
                "assignment": self._assignment(s)}
