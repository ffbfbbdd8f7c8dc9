"""The storage contract of teachd, on SQLAlchemy 2 (SQLite or PostgreSQL).

Contract (the shared suite in ``tests/store`` checks it on every backend):

* **One transaction per call.** Every method either commits all it writes or
  nothing: a refusal (``StoreError``) or any failure leaves no row behind.
* **Per-student serialisation.** Writes to one student run one at a time with
  that student's rows locked (``writer``: row locks on PostgreSQL, the one
  group-committing writer on SQLite), and read the state under the lock. Concurrent posts for one student therefore never lose an update, and
  their trials enter the transcript in one order, the order of ``seq``.
  Students never wait for one another on PostgreSQL.
* **Idempotent trials.** A trial id already stored for the student is
  acknowledged (counted in ``duplicates``) and not applied again; the same id
  with a different body is a ``Conflict`` and nothing of the batch is written.
* **The transcript decides.** Decisions are the engine's on the stored
  transcript; ``replay`` recomputes them and the snapshot from the trials and
  overrides alone, and reports any difference.
* **Tenant isolation.** Every student call takes the tenant; a student of
  another tenant is ``NotFound``, exactly as one that does not exist.
* **Returned records are copies** and never change (``records``).
* **Thread-safe.** One ``Store`` serves all threads of a process. Nothing read
  is cached across calls except engines, which depend on the config alone
  (keyed by its hash); state is always read under the lock.
"""

from __future__ import annotations

import json
import logging
import math
import time
from collections import OrderedDict
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import replace
from datetime import UTC, datetime
from threading import Lock
from typing import Any, NamedTuple, TypeVar

from sqlalchemy import Connection, Row, and_, bindparam, func, insert, select, update
from sqlalchemy.dialects import postgresql, sqlite
from sqlalchemy.exc import DataError, DBAPIError, OperationalError
from sqlalchemy.exc import TimeoutError as PoolTimeout

from .. import metrics
from ..teaching.engine import (
    BLOCK_END,
    ConfigError,
    DecisionRecord,
    Engine,
    Override,
    StateError,
    StudentConfig,
    TrialObservation,
    resolve_config,
)
from . import keys as keyring
from . import migrate
from .database import DEFAULT_OPTIONS, Database, DatabaseOptions
from .errors import Conflict, InvalidInput, NotFound, StoreError, Unavailable
from .models import ApiKey, Decision, Student, StudentState, Tenant, Trial
from .prepared import Prepared
from .records import (
    Assignment,
    CreatedKey,
    DecisionEntry,
    KeyInfo,
    NewTrial,
    Page,
    Principal,
    ReplayReport,
    StudentRecord,
    TrialRecord,
    TrialsPosted,
    canonical_json,
    sha256_of,
)
from .writer import Tx, writer_for

log = logging.getLogger(__name__)

S, ST, T, D = Student.__table__, StudentState.__table__, Trial.__table__, Decision.__table__
MAX_PAGE = 1000
_ENGINE_CACHE_SIZE = 1024
R = TypeVar("R")


def _now() -> datetime:
    return datetime.now(UTC)


class Store:
    """See the module docstring for the contract."""

    def __init__(self, url: str, options: DatabaseOptions = DEFAULT_OPTIONS):
        self.db = Database(url, options)
        self.writer = writer_for(self.db)
        self._hot = _HotPath(self.db.engine.dialect, self.db.locks_rows)
        self._engines: OrderedDict[str, Engine] = OrderedDict()
        self._engines_lock = Lock()

    @property
    def dialect(self) -> str:
        return self.db.dialect

    def close(self) -> None:
        self.writer.close()
        self.db.dispose()

    # -- running writes ----------------------------------------------------------
    def write(self, tx: Tx[R]) -> R:
        """Run a transaction function (``*_tx`` methods build them) and return its result once committed."""
        with self._guard():
            return self.writer.run(tx)

    async def write_async(self, tx: Tx[R]) -> R:
        """``write`` for the event loop: never blocks it (SQLite: the writer thread; PostgreSQL: a pool thread)."""
        with self._guard():
            return await self.writer.run_async(tx)

    # -- schema -----------------------------------------------------------------
    def check_schema(self) -> str:
        """The schema revision if it is this code's; ``SchemaMismatch`` (what to run) otherwise."""
        with self._guard(), self.db.read() as conn:
            return migrate.check(conn, self.db.url)

    def migrate(self) -> tuple[str | None, str]:
        with self._guard():
            return migrate.upgrade(self.db)

    def is_empty(self) -> bool:
        with self._guard(), self.db.read() as conn:
            return migrate.is_empty(conn)

    def ping(self) -> None:
        with self._guard(), self.db.read() as conn:
            conn.exec_driver_sql("SELECT 1")

    # -- tenants and keys ---------------------------------------------------------
    def ensure_tenant(self, name: str) -> int:
        """The tenant's id, creating it if new."""
        if not name or len(name) > 64:
            raise InvalidInput("a tenant name has 1 to 64 characters")
        return self.write(lambda conn: self._tenant_id(conn, name, create=True))

    def _tenant_id(self, conn: Connection, name: str, create: bool) -> int:
        tid = conn.execute(select(Tenant.id).where(Tenant.name == name)).scalar()
        if tid is None:
            if not create:
                raise NotFound(f"no tenant {name!r}")
            tid = conn.execute(insert(Tenant).values(name=name, created_at=_now()).returning(Tenant.id)).scalar_one()
        return tid

    def create_key(self, tenant: str, label: str | None = None) -> CreatedKey:
        """A new key for ``tenant`` (created if new). The full key is in the result only."""
        key_id, secret, full = keyring.new_key()
        now = _now()

        def tx(conn: Connection) -> None:
            tid = self._tenant_id(conn, tenant, create=True)
            conn.execute(insert(ApiKey).values(key_id=key_id, tenant_id=tid, secret_sha256=keyring.hash_secret(secret),
                                               label=label, created_at=now))
        self.write(tx)
        log.info("key created", extra={"key_id": key_id, "tenant": tenant})
        return CreatedKey(key=full, info=KeyInfo(key_id, tenant, label, now, None))

    def list_keys(self, tenant: str | None = None) -> list[KeyInfo]:
        q = (select(ApiKey.key_id, Tenant.name, ApiKey.label, ApiKey.created_at, ApiKey.revoked_at)
             .join(Tenant, Tenant.id == ApiKey.tenant_id).order_by(ApiKey.id))
        if tenant is not None:
            q = q.where(Tenant.name == tenant)
        with self._guard(), self.db.read() as conn:
            return [KeyInfo(*row) for row in conn.execute(q)]

    def revoke_key(self, key_id: str) -> KeyInfo:

        def tx(conn: Connection) -> None:
            row = conn.execute(select(ApiKey.id, ApiKey.revoked_at).where(ApiKey.key_id == key_id)).first()
            if row is None:
                raise NotFound(f"no key {key_id!r}; `teachd keys list` shows them")
            if row.revoked_at is None:
                conn.execute(update(ApiKey).where(ApiKey.id == row.id).values(revoked_at=_now()))
        self.write(tx)
        log.info("key revoked", extra={"key_id": key_id})
        return next(k for k in self.list_keys() if k.key_id == key_id)

    def authenticate(self, key: str) -> Principal | None:
        """The principal of a valid, unrevoked key; None for anything else (never says which)."""
        parsed = keyring.parse_key(key)
        if parsed is None:
            return None
        key_id, secret = parsed
        q = (select(ApiKey.secret_sha256, ApiKey.revoked_at, ApiKey.tenant_id, Tenant.name)
             .join(Tenant, Tenant.id == ApiKey.tenant_id).where(ApiKey.key_id == key_id))
        with self._guard(), self.db.read() as conn:
            row = conn.execute(q).first()
        if row is None or row.revoked_at is not None or not keyring.secret_matches(secret, row.secret_sha256):
            return None
        return Principal(tenant_id=row.tenant_id, tenant=row.name, key_id=key_id)

    # -- students -------------------------------------------------------------------
    def put_student(self, tenant_id: int, student_id: str, config: StudentConfig, metadata: dict[str, Any]
                    ) -> tuple[StudentRecord, bool]:
        """Create the student, or confirm it when the stored config and metadata are the same.

        Returns (record, created). ``Conflict`` when the student exists with
        another config or metadata, or is archived; ``InvalidInput`` when the
        config cannot run (the message names the field).
        """
        return self.write(self.put_student_tx(tenant_id, student_id, config, metadata))

    def put_student_tx(self, tenant_id: int, student_id: str, config: StudentConfig, metadata: dict[str, Any]
                       ) -> Tx[tuple[StudentRecord, bool]]:
        """``put_student`` as a transaction function (the config is resolved now, in the caller's thread)."""
        try:
            resolved = resolve_config(config)
        except ConfigError as exc:
            raise InvalidInput(str(exc)) from None
        cfg = resolved.model_dump(mode="json")
        sha = sha256_of(cfg)
        try:
            metadata = json.loads(canonical_json(metadata))  # strict JSON: a copy, and no NaN
        except (TypeError, ValueError) as exc:
            raise InvalidInput(f"metadata: not strict JSON ({exc})") from None

        def tx(conn: Connection) -> tuple[StudentRecord, bool]:
            existing = self._student_row(conn, tenant_id, student_id)
            if existing is None:
                engine = self._engine(sha, cfg)
                first, state = engine.start()
                now = _now()
                ins = _insert_ignore(self.dialect, S).values(
                    tenant_id=tenant_id, student_id=student_id, config=cfg, config_sha256=sha, metadata=metadata,
                    created_at=now).returning(S.c.id)
                pk = conn.execute(ins).scalar()
                if pk is not None:
                    conn.execute(insert(ST).values(student_pk=pk, version=1, state=_dump_state(state),
                                                   level=first.level, decision_seq=0, trial_count=0,
                                                   graduated=False, updated_at=now))
                    conn.execute(insert(D).values(_decision_row(pk, first, now)))
                    log.info("student created", extra={"tenant_id": tenant_id, "student_id": student_id,
                                                       "teacher": resolved.teacher.name})
                    return self._record(self._student_row(conn, tenant_id, student_id)), True
                existing = self._student_row(conn, tenant_id, student_id)  # created by a concurrent request
            _confirm_same(existing, student_id, cfg, metadata)
            return self._record(existing), False
        return tx

    def get_student(self, tenant_id: int, student_id: str) -> StudentRecord:
        with self._guard(), self.db.read() as conn:
            return self._record(self._require(conn, tenant_id, student_id))

    def list_students(self, tenant_id: int, *, after: str | None = None, limit: int = 100,
                      include_archived: bool = False) -> Page[StudentRecord]:
        """Students by id (ascending); ``after`` is the last id of the previous page."""
        limit = _check_limit(limit)
        where = [S.c.tenant_id == tenant_id]
        if not include_archived:
            where.append(S.c.archived_at.is_(None))
        with self._guard(), self.db.read() as conn:
            count = conn.execute(select(func.count()).select_from(S).where(*where)).scalar_one()
            q = _student_query(False).where(*where)
            if after is not None:
                q = q.where(S.c.student_id > after)
            rows = conn.execute(q.order_by(S.c.student_id).limit(limit + 1)).all()
        items = [self._record(r) for r in rows[:limit]]
        return Page(items=items, count=count, next_after=items[-1].student_id if len(rows) > limit else None)

    def archive_student(self, tenant_id: int, student_id: str) -> StudentRecord:
        """Archive (idempotent): it stays readable with all its data and takes no more trials."""
        return self.write(self.archive_student_tx(tenant_id, student_id))

    def archive_student_tx(self, tenant_id: int, student_id: str) -> Tx[StudentRecord]:
        def tx(conn: Connection) -> StudentRecord:
            row = self._require(conn, tenant_id, student_id, lock=True)
            if row.archived_at is None:
                conn.execute(update(S).where(S.c.id == row.id).values(archived_at=_now()))
                conn.execute(update(ST).where(ST.c.student_pk == row.id).values(version=ST.c.version + 1))
                row = self._require(conn, tenant_id, student_id)
                log.info("student archived", extra={"tenant_id": tenant_id, "student_id": student_id})
            return self._record(row)
        return tx

    # -- teaching -------------------------------------------------------------------
    def post_trials(self, tenant_id: int, student_id: str, trials: Sequence[NewTrial], block_end: bool = False
                    ) -> TrialsPosted:
        """Append new trials in order, run the engine on them, store its decisions and state. ``block_end``:
        the batch ends a block (the engine's rule 5)."""
        return self.write(self.post_trials_tx(tenant_id, student_id, trials, block_end))

    def post_trials_tx(self, tenant_id: int, student_id: str, trials: Sequence[NewTrial], block_end: bool = False
                       ) -> Tx[TrialsPosted]:
        """``post_trials`` as a transaction function (the batch is checked for repeats now)."""
        if not trials:
            raise InvalidInput("trials: send at least one trial")
        for i, t in enumerate(trials):
            if t.difficulty is not None and not math.isfinite(t.difficulty):
                raise InvalidInput(f"trials[{i}].difficulty: {t.difficulty} is not a finite number; report the "
                                   "difficulty delivered")
        batch = _dedupe_batch(trials)
        submitted = time.perf_counter()

        def tx(conn: Connection) -> TrialsPosted:
            row = self._lock(conn, tenant_id, student_id)
            metrics.LOCK_WAIT_SECONDS.observe(time.perf_counter() - submitted)
            if row.archived_at is not None:
                raise Conflict(f"student {student_id!r} is archived: it takes no more trials", code="archived")
            engine = self._engine_for(conn, row)
            resolved = _resolve_levels(engine, batch)
            if len(batch) == 1:  # the common case; an expanding IN is compiled afresh on every call
                stored = dict(self._hot.known_trial.all(conn, {"pk": row.id, "trial_id": batch[0][0].trial_id}))
            else:
                stored = dict(conn.execute(_SELECT_KNOWN_TRIALS,
                                           {"pk": row.id, "ids": [t.trial_id for t, _ in batch]}).all())
            fresh: list[tuple[NewTrial, str]] = []
            for trial, digest in resolved:
                known = stored.get(trial.trial_id)
                if known is None:
                    fresh.append((trial, digest))
                elif known != digest:
                    raise Conflict(f"trial_id {trial.trial_id!r} is already stored with a different body; "
                                   "a retry must resend the same body, a new trial needs a new id",
                                   code="trial-id-reused")
            state = json.loads(row.state)
            if not fresh:
                self._count(0, len(trials), [])
                return TrialsPosted(0, len(trials), 0, [], _assignment(state["last"]))
            t0 = time.perf_counter()
            try:
                observed = engine.observe(state, [TrialObservation(t.level, t.outcome) for t, _ in fresh],
                                          block_end=block_end)
            except StateError as exc:
                raise Conflict(str(exc), code="state-format") from None
            metrics.child(metrics.ENGINE_SECONDS, engine.config.teacher.name).observe(time.perf_counter() - t0)
            now = _now()
            base = state["trial_count"]
            rows = [
                {"student_pk": row.id, "seq": base + i + 1, "trial_id": t.trial_id,
                 "body_sha256": digest, "level": t.level, "difficulty": t.difficulty, "outcome": t.outcome,
                 "verdict": v.verdict, "assigned_level": v.assigned_level, "started_at": t.started_at,
                 "ended_at": t.ended_at, "response_time_s": t.response_time_s, "rig_id": t.rig_id,
                 "params": t.params, "received_at": now}
                for i, ((t, digest), v) in enumerate(zip(fresh, observed.verdicts))]
            self._hot.insert_trial.executemany(conn, rows)
            if observed.decisions:
                self._hot.insert_decision.executemany(conn, [_decision_row(row.id, d, now) for d in observed.decisions])
            self._write_state(conn, row, observed.state, now)
            # Counted when applied: a COMMIT that then fails (rare, and answered 503) is counted too.
            self._count(len(fresh), len(trials) - len(fresh), observed.decisions)
            return TrialsPosted(accepted=len(fresh), duplicates=len(trials) - len(fresh),
                                counted=sum(v.counted for v in observed.verdicts),
                                decisions=[_entry(d, now) for d in observed.decisions],
                                assignment=_assignment(observed.state["last"]))
        return tx

    def get_assignment(self, tenant_id: int, student_id: str) -> Assignment:
        return self.get_student(tenant_id, student_id).assignment

    def override(self, tenant_id: int, student_id: str, level: int | None, reason: str,
                 request_id: str | None = None, difficulty: float | None = None) -> Assignment:
        """A trainer sets the level, or on a continuous curriculum the difficulty (taken at its grid level, as a
        trial's is); recorded as a decision; a repeated ``request_id`` is applied once."""
        return self.write(self.override_tx(tenant_id, student_id, level, reason, request_id, difficulty))

    def override_tx(self, tenant_id: int, student_id: str, level: int | None, reason: str,
                    request_id: str | None = None, difficulty: float | None = None) -> Tx[Assignment]:
        def tx(conn: Connection) -> Assignment:
            row, state, done = self._request_row(conn, tenant_id, student_id, request_id, "overrides")
            if done:
                return _assignment(state["last"])
            engine = self._engine_for(conn, row)
            target = level
            if difficulty is not None or level is None:
                try:
                    target = engine.grid_level(level, difficulty)
                except ValueError as exc:
                    raise InvalidInput(str(exc)) from None
            try:
                decision, state = engine.override(state, target, reason)
            except StateError as exc:
                raise Conflict(str(exc), code="state-format") from None
            except ValueError as exc:
                raise InvalidInput(f"level: {exc}") from None
            self._record_decision(conn, row, decision, state, request_id)
            log.info("override", extra={"tenant_id": tenant_id, "student_id": student_id, "level": target})
            return _assignment(state["last"])
        return tx

    def end_block(self, tenant_id: int, student_id: str, request_id: str | None = None) -> Assignment:
        """A client marks the end of a block: the teacher decides now on the outcomes pending (the engine's
        rule 5; none pending: nothing changes). A repeated ``request_id`` (one namespace with overrides' ids) is
        applied once."""
        return self.write(self.end_block_tx(tenant_id, student_id, request_id))

    def end_block_tx(self, tenant_id: int, student_id: str, request_id: str | None = None) -> Tx[Assignment]:
        def tx(conn: Connection) -> Assignment:
            row, state, done = self._request_row(conn, tenant_id, student_id, request_id, "block ends")
            if done:
                return _assignment(state["last"])
            try:
                decision, state = self._engine_for(conn, row).end_block(state)
            except StateError as exc:
                raise Conflict(str(exc), code="state-format") from None
            if decision is not None:
                self._record_decision(conn, row, decision, state, request_id)
            return _assignment(state["last"])
        return tx

    def _request_row(self, conn: Connection, tenant_id: int, student_id: str, request_id: str | None, what: str
                     ) -> tuple[_WriteRow, dict[str, Any], bool]:
        """The locked row and state of a request that makes one decision, and whether its id was applied."""
        row = self._lock(conn, tenant_id, student_id)
        if row.archived_at is not None:
            raise Conflict(f"student {student_id!r} is archived: it takes no {what}", code="archived")
        state = json.loads(row.state)
        done = request_id is not None and conn.execute(
            select(D.c.seq).where(D.c.student_pk == row.id, D.c.request_id == request_id)).first() is not None
        return row, state, done

    def _record_decision(self, conn: Connection, row: _WriteRow, decision: DecisionRecord, state: dict[str, Any],
                         request_id: str | None) -> None:
        now = _now()
        self._hot.insert_decision.executemany(conn, [_decision_row(row.id, decision, now, request_id)])
        self._write_state(conn, row, state, now)
        self._count(0, 0, [decision])

    def list_trials(self, tenant_id: int, student_id: str, *, after: int = 0, limit: int = 100
                    ) -> Page[TrialRecord]:
        limit = _check_limit(limit)
        with self._guard(), self.db.read() as conn:
            row = self._require(conn, tenant_id, student_id)
            rows = conn.execute(select(*_TRIAL_COLUMNS).where(T.c.student_pk == row.id, T.c.seq > after)
                                .order_by(T.c.seq).limit(limit + 1)).all()
        items = [TrialRecord(*r) for r in rows[:limit]]
        return Page(items=items, count=row.trial_count, next_after=items[-1].seq if len(rows) > limit else None)

    def list_decisions(self, tenant_id: int, student_id: str, *, after: int = -1, limit: int = 100
                       ) -> Page[DecisionEntry]:
        limit = _check_limit(limit)
        with self._guard(), self.db.read() as conn:
            row = self._require(conn, tenant_id, student_id)
            rows = conn.execute(select(*_DECISION_COLUMNS).where(D.c.student_pk == row.id, D.c.seq > after)
                                .order_by(D.c.seq).limit(limit + 1)).all()
        items = [DecisionEntry(*r) for r in rows[:limit]]
        return Page(items=items, count=row.decision_seq + 1,
                    next_after=items[-1].seq if len(rows) > limit else None)

    def iter_pages(self, lister: Callable[..., Page], tenant_id: int, student_id: str, after: int,
                   page: int = MAX_PAGE) -> Iterator[list]:
        """Every page after ``after``, each read in its own short transaction (for exports).

        The first page is read before the generator is returned, so a missing
        student raises here rather than in the middle of a streamed response.
        """
        first = lister(tenant_id, student_id, after=after, limit=page)

        def pages():
            current = first
            while True:
                yield current.items
                if current.next_after is None:
                    return
                current = lister(tenant_id, student_id, after=current.next_after, limit=page)
        return pages()

    # -- replay -----------------------------------------------------------------------
    def find_student(self, student_id: str, tenant: str | None = None) -> list[tuple[int, str]]:
        """(tenant id, tenant name) of every student with this id (in ``tenant`` if given)."""
        q = select(Tenant.id, Tenant.name).join(S, S.c.tenant_id == Tenant.id).where(S.c.student_id == student_id)
        if tenant is not None:
            q = q.where(Tenant.name == tenant)
        with self._guard(), self.db.read() as conn:
            return [(r[0], r[1]) for r in conn.execute(q)]

    def all_students(self, tenant: str | None = None) -> list[tuple[int, str]]:
        """(tenant id, student id) of every student, archived too (in ``tenant`` if given)."""
        q = select(S.c.tenant_id, S.c.student_id).order_by(S.c.tenant_id, S.c.student_id)
        if tenant is not None:
            q = q.join(Tenant, Tenant.id == S.c.tenant_id).where(Tenant.name == tenant)
        with self._guard(), self.db.read() as conn:
            return [(r[0], r[1]) for r in conn.execute(q)]

    def replay(self, tenant_id: int, student_id: str, rebuild: bool = False) -> ReplayReport:
        """Recompute every decision and the snapshot from the stored transcript; compare.

        ``rebuild``: when the snapshot differs (or cannot be read), replace it
        by the replayed one. Stored decisions are history (what clients were
        told) and are never rewritten; their differences are reported.
        """
        with self._guard(), self.db.read() as conn:
            row = self._require(conn, tenant_id, student_id, with_state=True)
            tenant = conn.execute(select(Tenant.name).where(Tenant.id == tenant_id)).scalar_one()
            trials = conn.execute(select(T.c.seq, T.c.level, T.c.outcome, T.c.verdict, T.c.assigned_level)
                                  .where(T.c.student_pk == row.id).order_by(T.c.seq)).all()
            stored = conn.execute(select(*_DECISION_COLUMNS).where(D.c.student_pk == row.id)
                                  .order_by(D.c.seq)).all()
        engine = self._engine(row.config_sha256, row.config)
        overrides = [Override(d.trial_count, d.level, d.reason) for d in stored if d.action == "override"]
        block_ends = [d.trial_count for d in stored if d.action != "override" and d.reason == BLOCK_END]
        decisions, verdicts, state = engine.replay([TrialObservation(t.level, t.outcome) for t in trials],
                                                   overrides, block_ends)
        mismatches = _compare(stored, decisions, trials, verdicts, row.state, state)
        rebuilt = False
        if rebuild and any(m.startswith("snapshot") for m in mismatches):
            def tx(conn: Connection) -> None:
                locked = self._lock(conn, tenant_id, student_id)
                if locked.version != row.version:
                    raise Conflict("the student changed during replay; run it again", code="changed")
                self._write_state(conn, locked, state, _now())
            self.write(tx)
            rebuilt = True
            log.warning("snapshot rebuilt", extra={"tenant_id": tenant_id, "student_id": student_id})
        return ReplayReport(student_id=student_id, tenant=tenant, trials=len(trials), decisions=len(stored),
                            mismatches=mismatches, rebuilt=rebuilt)

    # -- internals ----------------------------------------------------------------------
    @contextmanager
    def _guard(self):
        """Database trouble becomes ``Unavailable`` (nothing written, retry); refusals pass through."""
        try:
            yield
        except StoreError:
            raise
        except DataError as exc:  # a value the schema let through but a column cannot hold: the caller's input
            raise InvalidInput(f"a value is out of range for the database: {str(exc.orig).splitlines()[0]}") from exc
        except (OperationalError, PoolTimeout) as exc:
            log.warning("database unavailable", extra={"error": str(exc).splitlines()[0]})
            raise Unavailable("the database is busy or unreachable; nothing was written: retry shortly") from exc
        except DBAPIError as exc:
            if exc.connection_invalidated:
                raise Unavailable("the database connection was lost; nothing was written: retry") from exc
            raise

    def _engine(self, sha: str, config: dict[str, Any]) -> Engine:
        """The engine for a config (cached by its hash: engines hold no student state)."""
        with self._engines_lock:
            engine = self._engines.get(sha)
            if engine is not None:
                self._engines.move_to_end(sha)
                return engine
        try:
            engine = Engine(StudentConfig.model_validate(config))
        except ValueError as exc:  # a stored config this version cannot run (a teacher removed, say)
            raise Conflict(f"this version of teachd cannot run the student's stored config: {exc}",
                           code="config-unsupported") from None
        with self._engines_lock:
            self._engines[sha] = engine
            while len(self._engines) > _ENGINE_CACHE_SIZE:
                self._engines.popitem(last=False)
        return engine

    def _student_row(self, conn: Connection, tenant_id: int, student_id: str, lock: bool = False,
                     with_state: bool = False) -> Row | None:
        q = _SELECT_STUDENT[(lock and self.db.locks_rows, with_state)]
        return conn.execute(q, {"tenant_id": tenant_id, "student_id": student_id}).first()

    def _lock(self, conn: Connection, tenant_id: int, student_id: str) -> _WriteRow:
        """The student's write row (id, config hash, archived_at, version, state), locked for this transaction."""
        row = self._hot.lock.first(conn, {"tenant_id": tenant_id, "student_id": student_id})
        if row is None:
            raise NotFound(f"no student {student_id!r}: create it with PUT /v1/students/{student_id}")
        return _WriteRow(*row)

    def _engine_for(self, conn: Connection, row: Row) -> Engine:
        """The row's engine; its config is read only when this process has not built that engine yet."""
        with self._engines_lock:
            engine = self._engines.get(row.config_sha256)
        if engine is not None:
            return engine
        config = conn.execute(select(S.c.config).where(S.c.id == row.id)).scalar_one()
        return self._engine(row.config_sha256, config)

    def _require(self, conn: Connection, tenant_id: int, student_id: str, lock: bool = False,
                 with_state: bool = False) -> Row:
        row = self._student_row(conn, tenant_id, student_id, lock, with_state)
        if row is None:
            raise NotFound(f"no student {student_id!r}: create it with PUT /v1/students/{student_id}")
        return row

    def _record(self, row: Row) -> StudentRecord:
        return StudentRecord(student_id=row.student_id, config=row.config, config_sha256=row.config_sha256,
                             metadata=row.metadata, created_at=row.created_at, archived_at=row.archived_at,
                             trial_count=row.trial_count, version=row.version,
                             assignment=Assignment(row.a_level, row.a_action, row.a_previous_level, row.a_estimate,
                                                   row.a_seq, row.a_graduated, row.a_trial_count, row.a_reason,
                                                   row.a_difficulty, row.a_increment))

    def _write_state(self, conn: Connection, row: _WriteRow, state: dict[str, Any], now: datetime) -> None:
        self._hot.update_state.execute(conn, {
            "pk": row.id, "version": row.version + 1, "state": _dump_state(state), "level": state["level"],
            "decision_seq": state["seq"], "trial_count": state["trial_count"], "graduated": state["graduated"],
            "updated_at": now}).close()

    @staticmethod
    def _count(accepted: int, duplicates: int, decisions: Sequence[DecisionRecord]) -> None:
        if accepted:
            metrics.child(metrics.TRIALS, "accepted").inc(accepted)
        if duplicates:
            metrics.child(metrics.TRIALS, "duplicate").inc(duplicates)
        for d in decisions:
            metrics.child(metrics.DECISIONS, d.action).inc()


_ASSIGNMENT_COLUMNS = [D.c.level.label("a_level"), D.c.action.label("a_action"),
                       D.c.previous_level.label("a_previous_level"), D.c.estimate.label("a_estimate"),
                       D.c.seq.label("a_seq"), D.c.graduated.label("a_graduated"),
                       D.c.trial_count.label("a_trial_count"), D.c.reason.label("a_reason"),
                       D.c.difficulty.label("a_difficulty"), D.c.increment.label("a_increment")]
_TRIAL_COLUMNS = [T.c.seq, T.c.trial_id, T.c.level, T.c.difficulty, T.c.outcome, T.c.verdict, T.c.assigned_level, T.c.started_at,
                  T.c.ended_at, T.c.response_time_s, T.c.rig_id, T.c.params, T.c.received_at]
_DECISION_COLUMNS = [D.c.seq, D.c.action, D.c.level, D.c.previous_level, D.c.estimate, D.c.graduated,
                     D.c.trial_count, D.c.reason, D.c.difficulty, D.c.increment, D.c.created_at]


# Statements of the hot path, built once: building a statement costs more than executing a cached one.
def _student_query(with_state: bool):
    cols = [S.c.id, S.c.student_id, S.c.config, S.c.config_sha256, S.c.metadata, S.c.created_at,
            S.c.archived_at, ST.c.version, ST.c.trial_count, ST.c.decision_seq, *_ASSIGNMENT_COLUMNS]
    if with_state:
        cols.append(ST.c.state)
    return (select(*cols).join(ST, ST.c.student_pk == S.c.id)
            .join(D, and_(D.c.student_pk == S.c.id, D.c.seq == ST.c.decision_seq)))


def _select_student(lock: bool, with_state: bool):
    q = _student_query(with_state).where(S.c.tenant_id == bindparam("tenant_id"),
                                         S.c.student_id == bindparam("student_id"))
    return q.with_for_update(of=[S, ST]) if lock else q


_SELECT_STUDENT = {(lock, st): _select_student(lock, st) for lock in (False, True) for st in (False, True)}
def _lock_student(rows: bool):
    q = (select(S.c.id, S.c.config_sha256, S.c.archived_at, ST.c.version, ST.c.state)
         .join(ST, ST.c.student_pk == S.c.id)
         .where(S.c.tenant_id == bindparam("tenant_id"), S.c.student_id == bindparam("student_id")))
    return q.with_for_update(of=[S, ST]) if rows else q


_LOCK_STUDENT = {rows: _lock_student(rows) for rows in (False, True)}
_SELECT_KNOWN_TRIALS = select(T.c.trial_id, T.c.body_sha256).where(
    T.c.student_pk == bindparam("pk"), T.c.trial_id.in_(bindparam("ids", expanding=True)))
_SELECT_KNOWN_TRIAL = select(T.c.trial_id, T.c.body_sha256).where(T.c.student_pk == bindparam("pk"),
                                                                  T.c.trial_id == bindparam("trial_id"))
_SELECT_KNOWN_TRIALS = select(T.c.trial_id, T.c.body_sha256).where(
    T.c.student_pk == bindparam("pk"), T.c.trial_id.in_(bindparam("ids", expanding=True)))
_STATE_KEYS = ("version", "state", "level", "decision_seq", "trial_count", "graduated", "updated_at")


class _WriteRow(NamedTuple):
    id: int
    config_sha256: str
    archived_at: Any
    version: int
    state: str


class _HotPath:
    """The statements of posting a trial and of an override, prepared for this store's dialect."""

    def __init__(self, dialect, locks_rows: bool):
        self.lock = Prepared(_LOCK_STUDENT[locks_rows], dialect)
        self.known_trial = Prepared(_SELECT_KNOWN_TRIAL, dialect)
        self.insert_trial = Prepared(insert(T), dialect, [c.name for c in T.c if c.name != "id"])
        self.insert_decision = Prepared(insert(D), dialect, [c.name for c in D.c if c.name != "id"])
        self.update_state = Prepared(update(ST).where(ST.c.student_pk == bindparam("pk")), dialect, _STATE_KEYS)


def _insert_ignore(dialect: str, table):
    """INSERT ... ON CONFLICT DO NOTHING (both backends): a concurrent creator wins, we then read its row."""
    module = postgresql if dialect == "postgresql" else sqlite
    return module.insert(table).on_conflict_do_nothing()


def _dump_state(state: dict[str, Any]) -> str:
    return json.dumps(state, separators=(",", ":"))


def _check_limit(limit: int) -> int:
    if not 1 <= limit <= MAX_PAGE:
        raise InvalidInput(f"limit: {limit} is outside 1..{MAX_PAGE}")
    return limit


def _dedupe_batch(trials: Sequence[NewTrial]) -> list[tuple[NewTrial, str]]:
    """The batch without repeats of a trial id (same body: kept once; another body: Conflict)."""
    seen: dict[str, str] = {}
    out = []
    for i, trial in enumerate(trials):
        digest = trial.body_sha256()
        known = seen.get(trial.trial_id)
        if known is None:
            seen[trial.trial_id] = digest
            out.append((trial, digest))
        elif known != digest:
            raise Conflict(f"trials[{i}]: trial_id {trial.trial_id!r} appears twice in this batch with different "
                           "bodies", code="trial-id-reused")
    return out


def _resolve_levels(engine: Engine, batch: list[tuple[NewTrial, str]]) -> list[tuple[NewTrial, str]]:
    """Each trial with the grid level it ran at (from its level and/or difficulty); the digest is unchanged
    (it hashes what the client sent). ``InvalidInput`` names the first bad trial, before anything is written."""
    out = []
    for i, (trial, digest) in enumerate(batch):
        try:
            level = engine.trial_level(trial.level, trial.difficulty)
        except ValueError as exc:
            message = str(exc)
            where = f"trials[{i}]." if message.startswith(("level:", "difficulty:")) else f"trials[{i}]: "
            raise InvalidInput(where + message) from None
        out.append((trial if level == trial.level else replace(trial, level=level), digest))
    return out


def _decision_row(pk: int, d: DecisionRecord, now: datetime, request_id: str | None = None) -> dict[str, Any]:
    return {"student_pk": pk, "seq": d.seq, "action": d.action, "level": d.level, "previous_level": d.previous_level,
            "estimate": d.estimate, "graduated": d.graduated, "trial_count": d.trial_count, "reason": d.reason,
            "difficulty": d.difficulty, "increment": d.increment, "request_id": request_id, "created_at": now}


def _assignment(last: dict[str, Any]) -> Assignment:
    return Assignment(level=last["level"], decision=last["action"], previous_level=last["previous_level"],
                      estimate=last["estimate"], seq=last["seq"], graduated=last["graduated"],
                      trial_count=last["trial_count"], reason=last.get("reason"),
                      difficulty=last.get("difficulty"), increment=last.get("increment"))


def _entry(d: DecisionRecord, now: datetime) -> DecisionEntry:
    return DecisionEntry(d.seq, d.action, d.level, d.previous_level, d.estimate, d.graduated, d.trial_count,
                         d.reason, d.difficulty, d.increment, now)


def _confirm_same(row: Row, student_id: str, cfg: dict[str, Any], metadata: dict[str, Any]) -> None:
    if row.archived_at is not None:
        raise Conflict(f"student {student_id!r} is archived; its id cannot be reused", code="archived")
    differ = [k for k in sorted(set(cfg) | set(row.config)) if cfg.get(k) != row.config.get(k)]
    if metadata != row.metadata:
        differ.append("metadata")
    if differ:
        raise Conflict(f"student {student_id!r} exists with a different {', '.join(differ)}; a student's config "
                       "is fixed: use a new student id", code="student-exists")


def _compare(stored: Sequence[Row], replayed: Sequence[DecisionRecord], trials: Sequence[Row], verdicts,
             stored_state: str, state: dict[str, Any]) -> list[str]:
    out = []
    if len(stored) != len(replayed):
        out.append(f"decisions: {len(stored)} stored, {len(replayed)} replayed")
    fields = ("action", "level", "previous_level", "estimate", "graduated", "trial_count", "reason", "difficulty",
              "increment")
    for s, r in zip(stored, replayed):
        for f in fields:
            if getattr(s, f) != getattr(r, f):
                out.append(f"decision {s.seq}: {f} stored {getattr(s, f)!r}, replayed {getattr(r, f)!r}")
    for t, v in zip(trials, verdicts):
        if (t.verdict, t.assigned_level) != (v.verdict, v.assigned_level):
            out.append(f"trial {t.seq}: stored {t.verdict} at {t.assigned_level}, replayed {v.verdict} at "
                       f"{v.assigned_level}")
    if stored_state != _dump_state(state):
        out.append("snapshot: the stored state differs from the replayed one")
    return out
