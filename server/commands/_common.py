"""Bits the subcommands share: the --db option, naming the database and opening the store.

Only ``teachd serve`` creates a new SQLite file by itself; every other command refuses a path where there is no
file (a mistyped --db, another working directory) with what to run, unless it is given ``--create``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .. import logs
from ..config import Settings
from ..store import Store, StoreError, display_url, normalise_url


def add_db_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--db", metavar="URL", default=None,
                        help="database URL: sqlite:///PATH or postgresql://USER@HOST/DB "
                        "(default: $TEACHD_DB_URL, else sqlite:///teachd.db)")


def settings_from(args: argparse.Namespace, **overrides) -> Settings:
    """Settings from the environment, with the flags that were given on top."""
    values = {k: v for k, v in overrides.items() if v is not None}
    if getattr(args, "db", None):
        values["db_url"] = args.db
    return Settings(**values)


def sqlite_path(settings: Settings) -> Path | None:
    """The SQLite file the settings name (absolute); None for PostgreSQL."""
    url = normalise_url(settings.db_url)
    if url.get_backend_name() != "sqlite" or url.database in (None, "", ":memory:"):
        return None
    return Path(url.database).resolve()


def database_name(settings: Settings) -> str:
    """The database as a person recognises it: the SQLite file's absolute path, else the URL (no password)."""
    path = sqlite_path(settings)
    return str(path) if path is not None else display_url(settings.db_url)


def open_store(settings: Settings, *, create: bool = False) -> Store:
    """The store of ``settings``; a missing SQLite file is an error naming it, unless ``create``."""
    path = sqlite_path(settings)
    if path is not None and not create and not path.exists():
        raise ValueError(f"no database at {path}: this command creates none. `teachd serve --db sqlite:///{path}` "
                         "creates it (or give this command --create); or point --db / TEACHD_DB_URL at the "
                         "database you meant")
    from ..api.app import store_for
    return store_for(settings)


def store_of(args: argparse.Namespace) -> Store:
    """The store the command names, said on stderr (stdout stays the command's answer: a key, a table)."""
    logs.configure("DEBUG" if getattr(args, "verbose", False) else "WARNING")
    settings = settings_from(args)
    path = sqlite_path(settings)
    created = path is not None and not path.exists()
    store = open_store(settings, create=getattr(args, "create", False))
    if created:
        print(f"teachd: created new database at {path}", file=sys.stderr)
    else:
        print(f"teachd: database {database_name(settings)}", file=sys.stderr)
    return store


def add_create_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--create", action="store_true",
                        help="create the SQLite file when there is none (else that is an error naming the path)")


def fail(message: str, code: int = 2) -> int:
    print(f"teachd: {message}", file=sys.stderr)
    return code


def store_errors(func):
    """Turn the store's refusals into a one-line message and exit status 2."""
    def wrapper(args):
        try:
            return func(args)
        except (StoreError, ValueError) as exc:
            return fail(getattr(exc, "message", None) or str(exc))
    return wrapper
