"""A cohort (``sim.cohort.Cohort``) taught through a real daemon, its prior refit by the daemon (issue 16).

``run_cohort_via_daemon(url, key, cohort, reference)`` does over HTTP what
``sim.cohort.run_cohort`` does in-process:

1. ``PUT /v1/cohorts/{id}``: the shared part of the config that
   ``sim.zoo.run.engine_for`` gives the in-process run (curriculum, teacher and
   its parameters, ``decide_every``, counting rules) and ``refit_every``.
2. For each group of ``refit_every`` students, in index order: ``PUT`` each
   one with ``"cohort"`` and its own seed (it takes the cohort's current
   prior), teach them at once (a thread and a ``TeachdClient`` each): every
   trial of the zoo student (``sim.zoo.run.step``, the zoo's stopping rule and
   cap) is posted and the daemon's assignment followed; then archive it
   (stopped by the trainer: it counts as finished) and wait until the cohort's
   prior counts the whole group (poll ``GET .../prior``) before the next group.
   ``refit="auto"``: the daemon's automatic refit after every ``refit_every``
   finished students; ``refit="driver"``: the cohort never refits by itself
   (``refit_every`` 0) and the driver asks for each fit (``POST .../prior/fit``)
   once the group is archived.
3. Outliers: created in the cohort after its last refit (so under its last
   prior) and never archived (they would count as finished).

The flat arm is the in-process run's (``reference``: the same students and
seeds under the same config), unless ``flat_via_daemon``: then a second cohort
with ``refit_every`` 0 teaches every student and outlier under the flat prior.

Decisions are a pure function of config and transcript, and the daemon's fit
is ``priors.fit_prior`` with the defaults of ``sim.cohort.Fit`` on the finished
students' stored states, so every number should equal the in-process run's:
``cross_check`` compares trials, the prior each student started from (its
stored ``teacher.params.prior``) and its whole teacher config. Student ids are
zero-padded (``-s007``) because the daemon reads finished students in id order,
the in-process run in index order, and the fit's sums in another order would
round differently.

They are, with either ``refit``. The daemon counts a student as finished when
its teacher graduates it, which ``pomcp-robust`` mostly does a few trials
before the true state is proficient, and the driver teaches on to proficiency
(the in-process rule); a refit that starts meanwhile still reads that
student's belief at its graduation (the daemon reads every finished student at
its finish, docs/cohorts.md), as the in-process run does
(``sim.cohort.posterior``), so no prior depends on when a refit ran.
``cross_check`` names, for each fit that differs, whether it was fit on
students taught under a version that differed already.

Every trial is posted alone, as ``sim.zoo.run.teach`` reports it: the student's
level can change after any trial (a block end, or the ``decide_every``-th).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
import uuid
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from contextlib import ExitStack
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from clients.bench import LOCAL_DAEMON
from clients.http import ApiError, CohortPrior, TeachdClient
from clients.http.models import Trial
from clients.testing import local_server, teachd_command
from sim import cohort as cohorts
from sim.bench import cohort as cohort_cli
from sim.bench import report
from sim.cohort import OUTLIER_DIRECTIONS, Cohort, Job, teacher_params
from sim.zoo.population import population
from sim.zoo.run import engine_for, step

REFITS = ("auto", "driver")
#: How long the driver waits for the daemon to store a refit (a fit of 40 students takes a few seconds).
FIT_WAIT_S = 600.0


class DaemonError(RuntimeError):
    """The daemon refused a request of the benchmark, or did not do what the benchmark waits for."""


@dataclass(frozen=True)
class Taught:
    """One student taught through the daemon."""

    student_id: str
    trials: int
    capped: bool
    prior_version: int | None  # the version of the cohort's prior it started from (None: the flat prior)
    config: dict[str, Any]  # its stored record (``clients.http.Student`` as a dict), as GET /v1/students/{id} shows it
    graduated_at: int | None  # the trial after which the daemon's teacher graduated it (None: never)
    archived_at: str | None  # when the archive was stored (None: not archived)
    cpu_s: float  # the CPU time of its client thread (the simulated student, HTTP)


def cohort_body(cohort: Cohort, refit_every: int) -> dict[str, Any]:
    """The cohort's ``PUT`` body: the config ``engine_for`` builds for its students, less the seed."""
    student, seed = Job(cohort, None, index=0).student()
    config = engine_for(cohort.teacher, cohort.levels, student, seed, teacher_params(cohort, None)).config
    return {**config.model_dump(mode="json", exclude={"seed"}), "refit_every": refit_every,
            "metadata": {"source": "clients.cohort_bench", "population": cohort.population, "first": cohort.first}}


def _daemon(what: str, call: Callable[[], Any]) -> Any:
    """``call()`` (a ``TeachdClient`` method); ``DaemonError`` saying what the benchmark asked when refused."""
    try:
        return call()
    except ApiError as exc:
        raise DaemonError(f"{what}: {exc}") from exc


def teach_one(url: str, key: str | None, student_id: str, cohort_id: str, job: Job, archive: bool = True) -> Taught:
    """Create ``job``'s student in the cohort, post its trials and follow the daemon until it is proficient (or
    the cap), then archive it."""
    c0 = time.thread_time()  # its own thread's: the students of a group run at once
    student, seed = job.student()
    c = job.cohort
    with TeachdClient(url, key, timeout_s=120.0) as api:
        made = _daemon(f"PUT /v1/students/{student_id}", lambda: api.put_student(
            student_id, cohort=cohort_id, seed=seed,
            metadata={"index": job.index, "direction": job.direction, "repeat": job.repeat}))
        level, graduated_at = made.assignment.level, None
        trials, capped = c.cap, True
        for t in range(1, c.cap + 1):
            trial = step(student, level, c.levels)
            if trial is None:
                trials, capped = t, False
                break
            posted = api.post_trials(student_id, [Trial(level=trial.level, outcome=trial.outcome,  # type: ignore[arg-type]
                                                        trial_id=f"t{t}")], block_end=trial.block_end)
            assignment = posted.assignment
            while assignment.decision_pending:  # slower than the client's wait: wait on
                assignment = api.get_assignment(student_id, wait_s=30.0)
            if graduated_at is None and assignment.graduated:
                graduated_at = t
            level = assignment.level
        archived = _daemon(f"POST /v1/students/{student_id}/archive",
                           lambda: api.archive_student(student_id)) if archive else None
        stored = _daemon(f"GET /v1/students/{student_id}", lambda: api.get_student(student_id))
    archived_at = archived.archived_at.isoformat() if archived is not None and archived.archived_at else None
    return Taught(student_id, trials, capped, made.prior_version, asdict(stored), graduated_at, archived_at,
                  time.thread_time() - c0)


def _prior(api: TeachdClient, cohort_id: str) -> CohortPrior:
    return _daemon(f"GET /v1/cohorts/{cohort_id}/prior", lambda: api.get_prior(cohort_id))


def wait_for_fit(api: TeachdClient, cohort_id: str, finished: set[str], timeout_s: float = FIT_WAIT_S
                 ) -> CohortPrior:
    """The cohort's prior (``GET .../prior``) once its current version was fit on every student of ``finished``."""
    deadline = time.monotonic() + timeout_s
    while True:
        prior = _prior(api, cohort_id)
        if prior.current is not None and finished <= {f.student_id for f in prior.fit_on}:
            return prior
        if time.monotonic() > deadline:
            version = prior.current.version if prior.current else None
            raise DaemonError(f"cohort {cohort_id!r}: no prior fit on its {len(finished)} finished students after "
                              f"{timeout_s:.0f} s (current version: {version}); is "
                              "its refit_every the driver's group size?")
        time.sleep(0.2)


def run_cohort_via_daemon(url: str, key: str | None, cohort: Cohort, reference: dict[str, Any], *,
                          refit: str = "auto", concurrency: int | None = None, flat_via_daemon: bool = False,
                          cohort_id: str | None = None,
                          progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """The cohort through the daemon at ``url``; ``reference``: ``sim.cohort.run_cohort``'s document of the same
    cohort (the flat arm, unless ``flat_via_daemon``; and what ``cross_check`` compares with).

    Returns a document of ``run_cohort``'s shape (``sim.bench.cohort.table`` and ``summary`` read it), its
    ``priors`` the daemon's, plus ``daemon``: the cohort ids, the refit mode, per student and outlier its id,
    ``prior_version``, stored prior and ``graduated_at``, and per version when it was fit."""
    if refit not in REFITS:
        raise ValueError(f"refit: one of {', '.join(REFITS)}, not {refit!r}")
    n, k = cohort.students, cohort.refit_every
    if k < 2:
        raise ValueError("refit_every: 2 or more (the daemon fits a prior on at least 2 finished students)")
    cid = cohort_id or f"cbench-{uuid.uuid4().hex[:8]}"
    width = len(str(n))
    sid = lambda i: f"{cid}-s{i + 1:0{width}d}"  # noqa: E731  (id order = index order: the fit's order)
    workers = concurrency or k
    t0, c0 = time.perf_counter(), time.process_time()
    taught: list[Taught] = []
    priors: list[dict[str, Any]] = []
    fits: list[dict[str, Any]] = []
    with TeachdClient(url, key, timeout_s=120.0) as api, ThreadPoolExecutor(workers) as pool:
        _put_cohort(api, cid, cohort_body(cohort, k if refit == "auto" else 0))
        for start in range(0, n, k):
            block = range(start, min(start + k, n))
            taught += pool.map(lambda i: teach_one(url, key, sid(i), cid, Job(cohort, None, index=i)), block)
            if refit == "driver" or block.stop - start < k:  # a short last group triggers no automatic refit
                _daemon(f"POST /v1/cohorts/{cid}/prior/fit", lambda: api.fit_prior(cid))
            prior = wait_for_fit(api, cid, {t.student_id for t in taught})
            assert prior.current is not None and prior.current.fitted_at is not None  # wait_for_fit: a version
            priors.append(prior.prior)
            fits.append({"version": prior.current.version, "fitted_at": prior.current.fitted_at.isoformat(),
                         "after": block.stop})
            _say(progress, f"daemon: {block.stop}/{n} students, prior version {prior.current.version}, "
                           f"{time.perf_counter() - t0:.0f} s")
        r0 = cohort.first // max(n, 1) * cohort.outliers
        outlier_jobs = [Job(cohort, None, direction=d, repeat=r) for d in OUTLIER_DIRECTIONS
                        for r in range(r0, r0 + cohort.outliers)]
        out_ids = [f"{cid}-outlier-{j.direction}-{j.repeat}" for j in outlier_jobs]
        outliers = list(pool.map(lambda j, s: teach_one(url, key, s, cid, j, archive=False), outlier_jobs, out_ids))
        _say(progress, f"daemon: {len(outliers)} outliers, {time.perf_counter() - t0:.0f} s")
        flat = flat_outliers = None
        if flat_via_daemon:
            fid = f"{cid}-flat"
            _put_cohort(api, fid, cohort_body(cohort, 0))
            flat = list(pool.map(lambda i: teach_one(url, key, f"{fid}-s{i + 1:0{width}d}", fid,
                                                     Job(cohort, None, index=i)), range(n)))
            flat_outliers = list(pool.map(lambda j: teach_one(url, key, f"{fid}-outlier-{j.direction}-{j.repeat}",
                                                              fid, j, archive=False), outlier_jobs))
            _say(progress, f"daemon: flat arm, {time.perf_counter() - t0:.0f} s")
    pop = population(cohort.population)
    students = []
    for i, t in enumerate(taught):
        line, p = pop.draw(cohort.first + i)
        ref = reference["students"][i]
        students.append({"index": i, "line": line, "params": p, "seed": pop.student_seed(cohort.first + i),
                         "flat": _record(flat[i]) if flat else ref["flat"],
                         "prior": {**_record(t), "fit": None if t.prior_version is None else t.prior_version - 1}})
    outlier_rows = []
    for j, (job, t) in enumerate(zip(outlier_jobs, outliers, strict=True)):
        ref = reference["outliers"][j]
        outlier_rows.append({"direction": job.direction, "repeat": job.repeat, "params": ref["params"],
                             "seed": ref["seed"], "flat": _record(flat_outliers[j]) if flat_outliers else ref["flat"],
                             "prior": _record(t)})
    everyone = taught + outliers + (flat or []) + (flat_outliers or [])
    return {"config": {**asdict(cohort), "concurrency": workers}, "wall_s": time.perf_counter() - t0,
            "cpu_s": time.process_time() - c0, "students": students, "outliers": outlier_rows, "priors": priors,
            "daemon": {"url": url, "cohort_id": cid, "refit": refit, "flat": "daemon" if flat_via_daemon else
                       "in-process", "fits": fits, "client_cpu_s": sum(t.cpu_s for t in everyone),
                       "students": [_daemon_record(t) for t in taught],
                       "outliers": [_daemon_record(t) for t in outliers],
                       "flat_students": [_daemon_record(t) for t in flat or []]}}


def _put_cohort(api: TeachdClient, cohort_id: str, body: dict[str, Any]) -> None:
    """``PUT /v1/cohorts/{id}`` of a ``cohort_body``."""
    config = {k: v for k, v in body.items() if k not in ("curriculum", "teacher")}
    _daemon(f"PUT /v1/cohorts/{cohort_id}",
            lambda: api.put_cohort(cohort_id, body["curriculum"], body["teacher"], **config))


def _record(t: Taught) -> dict[str, Any]:
    return {"trials": t.trials, "capped": t.capped}


def _daemon_record(t: Taught) -> dict[str, Any]:
    return {"student_id": t.student_id, "trials": t.trials, "capped": t.capped, "prior_version": t.prior_version,
            "teacher": t.config["teacher"], "graduated_at": t.graduated_at, "archived_at": t.archived_at}


def cross_check(doc: dict[str, Any], reference: dict[str, Any], cohort: Cohort) -> dict[str, Any]:
    """Every difference between the daemon's run and the in-process one: per student the trials (and capped), the
    prior it started from, and its whole teacher config (the daemon's stored one against ``engine_for``'s for
    the same prior); per outlier its trials; and the fitted priors. ``{"differences": [...], "compared": n}``."""
    diffs: list[str] = []
    d = doc["daemon"]
    pairs = [(f"student {i + 1}", row["prior"], rec, reference["students"][i]["prior"])
             for i, (row, rec) in enumerate(zip(doc["students"], d["students"], strict=True))]
    pairs += [(f"outlier {row['direction']} {row['repeat']}", row["prior"], rec, reference["outliers"][j]["prior"])
              for j, (row, rec) in enumerate(zip(doc["outliers"], d["outliers"], strict=True))]
    other_prior: list[int] = []  # students (0-based) who started from a prior other than the in-process one
    for n, (name, got, rec, want) in enumerate(pairs):
        if (got["trials"], got["capped"]) != (want["trials"], want["capped"]):
            diffs.append(f"{name}: {got['trials']} trials through the daemon, {want['trials']} in-process")
        fit = want.get("fit", len(reference["priors"]) - 1)  # an outlier: under the last prior
        want_prior = reference["priors"][fit] if fit is not None else None
        if rec["teacher"]["params"].get("prior") != want_prior:
            diffs.append(f"{name}: started from prior version {rec['prior_version']}, which differs from the "
                         f"in-process run's fit {fit}")
            other_prior.append(n)
        elif rec["teacher"] != _teacher(cohort, want_prior):
            diffs.append(f"{name}: its stored teacher config differs from the in-process run's")
    if d["flat_students"]:
        for i, rec in enumerate(d["flat_students"]):
            want = reference["students"][i]["flat"]
            if (rec["trials"], rec["capped"]) != (want["trials"], want["capped"]):
                diffs.append(f"student {i + 1} under the flat prior: {rec['trials']} trials through the daemon, "
                             f"{want['trials']} in-process")
    for v, (got, want) in enumerate(zip(doc["priors"], reference["priors"], strict=False)):
        if got != want:
            diffs.append(f"prior version {d['fits'][v]['version']} differs from the in-process fit {v}"
                         + _why(doc, v, other_prior))
    if len(doc["priors"]) != len(reference["priors"]):
        diffs.append(f"{len(doc['priors'])} priors fit by the daemon, {len(reference['priors'])} in-process")
    return {"differences": diffs, "compared": len(pairs)}


def _teacher(cohort: Cohort, prior: dict[str, Any] | None) -> dict[str, Any]:
    student, seed = Job(cohort, prior, index=0).student()
    config = engine_for(cohort.teacher, cohort.levels, student, seed, teacher_params(cohort, prior)).config
    return config.model_dump(mode="json")["teacher"]


def _why(doc: dict[str, Any], v: int, other_prior: list[int]) -> str:
    """Why the ``v``-th fit may differ: it was fit on students taught under an earlier version that differed
    already (nothing else explains a difference: each belief is read at its student's finish, a function of the
    transcript)."""
    fit = doc["daemon"]["fits"][v]
    earlier = [i + 1 for i in other_prior if i < fit["after"]]
    return f": fit on students {_spans(earlier)}, taught under a version that differed already" if earlier else ""


def _spans(xs: list[int]) -> str:
    """1, 2, 3, 5 -> '1-3, 5'."""
    out: list[str] = []
    for x in xs:
        if out and x == int(out[-1].split("-")[-1]) + 1:
            out[-1] = f"{out[-1].split('-')[0]}-{x}"
        else:
            out.append(str(x))
    return ", ".join(out)


def replay(students: list[str], db_url: str, tenant: str | None = None) -> list[dict[str, Any]]:
    """``teachd replay STUDENT --db URL`` of each: ``{"student_id", "ok", "output"}``."""
    out = []
    env = {k: v for k, v in os.environ.items() if not k.startswith("TEACHD_") or k == "TEACHD_EXECUTABLE"}
    for s in students:
        done = subprocess.run([*teachd_command(), "replay", s, "--db", db_url,
                               *(["--tenant", tenant] if tenant else [])],
                              capture_output=True, text=True, timeout=600, check=False, env=env)
        text = (done.stdout + done.stderr).strip()
        out.append({"student_id": s, "ok": done.returncode == 0 and ": ok:" in done.stdout, "output": text})
    return out


def command(args, in_process: Callable[[Any], int]) -> int:
    """``teachd bench cohort``: with ``--daemon [URL]``, through the daemon (module docstring); else in-process.

    Prints the in-process mode's table and measures, then the cross-check with the in-process run (computed
    here, or read from ``--compare F.json``) and the replay of the students taught before later refits. Exit 1
    when anything differs or a replay fails: either is a broken invariant, not a result."""
    if args.daemon is None:
        return in_process(args)
    if args.outliers_under or args.repeats != 1:
        print("teachd bench cohort --daemon: one cohort (no --repeats, no --outliers-under)", file=sys.stderr)
        return 2
    cohort = cohort_cli.cohort_of(args)
    say = None if args.quiet else (lambda text: print(text, file=sys.stderr, flush=True))
    if args.compare:
        reference = json.loads(Path(args.compare).read_text())
        if {**reference["config"], "workers": None} != {**asdict(cohort), "workers": None}:
            print(f"teachd bench cohort --daemon: {args.compare} is another cohort's run (its config differs): "
                  "give the same options, or leave --compare out", file=sys.stderr)
            return 2
    else:
        reference = cohorts.run_cohort(cohort, workers=args.workers, progress=say)
        reference.pop("kept")
    key: str | None
    db: str | None
    pid: int | None
    with ExitStack() as stack:
        if args.daemon == LOCAL_DAEMON:
            server = stack.enter_context(local_server())
            url, key, db, pid = server.url, server.key, server.db_url, server.process.pid  # type: ignore[union-attr]
        else:
            url, key, db, pid = args.daemon, args.key or os.environ.get("TEACHD_KEY"), args.db, None
        before = _tree_cpu_s(pid)
        doc = run_cohort_via_daemon(url, key, cohort, reference, refit=args.refit, concurrency=args.concurrency,
                                    flat_via_daemon=args.flat_via_daemon, progress=say)
        if pid is not None:
            doc["daemon"]["server_cpu_s"] = _tree_cpu_s(pid) - before
        # replayed after the whole cohort: the first student (before every refit), the first under a fitted
        # prior and the last
        kept = sorted({i for i in (0, cohort.refit_every, cohort.students - 1) if 0 <= i < cohort.students})
        ids = [doc["daemon"]["students"][i]["student_id"] for i in kept]
        doc["replay"] = replay(ids, db, args.tenant) if db else []
    doc["cross_check"] = cross_check(doc, reference, cohort)
    doc["in_process"] = reference
    _print(doc, args, kept)
    if args.out:
        report.write_json(args.out, doc)
    ok = not doc["cross_check"]["differences"] and all(r["ok"] for r in doc["replay"])
    return 0 if ok else 1


def _print(doc: dict[str, Any], args, kept: list[int]) -> None:
    d = doc["daemon"]
    print(f"through the daemon ({d['url']}, cohort {d['cohort_id']}, refit {d['refit']}; flat arm {d['flat']})")
    print(cohort_cli.table(doc))
    print()
    print("\n".join(cohort_cli.summary(doc)))
    check = doc["cross_check"]
    if check["differences"]:
        print(f"cross-check with the in-process run: {len(check['differences'])} differences")
        for line in check["differences"]:
            print(f"  {line}")
    else:
        print(f"cross-check with the in-process run: {check['compared']} students and outliers, the same trials, "
              f"priors and teacher configs; {len(doc['priors'])} priors equal")
    for i, r in zip(kept, doc["replay"], strict=False):
        later = sum(f["after"] > i for f in d["fits"])
        print(f"teachd replay {r['student_id']} (student {i + 1}) after {later} later refits: "
              f"{'ok' if r['ok'] else 'FAILED: ' + r['output']}")
    if not doc["replay"]:
        print("replay: skipped (give --db URL: the daemon's database)")
    print("last prior:", cohort_cli.prior_text(doc["priors"][-1]))
    server = f", daemon CPU {d['server_cpu_s']:.1f} s" if "server_cpu_s" in d else ""
    print(f"wall_s = {doc['wall_s']:.1f}, client CPU {d['client_cpu_s']:.1f} s{server}; in-process run: wall "
          f"{doc['in_process']['wall_s']:.1f} s, CPU {doc['in_process']['cpu_s']:.1f} s")


def _tree_cpu_s(pid: int | None) -> float:
    """CPU seconds of process ``pid`` and its descendants so far (Linux ``/proc``; 0 elsewhere or without one)."""
    if pid is None or not Path("/proc/self/stat").exists():
        return 0.0
    parent: dict[int, int] = {}
    times: dict[int, float] = {}
    tick = os.sysconf("SC_CLK_TCK")
    for p in Path("/proc").iterdir():
        if not p.name.isdigit():
            continue
        try:
            fields = p.joinpath("stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        parent[int(p.name)] = int(fields[1])  # after the name: state, ppid, ...; utime..cstime are 12-15
        times[int(p.name)] = sum(int(x) for x in fields[11:15]) / tick
    tree, frontier = {pid}, [pid]
    while frontier:
        frontier = [c for c, pp in parent.items() if pp in frontier and c not in tree]
        tree.update(frontier)
    return sum(times.get(p, 0.0) for p in tree)


def _say(progress: Callable[[str], None] | None, text: str) -> None:
    if progress:
        progress(text)
