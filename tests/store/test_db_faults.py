"""Database faults at the store: what a caller is told when the database is locked, partitioned, or cut off
in the middle of a COMMIT (issue 13, B, C, E). The network faults go through ``tests.chaos.proxy``."""

from __future__ import annotations

import concurrent.futures
import logging
import subprocess
import sys
import time
from contextlib import contextmanager

import pytest
from sqlalchemy import text
from sqlalchemy.engine import make_url

from server.service import SyncTeaching
from server.store import DatabaseOptions, NewTrial, OutcomeUnknown, Store, StoreError, Unavailable
from server.teaching.engine import StudentConfig
from tests.chaos.proxy import FaultProxy

from .backends import postgres_schema_url
from .helpers import HOLD_SQLITE_LOCK

CONFIG = StudentConfig.model_validate({"curriculum": {"kind": "discrete", "levels": 5},
                                       "teacher": {"name": "incremental"}, "seed": 1})
# Short timeouts: a call with no answer gives up 2 s (the grace) after the 1 s statement timeout.
FAST = DatabaseOptions(connect_timeout_s=2, statement_timeout_s=1.0, pool_size=2, max_overflow=0)
BOUND_S = FAST.call_timeout_s + 2.0  # the deadline, and a margin for a slow machine


def count_trials(store: Store) -> int:
    with store.db.read() as conn:
        return conn.execute(text("SELECT count(*) FROM trials")).scalar_one()


def within(seconds: float, fn, *args):
    """``fn(*args)``'s result or exception, or a failure (not a hang) if it takes longer than ``seconds``."""
    pool = concurrent.futures.ThreadPoolExecutor(1)
    future = pool.submit(fn, *args)
    try:
        return future.result(seconds)
    except concurrent.futures.TimeoutError:
        pytest.fail(f"no answer within {seconds} s: the call hangs")
    finally:
        pool.shutdown(wait=False)


@contextmanager
def proxied_postgres():
    """(a store reached through a ``FaultProxy``, the proxy, the SyncTeaching over it, a tenant)."""
    with postgres_schema_url() as url, FaultProxy(make_url(url).port or 5432) as proxy:
        setup = Store(url)
        setup.migrate()
        setup.close()
        store = Store(make_url(url).set(host="127.0.0.1", port=proxy.port).render_as_string(False), FAST)
        teaching = SyncTeaching(store)
        try:
            yield store, proxy, teaching, store.ensure_tenant("lab")
        finally:
            proxy.restore()
            teaching.close()
            store.close()


# -- B: a write cut off after it reached the server ------------------------------------------------------------
@pytest.mark.postgres
def test_a_post_cut_off_after_its_statement_ran_is_outcome_unknown_and_a_retry_is_acknowledged():
    with proxied_postgres() as (store, proxy, teaching, tenant):
        teaching.create_student(tenant, "s", CONFIG, {})
        first = NewTrial(trial_id="t1", level=1, outcome="success", params={"mark": "cut-here-b1"})
        proxy.cut_reply_to(b"cut-here-b1")  # only the append's statement carries params (the head read has ids)
        with pytest.raises(StoreError) as caught:
            teaching.post_trials(tenant, "s", [first])
        assert proxy.cuts == 1
        assert caught.value.code == "outcome-unknown", caught.value.message  # it was "nothing was written"
        assert count_trials(store) == 1  # stored all the same
        again = teaching.post_trials(tenant, "s", [first])
        assert (again.accepted, again.duplicates) == (0, 1) and count_trials(store) == 1


@pytest.mark.postgres
def test_a_transaction_cut_off_at_commit_is_outcome_unknown():
    with proxied_postgres() as (store, proxy, teaching, tenant):
        teaching.create_student(tenant, "s", CONFIG, {})
        trial = NewTrial(trial_id="t1", level=1, outcome="success")
        proxy.cut_reply_to(b"COMMIT\x00")  # the server commits; its answer never arrives
        with pytest.raises(OutcomeUnknown):
            store.write(store.append_tx(tenant, "s", [(trial, trial.body_sha256())], False))
        assert proxy.cuts == 1 and count_trials(store) == 1
        # Failing before the COMMIT is still "nothing was written", and true.
        other = NewTrial(trial_id="t2", level=1, outcome="success", params={"mark": "cut-here-b2"})
        proxy.cut_reply_to(b"cut-here-b2")  # the INSERT's answer: the transaction dies uncommitted
        with pytest.raises(Unavailable) as caught:
            store.write(store.append_tx(tenant, "s", [(other, other.body_sha256())], False))
        assert caught.value.code == "database-unavailable" and count_trials(store) == 1


# -- the database restarted: connections reset -------------------------------------------------------------------
@pytest.mark.postgres
def test_after_the_database_comes_back_the_first_calls_succeed():
    with proxied_postgres() as (store, proxy, teaching, tenant):
        teaching.create_student(tenant, "s", CONFIG, {})
        teaching.post_trials(tenant, "s", [NewTrial(trial_id="t1", level=1, outcome="success")])
        store.check_schema()  # a pooled connection, and the trial post's idle ones, all open
        proxy.refuse()  # every open connection reset, as a restart or a failover does
        proxy.restore()
        assert store.check_schema()  # the pooled connection fails its ping and is replaced, unseen
        posted = teaching.post_trials(tenant, "s", [NewTrial(trial_id="t2", level=1, outcome="success")])
        assert posted.accepted == 1  # the dead idle connection is found without a round trip, not written on


# -- E: a partition (packets held, not refused) -----------------------------------------------------------------
@pytest.mark.postgres
def test_a_partition_gives_unavailable_within_the_deadline_then_recovers():
    with proxied_postgres() as (store, proxy, teaching, tenant):
        teaching.create_student(tenant, "s", CONFIG, {})
        proxy.hold()
        t0 = time.monotonic()
        with pytest.raises(Unavailable):  # a pooled connection (SQLAlchemy, a pool thread)
            within(BOUND_S, store.check_schema)
        with pytest.raises(Unavailable):  # the trial post's statements (psycopg async, the event loop)
            within(BOUND_S, teaching.post_trials, tenant, "s", [NewTrial(trial_id="p", level=1, outcome="success")])
        elapsed = time.monotonic() - t0
        assert elapsed < 2 * BOUND_S, elapsed
        proxy.restore()
        assert within(BOUND_S, store.check_schema)
        posted = within(BOUND_S, teaching.post_trials, tenant, "s", [NewTrial(trial_id="p", level=1,
                                                                               outcome="success")])
        assert posted.accepted + posted.duplicates == 1


@pytest.mark.postgres
def test_a_connection_into_a_partition_gives_up_after_the_connect_timeout():
    with proxied_postgres() as (store, proxy, _teaching, _tenant):
        store.db.engine.dispose()  # no pooled connection left: the next call connects
        proxy.hold()
        with pytest.raises(Unavailable):
            within(BOUND_S, store.check_schema)


# -- C: SQLite locked by another process ------------------------------------------------------------------------


@contextmanager
def locked_by_another_process(path, seconds: float):
    holder = subprocess.Popen([sys.executable, "-c", HOLD_SQLITE_LOCK, str(path), str(seconds)], stdout=subprocess.PIPE,
                              text=True)
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "locked"
        yield holder
    finally:
        holder.kill()
        holder.wait(10)


def test_sqlite_locked_by_another_process_is_unavailable_through_the_writer_and_logs_no_error(tmp_path, caplog):
    store = Store(f"sqlite:///{tmp_path / 'teachd.db'}", DatabaseOptions(sqlite_busy_timeout_s=0.3))
    store.migrate()
    tenant = store.ensure_tenant("lab")
    teaching = SyncTeaching(store)
    try:
        teaching.create_student(tenant, "s", CONFIG, {})
        trial = NewTrial(trial_id="t1", level=1, outcome="success")
        tx = store.append_tx(tenant, "s", [(trial, trial.body_sha256())], False)
        with caplog.at_level(logging.WARNING), locked_by_another_process(tmp_path / "teachd.db", 30):
            with pytest.raises(Unavailable) as caught:  # the writer itself: was sqlite3.OperationalError
                store.writer.run(tx)
            assert "locked" in caught.value.message
            with pytest.raises(Unavailable):
                teaching.post_trials(tenant, "s", [trial])
        assert not [r for r in caplog.records if r.levelno >= logging.ERROR], "a busy database is no bug"
        posted = teaching.post_trials(tenant, "s", [trial])  # the lock is gone: the same trial goes in
        assert posted.accepted == 1
    finally:
        teaching.close()
        store.close()
