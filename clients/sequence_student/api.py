"""The calls the simulated students make (temporary shim until clients.http lands)."""

from __future__ import annotations

from typing import Any, Self

import httpx


class AsyncApi:
    def __init__(self, url: str, key: str | None, max_connections: int = 32, timeout_s: float = 60.0):
        headers = {"Authorization": f"Bearer {key}"} if key else {}
        self.client = httpx.AsyncClient(base_url=url.rstrip("/"), headers=headers, timeout=timeout_s,
                                        limits=httpx.Limits(max_connections=max_connections))

    async def __aenter__(self) -> Self:
        return self

    async def __aexit__(self, *exc) -> None:
        await self.client.aclose()

    async def _call(self, method: str, path: str, body: Any = None) -> dict[str, Any]:
        r = await self.client.request(method, path, json=body)
        r.raise_for_status()
        return r.json()

    async def put_student(self, student_id: str, body: dict[str, Any]) -> dict[str, Any]:
        return await self._call("PUT", f"/v1/students/{student_id}", body)

    async def post_trials(self, student_id: str, trials: list[dict[str, Any]]) -> dict[str, Any]:
        return await self._call("POST", f"/v1/students/{student_id}/trials", {"trials": trials})


class Api:
    """Sync reads for plots."""

    def __init__(self, url: str, key: str | None, timeout_s: float = 30.0):
        headers = {"Authorization": f"Bearer {key}"} if key else {}
        self.client = httpx.Client(base_url=url.rstrip("/"), headers=headers, timeout=timeout_s)

    def __enter__(self) -> Api:
        return self

    def __exit__(self, *exc) -> None:
        self.client.close()

    def _get(self, path: str, params: dict | None = None) -> dict[str, Any]:
        r = self.client.get(path, params=params)
        r.raise_for_status()
        return r.json()

    def get_student(self, student_id: str) -> dict[str, Any]:
        return self._get(f"/v1/students/{student_id}")

    def list_decisions(self, student_id: str, after: int | None = None, limit: int = 100) -> dict[str, Any]:
        params = {"limit": limit} | ({"after": after} if after is not None else {})
        return self._get(f"/v1/students/{student_id}/decisions", params)
