"""A real ``teachd serve`` with two tenants' students, and a headless Chromium (skipped, saying why, without one)."""

from __future__ import annotations

import pytest

from clients.http import TeachdClient
from clients.testing import local_server

from .browser import Browser


@pytest.fixture(scope="module")
def lab():
    """A server; tenant ``lab`` (an admin key, a read key) with students m1, m2; tenant ``other`` with o1."""
    with local_server(tenant="lab") as server:
        read_key = server.create_key("lab", "viewer", scope="read")
        other_key = server.create_key("other", "other lab")
        with TeachdClient(server.url, server.key) as c:
            for sid, line in (("m1", "A"), ("m2", "B")):
                c.put_student(sid, 5, "incremental", decide_every=1, metadata={"line": line, "rig": "rig-1"})
        with TeachdClient(server.url, other_key) as c:
            c.put_student("o1", 5, "incremental", decide_every=1, metadata={"line": "secret"})
        server.read_key, server.other_key = read_key, other_key
        yield server


@pytest.fixture(scope="module")
def chromium():
    binary = Browser.find()
    if binary is None:
        pytest.skip("no Chromium for the browser tests: `apt-get install -y chromium` (or set TEACHD_CHROMIUM)")
    return binary


@pytest.fixture
def browser(chromium):
    with Browser(chromium) as b:
        yield b
