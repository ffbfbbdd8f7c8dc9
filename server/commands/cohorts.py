"""``teachd cohort fit|show ID --tenant T``: fit a cohort's prior now, or show it and its history, on the database
directly (as ``teachd replay`` does), through the same use cases as the daemon."""

from __future__ import annotations

import argparse

from ..service import SyncTeaching
from ..service.cohorts import PriorVersion, prior_versions
from ._common import add_db_option, store_errors, store_of


def register(sub) -> None:
    cohort = sub.add_parser("cohort", help="a cohort's learned prior: fit it now, or show it")
    csub = cohort.add_subparsers(dest="cohort_command", metavar="ACTION", required=True)
    fit = csub.add_parser("fit", help="fit the cohort's prior on its finished students; store the next version",
                          description="Students created in the cohort from now on start from it; those created "
                          "before keep theirs. Exit status 2 (with why) when it cannot be fit.")
    show = csub.add_parser("show", help="the cohort, its current prior and every version before it")
    for p in (fit, show):
        p.add_argument("cohort", help="cohort id")
        p.add_argument("--tenant", required=True, help="tenant name")
        add_db_option(p)
    fit.set_defaults(func=cohort_fit)
    show.set_defaults(func=cohort_show)


@store_errors
def cohort_fit(args: argparse.Namespace) -> int:
    store = store_of(args)
    teaching = None
    try:
        store.check_schema()
        tenant_id = store.find_tenant(args.tenant)
        teaching = SyncTeaching(store)
        record = teaching.fit_cohort(tenant_id, args.cohort, "cli")
        _, versions = prior_versions(store, tenant_id, args.cohort)
    finally:
        if teaching is not None:
            teaching.close()
        store.close()
    print(f"{args.tenant}/{args.cohort}: prior version {record.version}, fit on {len(record.fit_on)} students")
    _print_version(versions[-1])
    return 0


@store_errors
def cohort_show(args: argparse.Namespace) -> int:
    store = store_of(args)
    try:
        store.check_schema()
        tenant_id = store.find_tenant(args.tenant)
        cohort, versions = prior_versions(store, tenant_id, args.cohort)
    finally:
        store.close()
    teacher = cohort.config["teacher"]["name"]
    state = "archived" if cohort.archived_at else "open"
    print(f"{args.tenant}/{cohort.cohort_id} ({state}): teacher {teacher}, {cohort.students} students, "
          f"{cohort.finished} finished; " + (f"refit after every {cohort.refit_every} finished"
                                              if cohort.refit_every else "refit only when asked"))
    if not versions:
        print("  no prior yet: new students start from the teacher's flat prior")
    for v in versions:
        _print_version(v)
    if versions:
        print("  fit on (each belief read at its finish): "
              + ", ".join(f"{s['student_id']} ({_finish(s)})" for s in versions[-1].record.fit_on))
    return 0


def _finish(fit_on: dict) -> str:
    """Where a fit read a student's belief: ``graduated after trial 41``, ``archived after trial 12``; a version
    fit before fits said so, ``read after trial 41``."""
    return f"{fit_on.get('finished') or 'read'} after trial {fit_on.get('trials')}"


def _print_version(v: PriorVersion) -> None:
    r = v.record
    params = "  ".join(f"{p} {s['mean']:.3g} ± {s['sd']:.2g} [{s['q05']:.3g}, {s['q95']:.3g}]"
                       for p, s in v.summary.items())
    print(f"  v{r.version}  {r.fitted_at:%Y-%m-%d %H:%M:%S}  {r.trigger:<12} {len(r.fit_on):>4} students  {params}")
