"""Schema migrations: the revision a database is at, the one this code needs, and upgrading.

The server never migrates an existing schema by itself: with many workers on
many hosts, one operator command (``teachd migrate``) is the safe place. It
refuses to run on a schema older or newer than its own (``SchemaMismatch``, whose
message says what to run).
"""

from __future__ import annotations

import logging
from pathlib import Path

from alembic import command
from alembic.config import Config
from alembic.script import ScriptDirectory
from sqlalchemy import Connection, inspect, text

from .database import Database, display_url
from .errors import SchemaMismatch

log = logging.getLogger(__name__)
MIGRATIONS = Path(__file__).with_name("migrations")


def alembic_config() -> Config:
    cfg = Config()
    cfg.set_main_option("script_location", str(MIGRATIONS))
    return cfg


def head_revision() -> str:
    head = ScriptDirectory.from_config(alembic_config()).get_current_head()
    assert head is not None, "the package ships its migrations"
    return head


def current_revision(conn: Connection) -> str | None:
    """The revision stamped in the database; None when it has none (read directly: no Alembic context, no log)."""
    if not inspect(conn).has_table("alembic_version"):
        return None
    revisions = [r[0] for r in conn.execute(text("SELECT version_num FROM alembic_version"))]
    if len(revisions) > 1:
        raise SchemaMismatch(f"the database has several schema heads ({', '.join(revisions)}); "
                             "it was migrated by a branch of teachd that this one does not know")
    return revisions[0] if revisions else None


def is_empty(conn: Connection) -> bool:
    """True when the database holds none of our tables (a fresh file or schema)."""
    return not inspect(conn).get_table_names()


def upgrade(db: Database, revision: str = "head") -> tuple[str | None, str]:
    """Migrate to ``revision``; returns (revision before, revision after)."""
    with db.write(bounded=False) as conn:  # a migration may take longer than any statement timeout
        before = current_revision(conn)
        cfg = alembic_config()
        cfg.attributes["connection"] = conn
        command.upgrade(cfg, revision)
        after = current_revision(conn)
    assert after is not None, "an upgrade stamps a revision"
    log.info("migrated", extra={"db": display_url(db.url), "from_revision": before, "to_revision": after})
    return before, after


def check(conn: Connection, url) -> str:
    """The revision, if it is the head; SchemaMismatch saying what to do otherwise."""
    head = head_revision()
    current = current_revision(conn)
    if current == head:
        return current
    where = display_url(url)
    if current is None:
        raise SchemaMismatch(f"database {where} has no teachd schema: run `teachd migrate --db {where}`")
    known = {s.revision for s in ScriptDirectory.from_config(alembic_config()).walk_revisions()}
    if current not in known:
        raise SchemaMismatch(f"database {where} is at schema revision {current!r}, newer than this teachd "
                             f"(head {head!r}): upgrade teachd, or point it at another database")
    raise SchemaMismatch(f"database {where} is at schema revision {current!r} but this teachd needs {head!r}: "
                         f"back it up, then run `teachd migrate --db {where}`")
