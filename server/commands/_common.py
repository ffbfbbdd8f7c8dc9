"""Bits the subcommands share: the --db option and opening the store."""

from __future__ import annotations

import argparse
import sys

from ..config import Settings
from ..store import Store, StoreError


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


def open_store(settings: Settings) -> Store:
    from ..api.app import store_for
    return store_for(settings)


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
