"""The FastAPI application: ``create_app(settings)``; uvicorn runs it as a factory.

Startup (lifespan) opens the store and refuses to serve a database whose
schema is not this version's (the message says to run ``teachd migrate``),
then starts the application layer (``server.service.TeachingService``) and
settles any student whose trials a stopped process left unjudged.

The dashboard (``server.dashboard``: pages at ``/``, assets at ``/dashboard/static``) is
mounted on the same app, behind the same stack.

Every request goes through one middleware stack (``Metrics``, ``SecurityHeaders``,
``Stopping``, ``HeadAsGet``, ``BodyLimit``, ``Authentication``) and one route; no
trailing-slash redirect (Starlette builds its Location from the Host header).
Endpoints that only read are sync functions (the thread pool); the use cases
are async and never block the event loop: the store's writes run on its
writer, teachers in the compute pool.
"""

from __future__ import annotations

import asyncio
import gc
import logging
from contextlib import asynccontextmanager
from importlib.metadata import version as _package_version

import anyio.to_thread
from fastapi import FastAPI
from starlette.concurrency import run_in_threadpool

from .. import logs
from ..config import Settings
from ..service import ServiceOptions, TeachingService
from ..store import DatabaseOptions, Principal, Store, display_url
from . import problems
from .auth import Authentication, Authenticator
from .docs import install_docs
from .middleware import BodyLimit, HeadAsGet, Metrics, Stopping
from .openapi import install_openapi
from .routers import cohorts, corrections, decisions, health, roster, sessions, students, teachers, trials
from .schemas.common import JsonLimits, set_json_limits
from .security import SecurityHeaders

log = logging.getLogger(__name__)

DEV_BANNER = ("\n" + "!" * 78 + "\n!!  teachd --dev: NO AUTHENTICATION. Every request acts for tenant {tenant!r}.\n"
              "!!  Loopback only; never expose this server. Run without --dev and use `teachd keys`.\n" + "!" * 78)


def store_for(settings: Settings) -> Store:
    return Store(settings.db_url, DatabaseOptions(
        sqlite_busy_timeout_s=settings.sqlite_busy_timeout_s, sqlite_synchronous=settings.sqlite_synchronous,
        pool_size=settings.db_pool_size, max_overflow=settings.db_max_overflow,
        connect_timeout_s=settings.db_connect_timeout_s, statement_timeout_s=settings.db_statement_timeout_s,
        idle_in_transaction_timeout_s=settings.db_idle_in_transaction_timeout_s,
        keepalives_idle_s=settings.db_keepalives_idle_s))


@asynccontextmanager
async def lifespan(app: FastAPI):
    settings: Settings = app.state.settings
    store = app.state.store or store_for(settings)
    owns_store = app.state.store is None
    revision = await run_in_threadpool(store.check_schema)
    dev_principal = None
    if settings.dev:
        tenant_id = await run_in_threadpool(store.ensure_tenant, settings.dev_tenant)
        dev_principal = Principal(tenant_id=tenant_id, tenant=settings.dev_tenant)
        log.warning(DEV_BANNER.format(tenant=settings.dev_tenant))
    anyio.to_thread.current_default_thread_limiter().total_tokens = settings.threads
    app.state.store = store
    app.state.auth = Authenticator(store, settings.key_cache_s, dev_principal,
                                   revocation_check_s=settings.revocation_check_s,
                                   max_in_flight=settings.key_max_in_flight)
    service = app.state.service = TeachingService(store, service_options(settings))
    await service.recover()
    sweeper = asyncio.ensure_future(service.sweep())
    # What exists now (modules, numba's and pydantic's machinery: ~150,000 objects) lives as long as the
    # process. Frozen, the collector never walks it again: a full collection took ~75 ms before, a pause of
    # every request in flight (the p99 at 64 clients, docs/benchmarks.md "Daemon load").
    gc.collect()
    gc.freeze()
    log.info("ready", extra={"db": display_url(store.db.url), "schema_revision": revision, "dev": settings.dev})
    try:
        yield
    finally:
        sweeper.cancel()
        await service.close()
        if owns_store:
            store.close()


def service_options(settings: Settings) -> ServiceOptions:
    return ServiceOptions(wait_s=settings.decision_wait_s, max_simulations=settings.max_simulations,
                          compute_threads=settings.compute_threads or None,
                          tenant_compute_threads=settings.tenant_compute_threads or None,
                          compute_nice=settings.compute_nice, compute_processes=settings.compute_processes)


def create_app(settings: Settings | None = None, store: Store | None = None) -> FastAPI:
    """The app. ``store``: use this one (tests) instead of opening ``settings.db_url``."""
    settings = settings or Settings()
    if not logging.getLogger().handlers:  # a worker process of `serve --workers N` starts with bare logging
        logs.configure(settings.log_level)
    app = FastAPI(title="teachd", version=_package_version("teachd"), lifespan=lifespan, redirect_slashes=False,
                docs_url=None, redoc_url=None,  # docs.install_docs: the pages with their assets served here
                # FastAPI's own OpenTelemetry hooks, off: teachd's metrics are its own (server.metrics), and the
                # check for a configured provider cost every request ~5 us of CPU (older FastAPI: ignored).
                telemetry={"tracing": False, "metrics": False, "logs": False},
                summary="Teacher-as-a-service: report trial outcomes, get the next level.",
                description="Errors are RFC 9457 problem details (application/problem+json). "
                "Every /v1 call needs `Authorization: Bearer <key>`.")
    app.state.settings = settings
    app.state.store = store
    set_json_limits(JsonLimits(depth=settings.max_json_depth, members=settings.max_json_members,
                               bytes=settings.max_json_bytes))
    problems.install(app)
    app.router.routes.append(trials.POST_TRIALS)  # first: the route that carries the load matches at once
    for router in (students.router, cohorts.router, trials.router, decisions.router, corrections.router,
                   sessions.router, teachers.router, roster.router, health.router):
        app.include_router(router)
    from .. import dashboard  # the pages import the API's auth and schemas: imported once these exist

    dashboard.install(app)
    install_openapi(app)
    docs_policies = install_docs(app)
    # Outermost last: Metrics sees every answer, SecurityHeaders marks every one (a 503 of Stopping too),
    # BodyLimit refuses a large or slow body before a key is looked up.
    app.add_middleware(Authentication, app_state=app.state)
    app.add_middleware(BodyLimit, max_bytes=settings.max_body_bytes, timeout_s=settings.body_timeout_s)
    app.add_middleware(HeadAsGet)
    app.add_middleware(Stopping)
    app.add_middleware(SecurityHeaders, policies=docs_policies)
    app.add_middleware(Metrics)
    return app
