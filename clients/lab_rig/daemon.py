"""The rig's view of the daemon: the three calls it makes and the two ways they fail.

``Link`` wraps the HTTP client (``clients.http``) so that the rest of the rig
client sees only:

* ``Unavailable``: no answer worth acting on (no connection, timeout, 5xx,
  429). The trials stay spooled and are tried again later.
* ``Refused(status, detail)``: the daemon answered no (4xx). Retrying the
  same request will not help; the caller decides what to set aside.

The client is built with a short timeout and few retries of its own: a rig
must get its answer (or the last known level) quickly, and the spool, not the
HTTP client, is what keeps trials until the daemon is back.
"""

from __future__ import annotations

import logging
from typing import Any

import httpx

log = logging.getLogger(__name__)


class Unavailable(RuntimeError):
    """The daemon did not answer usefully; try again later."""


class Refused(RuntimeError):
    """The daemon answered with a 4xx: ``status`` and its problem ``detail``."""

    def __init__(self, status: int, detail: str, code: str | None = None):
        super().__init__(f"{status}: {detail}")
        self.status, self.detail, self.code = status, detail, code


class RecordConflict(ValueError):
    """A record whose trial id the spool already holds with other fields."""


def make_client(url: str, key: str | None, timeout_s: float = 5.0) -> httpx.Client:
    headers = {"Authorization": f"Bearer {key}"} if key else {}
    return httpx.Client(base_url=url.rstrip("/"), headers=headers, timeout=timeout_s)


class Link:
    def __init__(self, client: Any):
        self.client = client

    def _call(self, method: str, path: str, body: Any = None) -> dict[str, Any]:
        try:
            r = self.client.request(method, path, json=body)
        except httpx.HTTPError as exc:
            raise Unavailable(f"{method} {path}: {type(exc).__name__}: {exc}") from None
        if r.status_code < 400:
            return r.json()
        if r.status_code >= 500 or r.status_code == 429:
            raise Unavailable(f"{method} {path}: {r.status_code}")
        try:
            problem = r.json()
            detail, code = str(problem.get("detail") or r.text), problem.get("code")
        except ValueError:
            detail, code = r.text[:500], None
        raise Refused(r.status_code, detail, code)

    def put_student(self, student_id: str, body: dict[str, Any]) -> dict[str, Any]:
        return self._call("PUT", f"/v1/students/{student_id}", body)

    def get_student(self, student_id: str) -> dict[str, Any]:
        return self._call("GET", f"/v1/students/{student_id}")

    def post_trials(self, student_id: str, trials: list[dict[str, Any]]) -> dict[str, Any]:
        return self._call("POST", f"/v1/students/{student_id}/trials", {"trials": trials})

    def close(self) -> None:
        self.client.close()
