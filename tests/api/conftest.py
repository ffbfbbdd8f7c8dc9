"""Fixtures of the API suite: a real ``teachd serve`` process per backend (``clients.testing.local_server``)."""

from __future__ import annotations

import httpx
import pytest

from clients.http import TeachdClient
from clients.testing import local_server
from tests.store.backends import BACKENDS, postgres_schema_url


def serve(backend: str, **kw):
    """A context manager: a local server on a fresh SQLite file or a fresh PostgreSQL schema."""
    if backend == "sqlite":
        return local_server(**kw)

    class _OnPostgres:
        def __enter__(self):
            self._schema = postgres_schema_url()
            url = self._schema.__enter__()
            self._server = local_server(db_url=url, **kw)
            return self._server.__enter__()

        def __exit__(self, *exc):
            try:
                self._server.__exit__(*exc)
            finally:
                self._schema.__exit__(*exc)
    return _OnPostgres()


@pytest.fixture(scope="module", params=BACKENDS)
def server(request):
    with serve(request.param) as s:
        yield s


@pytest.fixture
def client(server):
    with TeachdClient(server.url, server.key) as c:
        yield c


def http_client(server, timeout_s: float = 30.0) -> httpx.Client:
    """A plain HTTP client on ``server``, with its key."""
    return httpx.Client(base_url=server.url, headers={"Authorization": f"Bearer {server.key}"}, timeout=timeout_s)


@pytest.fixture
def http(server, request):
    """``http_client`` on the module's server; a test module's ``HTTP_TIMEOUT_S`` sets its timeout (30 s)."""
    with http_client(server, getattr(request.module, "HTTP_TIMEOUT_S", 30.0)) as c:
        yield c
