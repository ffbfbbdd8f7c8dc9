"""Fixtures of the shared storage suite: every test runs once per backend (``backends.BACKENDS``)."""

import pytest

from server.service import SyncTeaching
from server.store import Store

from .backends import BACKENDS, database_url


@pytest.fixture(params=BACKENDS)
def db_url(request, tmp_path):
    with database_url(request.param, tmp_path) as url:
        yield url


@pytest.fixture
def store(db_url):
    s = Store(db_url)
    s.migrate()
    yield s
    s.close()


@pytest.fixture
def tenant(store):
    return store.ensure_tenant("lab")


@pytest.fixture
def teaching(store):
    """The use cases over the same store, for synchronous tests."""
    t = SyncTeaching(store)
    yield t
    t.close()
