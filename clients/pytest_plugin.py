"""pytest fixtures for code that talks to teachd (registered by the ``pytest11`` entry point ``teachd``).

* ``teachd_server`` (session): a ``clients.testing.LocalServer``; unpacks as ``(url, key)``.
* ``teachd_client``: a ``clients.http.TeachdClient`` on it.
"""

from __future__ import annotations

import pytest

from .http import TeachdClient
from .testing import LocalServer, local_server


@pytest.fixture(scope="session")
def teachd_server() -> LocalServer:
    with local_server() as server:
        yield server


@pytest.fixture
def teachd_client(teachd_server: LocalServer) -> TeachdClient:
    with TeachdClient(teachd_server.url, teachd_server.key) as client:
        yield client
