"""``teachd serve``: run the HTTP daemon (uvicorn, one or more worker processes)."""

from __future__ import annotations

import argparse
import functools
import ipaddress
import logging
import os
import sys
import tempfile

from .. import logs
from ..config import DEFAULT_PORT
from ..store import SchemaMismatch, Unavailable, display_url
from ._common import add_db_option, database_name, fail, open_store, settings_from, sqlite_path, store_errors

log = logging.getLogger("teachd.serve")


def register(sub) -> None:
    p = sub.add_parser("serve", help="run the HTTP daemon", description=(
        "Serve the teachd API. The default database is a SQLite file (created and migrated on first use); "
        "for PostgreSQL run `teachd migrate --db URL` first. Settings also come from TEACHD_* variables."))
    p.add_argument("--host", default=None, help="address to bind (default 127.0.0.1; $TEACHD_HOST)")
    p.add_argument("--port", type=int, default=None, help=f"port (default {DEFAULT_PORT}; $TEACHD_PORT; 0: any free)")
    add_db_option(p)
    p.add_argument("--workers", type=int, default=None,
                   help="worker processes (default 1; PostgreSQL scales with them, SQLite has one writer)")
    p.add_argument("--dev", action="store_true", default=None,
                   help="development: no keys, every request acts for the dev tenant; loopback only")
    p.add_argument("--access-log", action="store_true", default=None, help="log every request")
    p.set_defaults(func=serve)


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


@store_errors
def serve(args: argparse.Namespace) -> int:
    settings = settings_from(args, host=args.host, port=args.port, workers=args.workers, dev=args.dev,
                             access_log=args.access_log)
    logs.configure("DEBUG" if getattr(args, "verbose", False) else settings.log_level)
    if settings.dev and not _is_loopback(settings.host):
        return fail(f"--dev serves without authentication and binds loopback only, not {settings.host!r}: "
                    "drop --host, or run without --dev and create keys with `teachd keys create`")
    path = sqlite_path(settings)
    new_file = path is not None and not path.exists()
    store = open_store(settings, create=True)
    try:
        if store.dialect == "sqlite" and store.is_empty():
            store.migrate()
        if new_file:
            log.info(f"created new database at {path}")
        else:
            log.info(f"database {database_name(settings)}")
        store.check_schema()
    except SchemaMismatch as exc:
        return fail(exc.message)
    except Unavailable as exc:  # bounded by the connect timeout and the statement deadline: no hang at start
        cause = str(exc.__cause__ or exc).strip().splitlines()[0]
        return fail(f"cannot reach the database at {display_url(settings.db_url)}: {cause}. Is it running and "
                    "reachable from here? (TEACHD_DB_CONNECT_TIMEOUT_S sets how long to try)")
    finally:
        store.close()
    if store.dialect == "sqlite" and settings.workers > 1:
        log.warning("several workers on SQLite share one writer: expect no speed-up; PostgreSQL scales with workers")
    if settings.dev:
        print(f"teachd --dev: NO AUTHENTICATION, every request acts for tenant {settings.dev_tenant!r}; "
              "never expose this server", file=sys.stderr)
    _export(settings)
    import uvicorn

    from ..api.connections import TeachdHttpProtocol
    # The protocol as a partial, not a name: a worker process of --workers N unpickles it with the config.
    protocol = functools.partial(TeachdHttpProtocol, header_timeout_s=settings.header_timeout_s)
    uvicorn.run("server.api.app:create_app", factory=True, host=settings.host, port=settings.port,
                workers=settings.workers, log_config=None, access_log=settings.access_log,
                log_level=settings.log_level, server_header=False, http=protocol,  # type: ignore[arg-type]
                timeout_keep_alive=settings.keep_alive_s,
                # Past this, uvicorn cancels what is left, which answers 503 (middleware.Stopping).
                timeout_graceful_shutdown=settings.shutdown_timeout_s)  # type: ignore[arg-type]
    return 0


def _export(settings) -> None:
    """Hand the settings to the worker processes, which build theirs from the environment."""
    for name, value in settings.model_dump().items():
        os.environ[f"TEACHD_{name.upper()}"] = str(value).lower() if isinstance(value, bool) else str(value)
    if settings.workers > 1 and not os.environ.get("PROMETHEUS_MULTIPROC_DIR"):
        os.environ["PROMETHEUS_MULTIPROC_DIR"] = tempfile.mkdtemp(prefix="teachd-metrics-")
