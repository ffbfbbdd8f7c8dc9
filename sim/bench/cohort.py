"""``teachd bench cohort``: a cohort taught one after another with a learned prior, against the flat prior (issue 16).

    teachd bench cohort --out cohort.json                       # the line: 40 students, refit every 5
    teachd bench cohort --population two-lines --students 40    # two lines in one cohort
    teachd bench cohort --students 10 --teacher-params '{"simulations": 1000}'   # quickly
    teachd bench cohort --outliers-under cohort.json --first-outlier 3 --outliers 6  # more outlier seeds
    teachd bench cohort --oracle                                # and the oracle on the same students

Prints the issue's measures (``sim.cohort``): the geometric mean over students
11-40 of trials under the learned prior / under the flat prior (same students,
same seeds); each outlier's trials under the last prior and the flat one; the
replay check of kept students after every later refit; and the fitted priors.
``--out`` writes the whole document as JSON. ``--outliers-under F.json`` teaches
only outliers, under the last prior of an earlier run's document ``F.json``.
"""

from __future__ import annotations

import dataclasses
import json
import sys

import numpy as np

from server.teaching.priors import Prior
from sim import cohort as cohorts
from sim.bench import report
from sim.cohort import DEFAULT_TEACHER, Cohort, Fit, Job, geometric_mean_ratio, teacher_params
from sim.zoo.population import POPULATIONS
from sim.zoo.run import CAP_PER_LEVEL, engine_for


def replay_check(doc: dict, cohort: Cohort) -> list[dict]:
    """Each kept student's transcript replayed from its config (the prior it started from, fitted before the
    later refits, which change nothing of it): the decisions and the final snapshot it was taught with."""
    out = []
    for i, (taught, fit) in doc["kept"].items():
        prior = doc["priors"][fit] if fit is not None else None
        student, seed = Job(cohort, prior, index=i).student()
        engine = engine_for(cohort.teacher, cohort.levels, student, seed, teacher_params(cohort, prior))
        decisions, _, state = engine.replay(taught.observations)
        out.append({"index": i, "fit": fit, "trials": len(taught.observations), "decisions": len(decisions),
                    "later_refits": len(doc["priors"]) - 1 - (-1 if fit is None else fit),
                    "same_decisions": decisions == taught.decisions,
                    "same_snapshot": json.dumps(state, sort_keys=True) == json.dumps(taught.state,
                                                                                     sort_keys=True)})
    return out


def summary(doc: dict) -> list[str]:
    n = len(doc["students"])
    lines = []
    if n >= 11:
        last = min(n, 40)
        lines.append(f"students 11-{last}: geometric mean of trials, learned prior / flat prior = "
                     f"{geometric_mean_ratio(doc, 11, last):.3f} (target <= 0.75)")
        if "oracle" in doc["students"][0]:
            bound = geometric_mean_ratio(doc, 11, last, "oracle")
            lines.append(f"students 11-{last}: oracle / flat prior = {bound:.3f} (no prior can beat the oracle, "
                         "which knows each student's parameters and state)")
    for direction in dict.fromkeys(o["direction"] for o in doc["outliers"]):
        r = np.array([o["prior"]["trials"] / o["flat"]["trials"] for o in doc["outliers"]
                      if o["direction"] == direction])
        lines.append(f"outlier {direction}: prior / flat = {np.mean(r):.3f} mean over {len(r)} seeds "
                     f"(min {r.min():.3f}, max {r.max():.3f}; target <= 1.10)")
    return lines


def table(doc: dict) -> str:
    known = bool(doc["students"]) and "oracle" in doc["students"][0]
    extra = (" oracle |", "---|") if known else ("", "")
    out = [f"| student | line | eps | lr | lapse | flat | prior | fit |{extra[0]}",
           f"|---|---|---|---|---|---|---|---|{extra[1]}"]
    for s in doc["students"]:
        p = s["params"]
        fit = "-" if s["prior"]["fit"] is None else s["prior"]["fit"]
        out.append(f"| {s['index'] + 1} | {s['line']} | {p['eps']:.2f} | {p['lr']:.3f} | {p['lapse']:.3f} | "
                   f"{_trials(s['flat'])} | {_trials(s['prior'])} | {fit} |"
                   + (f" {_trials(s['oracle'])} |" if known else ""))
    for o in doc["outliers"]:
        p = o["params"]
        out.append(f"| outlier {o['direction']} {o['repeat']} | 0 | {p['eps']:.2f} | {p['lr']:.3f} | "
                   f"{p['lapse']:.3f} | {o['flat']['trials']} | {o['prior']['trials']} | last |"
                   + (" |" if known else ""))
    return "\n".join(out)


def _trials(r: dict) -> str:
    return f"{r['trials']}" + (" (cap)" if r["capped"] else "")


def prior_text(prior: dict) -> str:
    comps = "; ".join(f"w {c['weight']:.2f} mean ({', '.join(f'{m:.2f}' for m in c['mean'])}) sd "
                      f"({', '.join(f'{s:.2f}' for s in c['sd'])})" for c in prior["components"])
    return f"{'/'.join(prior['params'])} (free coordinates): {comps}; broad {prior['broad']}"


def cohort_of(args) -> Cohort:
    """The cohort the command's arguments describe (its first cohort, with ``--repeats``)."""
    return Cohort(population=args.population, students=args.students, refit_every=args.refit_every,
                  teacher=args.teacher, teacher_params=json.loads(args.teacher_params or "{}"),
                  levels=args.levels, cap=args.levels * CAP_PER_LEVEL,
                  fit=Fit(components=args.components, broad=Fit.broad if args.broad is None else args.broad,
                          min_sd=args.min_sd),
                  outliers=args.outliers)


def _run(args) -> int:
    cohort = cohort_of(args)
    if args.outliers_under:
        return _outliers_only(args, cohort)
    docs = []
    say = None if args.quiet else (lambda text: print(text, file=sys.stderr, flush=True))
    for r in range(args.repeats):
        c = dataclasses.replace(cohort, first=r * args.students)
        # kept for the replay check: the first student under a fitted prior, and the last student
        keep = sorted({i for i in (args.refit_every, args.students - 1) if 0 <= i < args.students})
        doc = cohorts.run_cohort(c, workers=args.workers, keep=keep, progress=say, oracle=args.oracle)
        doc["replay"] = replay_check(doc, c)
        doc.pop("kept")
        docs.append(doc)
        print(table(doc))
        print()
        print("\n".join(summary(doc)))
        for rc in doc["replay"]:
            print(f"replay of student {rc['index'] + 1} (prior {rc['fit']}, {rc['trials']} trials) after "
                  f"{rc['later_refits']} later refits: decisions {'equal' if rc['same_decisions'] else 'DIFFER'}, "
                  f"snapshot {'equal' if rc['same_snapshot'] else 'DIFFERS'}")
        print("last prior:", prior_text(doc["priors"][-1]))
        print(f"wall_s = {doc['wall_s']:.1f}, cpu_s = {doc['cpu_s']:.1f} ({args.workers} workers)")
    if args.out:
        report.write_json(args.out, docs[0] if len(docs) == 1 else {"repeats": docs})
    # a replay that differs is a broken invariant, not a result: the command fails
    return 0 if all(rc["same_decisions"] and rc["same_snapshot"] for d in docs for rc in d["replay"]) else 1


def _outliers_only(args, cohort: Cohort) -> int:
    with open(args.outliers_under) as f:
        earlier = json.load(f)
    prior = Prior.model_validate(earlier["priors"][-1])
    if args.broad is not None:  # the same prior with another share of the flat one (what the share buys)
        prior = prior.model_copy(update={"broad": args.broad})
    doc = cohorts.run_outliers(cohort, prior, range(args.first_outlier, args.first_outlier + args.outliers),
                       workers=args.workers)
    doc["prior_from"] = args.outliers_under
    print("\n".join(summary({"students": [], **doc})))
    for o in doc["outliers"]:
        print(f"outlier {o['direction']} {o['repeat']}: flat {_trials(o['flat'])}, prior {_trials(o['prior'])}")
    print(f"wall_s = {doc['wall_s']:.1f}, cpu_s = {doc['cpu_s']:.1f} ({args.workers} workers)")
    if args.out:
        report.write_json(args.out, doc)
    return 0


def register(sub) -> None:
    p = sub.add_parser("cohort", help="a cohort taught one after another, the prior refit as students finish, "
                                      "against the flat prior (issue 16)")
    p.add_argument("--population", choices=list(POPULATIONS), default="line")
    p.add_argument("--students", type=int, default=40)
    p.add_argument("--refit-every", type=int, default=5, help="refit the prior after every K finished students")
    p.add_argument("--teacher", default=DEFAULT_TEACHER, help="a planner with a prior: pomcp-robust or pomcp")
    p.add_argument("--teacher-params", help='JSON, e.g. \'{"simulations": 2000}\'')
    p.add_argument("--levels", type=int, default=5, help="curriculum length N")
    p.add_argument("--components", type=int, default=Fit.components, help="Gaussians in the fitted prior")
    p.add_argument("--broad", type=float, default=None,
                   help=f"share of the flat prior beside them (default {Fit.broad}; with --outliers-under: "
                        "replaces the loaded prior's)")
    p.add_argument("--min-sd", type=float, default=Fit.min_sd, help="floor of every fitted sd")
    p.add_argument("--outliers", type=int, default=3, help="seeds per outlier direction (slow, fast)")
    p.add_argument("--repeats", type=int, default=1,
                   help="cohorts, each of other students of the population (and other outlier seeds)")
    p.add_argument("--outliers-under", metavar="F.json",
                   help="teach only outliers, under the last prior of an earlier run's --out document")
    p.add_argument("--first-outlier", type=int, default=0, help="with --outliers-under: the first outlier seed")
    p.add_argument("--oracle", action="store_true",
                   help="also teach every student with the oracle (it reads the student's true state): the bound "
                        "no prior can beat")
    p.add_argument("--workers", type=int, default=2, help="processes")
    p.add_argument("--out", help="write the results as JSON here")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=_run)
