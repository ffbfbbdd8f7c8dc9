"""The databases every storage test runs on: SQLite (always) and PostgreSQL (when there is one).

PostgreSQL comes from ``TEACHD_TEST_POSTGRES_URL``. Unset: its tests skip,
saying so. Set but unreachable: they skip too, except under CI (``CI`` set),
where a PostgreSQL that should be there and is not is a failure, not a skip.
Each test gets its own schema (``teachd_t_<random>``), dropped afterwards, so
a second run (or a concurrent one) starts clean.
"""

from __future__ import annotations

import os
import uuid
from contextlib import contextmanager
from urllib.parse import quote

import pytest

ENV = "TEACHD_TEST_POSTGRES_URL"
BACKENDS = ["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)]


def _admin_url() -> str:
    url = os.environ.get(ENV)
    if not url:
        pytest.skip(f"PostgreSQL tests need {ENV} (e.g. postgresql+psycopg://postgres@127.0.0.1:5432/test)")
    return url


def _connect(url: str):
    import psycopg
    from sqlalchemy.engine import make_url

    u = make_url(url)
    try:
        return psycopg.connect(host=u.host or "localhost", port=u.port or 5432, user=u.username,
                               password=u.password, dbname=u.database, connect_timeout=3, autocommit=True)
    except psycopg.OperationalError as exc:
        message = f"PostgreSQL at {u.render_as_string(hide_password=True)} is unreachable: {exc}".strip()
        if os.environ.get("CI"):
            pytest.fail(f"{message} (CI is set: the PostgreSQL tests must run)")
        pytest.skip(message)


@contextmanager
def postgres_schema_url():
    """A URL whose connections use a fresh schema (search_path), dropped on exit."""
    url = _admin_url()
    schema = f"teachd_t_{uuid.uuid4().hex[:12]}"
    with _connect(url) as conn:
        conn.execute(f'CREATE SCHEMA "{schema}"')
    sep = "&" if "?" in url else "?"
    try:
        yield f"{url}{sep}options={quote(f'-csearch_path={schema}')}"
    finally:
        with _connect(url) as conn:
            conn.execute(f'DROP SCHEMA IF EXISTS "{schema}" CASCADE')


@contextmanager
def database_url(backend: str, tmp_path):
    if backend == "sqlite":
        yield f"sqlite:///{tmp_path / 'teachd.db'}"
    else:
        with postgres_schema_url() as url:
            yield url
