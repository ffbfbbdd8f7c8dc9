"""``teachd migrate``, ``teachd keys create|list|revoke``, ``teachd replay``: operator commands."""

from __future__ import annotations

import argparse
import sys

from ..service import SyncTeaching
from ..store import SCOPES, display_url
from ._common import add_create_option, add_db_option, fail, store_errors, store_of


def register(sub) -> None:
    p = sub.add_parser("migrate", help="create or upgrade the database schema",
                       description="Upgrade the schema to this teachd's; back the database up first.")
    add_db_option(p)
    add_create_option(p)
    p.set_defaults(func=migrate)

    keys = sub.add_parser("keys", help="create, list and revoke API keys")
    ksub = keys.add_subparsers(dest="keys_command", metavar="ACTION", required=True)
    c = ksub.add_parser("create", help="a new key for a tenant (created if new); prints the key once",
                        description="With --create, a new SQLite file is created and migrated first, as "
                        "`teachd serve` does.")
    c.add_argument("--tenant", required=True, help="tenant name: a key sees only its tenant's students")
    c.add_argument("--label", default=None, help="what the key is for (a rig, a trainer)")
    c.add_argument("--scope", choices=SCOPES, default="write",
                   help="what the key may do: read (see students, the dashboard), write (also post trials, "
                   "override, create students; the default: what a rig or a trainer needs), admin (also archive "
                   "and unarchive: give it explicitly, to the people who may)")
    add_db_option(c)
    add_create_option(c)
    c.set_defaults(func=keys_create)
    ls = ksub.add_parser("list", help="keys (never their secrets)")
    ls.add_argument("--tenant", default=None)
    add_db_option(ls)
    ls.set_defaults(func=keys_list)
    r = ksub.add_parser("revoke", help="revoke a key by its id (the part after tdk_); effective within seconds")
    r.add_argument("key_id")
    add_db_option(r)
    r.set_defaults(func=keys_revoke)

    rp = sub.add_parser("replay", help="replay a student's transcript; check decisions and snapshot agree",
                        description="Exit status 0: they agree; 1: they differ (listed); 2: error.")
    rp.add_argument("student", nargs="?", help="student id")
    rp.add_argument("--tenant", default=None, help="tenant name (needed when several tenants use the id)")
    rp.add_argument("--all", action="store_true", help="every student (of --tenant, or of all tenants)")
    rp.add_argument("--rebuild", action="store_true",
                    help="where the snapshot differs, replace it by the replayed state (decisions stay as stored)")
    add_db_option(rp)
    rp.set_defaults(func=replay)


@store_errors
def migrate(args: argparse.Namespace) -> int:
    store = store_of(args)
    try:
        before, after = store.migrate()
    finally:
        store.close()
    where = display_url(store.db.url)
    print(f"{where}: schema {before or '(none)'} -> {after}" if before != after else f"{where}: schema at {after}")
    return 0


@store_errors
def keys_create(args: argparse.Namespace) -> int:
    store = store_of(args)
    try:
        if store.dialect == "sqlite" and store.is_empty():  # a new (or empty) file is set up, as serve does
            store.migrate()
        store.check_schema()
        created = store.create_key(args.tenant, args.label, args.scope)
    finally:
        store.close()
    print(f"key {created.info.key_id} ({args.scope}) for tenant {args.tenant!r} (shown once; store it now):",
          file=sys.stderr)
    print(created.key)
    return 0


@store_errors
def keys_list(args: argparse.Namespace) -> int:
    store = store_of(args)
    try:
        store.check_schema()
        infos = store.list_keys(args.tenant)
    finally:
        store.close()
    print(f"{'key_id':<14} {'tenant':<20} {'scope':<6} {'created':<20} {'revoked':<20} label")
    for k in infos:
        revoked = k.revoked_at.strftime("%Y-%m-%d %H:%M:%S") if k.revoked_at else "-"
        print(f"{k.key_id:<14} {k.tenant:<20} {k.scope:<6} {k.created_at:%Y-%m-%d %H:%M:%S}  {revoked:<20} "
              f"{k.label or ''}")
    return 0


@store_errors
def keys_revoke(args: argparse.Namespace) -> int:
    store = store_of(args)
    try:
        store.check_schema()
        info = store.revoke_key(args.key_id)
    finally:
        store.close()
    print(f"revoked {info.key_id} (tenant {info.tenant!r})")
    return 0


@store_errors
def replay(args: argparse.Namespace) -> int:
    if bool(args.student) == bool(args.all):
        return fail("give a student id, or --all")
    store = store_of(args)
    teaching = None
    try:
        store.check_schema()
        targets = store.all_students(args.tenant) if args.all else _resolve(store, args.student, args.tenant)
        if isinstance(targets, int):
            return targets
        teaching = SyncTeaching(store)
        worst = 0
        for tenant_id, student_id in targets:
            report = teaching.replay(tenant_id, student_id, rebuild=args.rebuild)
            status = "ok" if report.ok else "DIFFERS"
            extra = " (snapshot rebuilt)" if report.rebuilt else ""
            print(f"{report.tenant}/{report.student_id}: {status}: {report.trials} trials, "
                  f"{report.decisions} decisions{extra}")
            for line in report.mismatches[:50]:
                print(f"  {line}")
            if len(report.mismatches) > 50:
                print(f"  ... and {len(report.mismatches) - 50} more")
            if not report.ok and not (report.rebuilt and all(m.startswith("snapshot") for m in report.mismatches)):
                worst = 1
        return worst
    finally:
        if teaching is not None:
            teaching.close()
        store.close()


def _resolve(store, student: str, tenant: str | None):
    found = store.find_student(student, tenant)
    if not found:
        return fail(f"no student {student!r}" + (f" in tenant {tenant!r}" if tenant else ""))
    if len(found) > 1:
        names = ", ".join(name for _, name in found)
        return fail(f"several tenants have a student {student!r} ({names}): add --tenant NAME")
    return [(found[0][0], student)]
