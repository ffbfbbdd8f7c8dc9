"""``teachd rig``: trial records in (file, followed file, stdin), levels out (stdout, file, command).

The loop: read what the source has (complete lines only), spool it durably
with the source's new position, deliver what is spooled when the daemon
answers (backing off while it does not), hand fresh levels to the outputs.

Bad records are logged with their line number and the reason, kept in the
spool's ``rejected`` table (``teachd rig --status`` lists them), and skipped;
the client goes on. Exit status: 0 when the input is read and everything is
delivered (or, following, on SIGINT/SIGTERM); 1 when a finished input could not
all be delivered within ``--deliver-timeout`` (the rest stays spooled: run
again); 2 on a configuration error.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import sqlite3
import sys
import time

from .records import RecordError, RecordOptions, parse_record
from .rig import Rig, RigError, SubjectConfig
from .sinks import CommandSink, FileSink, LineSink, Sink
from .sources import FileSource, Item, StreamSource, format_for
from .spool import Position, Refusal, Spool, SpoolLocked, default_spool_path

log = logging.getLogger("teachd.rig")

DEFAULT_URL = "http://127.0.0.1:8470"

# `teachd rig --help` (raw: the line breaks are these)
DESCRIPTION = ("Trial records in (a file, a file followed as it grows, or stdin; JSON lines or CSV), "
               "the next level out\n(a line on stdout, a file the rig reads, or a command). Trials are "
               "spooled on local disk until the daemon\nacknowledges them: killing the client, or losing "
               "the daemon, loses nothing.")
EPILOG = ("Fields: subject_id, session_id, trial_index, outcome (or correct, feedbackType), level, "
          "start_time,\nstop_time, response_time, stimulus, rig_id, and their usual aliases (see "
          "clients/lab_rig/records.py).\nA bad record is logged with its line number and the reason, "
          "kept in the spool's refused list\n(--status shows it) and skipped; the client goes on.")


def register(sub) -> None:
    p = sub.add_parser("rig", help="the lab-rig client: trial records in, the next level out",
                       formatter_class=argparse.RawDescriptionHelpFormatter, description=DESCRIPTION,
                       epilog=EPILOG)
    p.add_argument("input", nargs="?", default="-",
                   help="JSON-lines or CSV file of trial records; - for stdin")
    p.add_argument("--follow", "-f", action="store_true", help="keep reading the file as it grows")
    p.add_argument("--format", choices=("jsonl", "csv", "tsv"), default=None,
                   help="input format (default: from the suffix; stdin: jsonl)")
    p.add_argument("--from-start", action="store_true",
                   help="read the file from its start, not from where this spool left it")
    g = p.add_argument_group("daemon")
    g.add_argument("--url", default=os.environ.get("TEACHD_URL", DEFAULT_URL), help="$TEACHD_URL")
    g.add_argument("--key", default=os.environ.get("TEACHD_KEY"), help="API key ($TEACHD_KEY)")
    g.add_argument("--timeout", type=float, default=5.0, help="seconds per request")
    g.add_argument("--spool", default=None, help="SQLite spool file (default $TEACHD_RIG_SPOOL or "
                   "~/.local/state/teachd/rig-spool.sqlite)")
    g = p.add_argument_group("subjects (registered on first sight)")
    g.add_argument("--levels", type=int, default=None, help="discrete curriculum of N levels")
    g.add_argument("--curriculum", type=_json_arg, default=None,
                   help="curriculum as JSON (instead of --levels)")
    g.add_argument("--level-params", type=_json_objects_arg, default=None,
                   help="with --levels: the task parameters of each level as a JSON array of objects, level 1 "
                        "first; they come with every assignment (--json, {params}, $TEACHD_PARAMS)")
    g.add_argument("--applies", choices=("now", "next_trial", "next_session"), default=None,
                   help="when a new level applies on the rig (default: the daemon's, next_trial)")
    g.add_argument("--teacher", default="incremental", help="teacher name (GET /v1/teachers)")
    g.add_argument("--teacher-params", type=_json_arg, default=None, help="teacher parameters as JSON")
    g.add_argument("--estimator", default=None, help="estimator name")
    g.add_argument("--decide-every", type=int, default=3, help="counted trials per decision")
    g.add_argument("--count-omission", action="store_true", help="count omissions as failures")
    g.add_argument("--count-abort", action="store_true", help="count aborts as failures")
    g.add_argument("--max-off-level", type=int, default=None, metavar="N",
                   help="stop (exit status 2) after N off-level trials in a row (default: never; a backlog "
                   "delivered after an outage is off-level by construction)")
    g.add_argument("--count-late", action="store_true",
                   help="keep a trial run at the level the teacher just left (the rig a trial behind) as evidence "
                   "about that level (verdict late) instead of off_level; teachers with an estimator or a belief")
    g.add_argument("--local-engine", action="store_true",
                   help="keep teaching while the daemon is unreachable: the rig runs the subject's engine itself "
                   "from the daemon's last snapshot, and the daemon checks its decisions when it is back "
                   "(docs/clients.md)")
    g.add_argument("--seed", type=int, default=None,
                   help="teacher seed for every new subject (default: derived from each subject's id)")
    g.add_argument("--subject", action="append", default=[],
                   help="register this subject now and output its first level (repeatable)")
    g.add_argument("--level-offset", type=int, default=0,
                   help="added to the rig's levels on the way in, taken off on the way out "
                   "(1: stages from 0)")
    g.add_argument("--student-prefix", default="", help="prefix of the teachd student ids")
    g = p.add_argument_group("output")
    g.add_argument("--level-file", default=None, help="write the current level here, atomically ({subject}: "
                   "one file per subject)")
    g.add_argument("--level-command", default=None,
                   help="run this with each new level: {level} {subject} {decision} {seq} {difficulty} "
                        "{params} (the level's task parameters as JSON) {applies}")
    g.add_argument("--stdout", action="store_true", help="a line per level on stdout (the default when no "
                   "other output is given)")
    g.add_argument("--json", action="store_true", help="outputs carry the whole assignment as JSON")
    g.add_argument("--emit", choices=("every", "change"), default="every",
                   help="output every answer, or only a changed level")
    g = p.add_argument_group("loop")
    g.add_argument("--poll", type=float, default=0.2, help="seconds between reads of a followed input")
    g.add_argument("--retry-max", type=float, default=10.0,
                   help="longest wait between tries of a down daemon")
    g.add_argument("--deliver-timeout", type=float, default=60.0,
                   help="when the input is finished: how long to keep trying to deliver before exiting 1")
    g.add_argument("--status", action="store_true",
                   help="print the spool's counts and last refusals, then exit")
    p.set_defaults(func=main)


def _json_arg(text: str):
    try:
        value = json.loads(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"not JSON ({exc}): {text!r}") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"a JSON object is needed, e.g. '{{\"levels\": 5}}', not {text!r}")
    return value


def _json_objects_arg(text: str):
    """A JSON array of objects (one per level)."""
    try:
        value = json.loads(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"not JSON ({exc}): {text!r}") from None
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        raise argparse.ArgumentTypeError("a JSON array of objects is needed, one per level, level 1 first, e.g. "
                                         f"'[{{\"contrast\": 1.0}}, {{\"contrast\": 0.5}}]', not {text!r}")
    return value


def _subject_config(args) -> SubjectConfig:
    if args.curriculum is None and args.levels is None:
        curriculum = None
    else:
        curriculum = args.curriculum or {"kind": "discrete", "levels": args.levels}
        if args.level_params is not None:
            curriculum = {**curriculum, "params": args.level_params}
    teacher = {"name": args.teacher, "params": args.teacher_params or {}}
    return SubjectConfig(curriculum=curriculum, teacher=teacher,
                         estimator={"name": args.estimator} if args.estimator else None,
                         decide_every=args.decide_every, count_omission=args.count_omission,
                         count_abort=args.count_abort, seed=args.seed, applies=args.applies,
                         count_late=args.count_late)


def _sinks(args) -> list[Sink]:
    sinks: list[Sink] = []
    if args.level_file:
        sinks.append(FileSink(args.level_file, as_json=args.json))
    if args.level_command:
        sinks.append(CommandSink(args.level_command))
    if args.stdout or not sinks:
        sinks.append(LineSink(as_json=args.json))
    return sinks


def main(args: argparse.Namespace) -> int:
    if args.status:  # read only, without the spool's lock: works while a client delivers from it
        try:
            return _status(Spool(args.spool or default_spool_path(), read_only=True))
        except (FileNotFoundError, sqlite3.Error) as exc:
            print(f"teachd rig: {exc}", file=sys.stderr)
            return 2
    try:
        spool = Spool(args.spool or default_spool_path())
    except SpoolLocked as exc:
        print(f"teachd rig: {exc}", file=sys.stderr)
        return 2
    config = _subject_config(args)
    if config.curriculum is None:
        spool.close()
        print("teachd rig: give the curriculum new subjects get: --levels N, or --curriculum JSON",
              file=sys.stderr)
        return 2
    options = RecordOptions(level_offset=args.level_offset, student_prefix=args.student_prefix)
    from .daemon import make_client
    rig = Rig(make_client(args.url, args.key, timeout_s=args.timeout, max_refusals=args.max_off_level), spool,
              config, options=options,
              sinks=_sinks(args), on_change_only=args.emit == "change", retry_max_s=args.retry_max,
              local_engine=args.local_engine)
    stop = _Stop()
    try:
        return _loop(args, rig, options, stop)
    except RigError as exc:
        print(f"teachd rig: {exc}", file=sys.stderr)
        return 2
    finally:
        counts = spool.counts()
        log.info("stopping: %d delivered, %d spooled, %d refused; this run: %d off-level and %d more not "
                 "counted (stored, not counted)", counts["delivered"], counts["pending"], counts["rejected"],
                 rig.not_counted["off_level"], rig.not_counted.total() - rig.not_counted["off_level"])
        rig.close()


class _Stop:
    """SIGTERM and SIGINT end the loop between steps (the spool is durable at every step anyway)."""

    def __init__(self):
        self.requested = False
        try:
            for sig in (signal.SIGTERM, signal.SIGINT):
                signal.signal(sig, self._handle)
        except ValueError:  # not the main thread (embedded, tests): the caller stops us
            pass

    def _handle(self, signum, frame) -> None:
        self.requested = True


def _open_source(args, spool: Spool):
    if args.input == "-":
        return StreamSource(format_for(None, args.format or "jsonl"))
    fmt = format_for(args.input, args.format)
    if not args.follow and not os.path.exists(args.input):
        raise FileNotFoundError(args.input)
    probe = FileSource(args.input, fmt, follow=args.follow)
    saved = None if args.from_start else spool.position(probe.key)
    if saved is None:
        return probe
    log.info("resuming %s at line %d", args.input, saved.line)
    return FileSource(args.input, fmt, follow=args.follow, offset=saved.offset, inode=saved.inode,
                      line=saved.line)


def _loop(args, rig: Rig, options: RecordOptions, stop: _Stop) -> int:
    try:
        source = _open_source(args, rig.spool)
    except FileNotFoundError:
        print(f"teachd rig: no input file {args.input!r} (with --follow it may appear later)",
              file=sys.stderr)
        return 2
    finished_at, down = None, False
    for subject in args.subject:
        down = _report(rig.deliver([subject], register=True, force=True), down)
    while not stop.requested:
        items = source.poll()
        if items:
            _record(rig, source, items, options)
        pending = bool(rig.spool.subjects_pending())
        if pending:
            down = _report(rig.deliver(), down)  # the rig backs off by itself while the daemon is down
            pending = bool(rig.spool.subjects_pending())
        if source.done:
            if not pending:
                return 0
            finished_at = finished_at or time.monotonic()
            if time.monotonic() - finished_at > args.deliver_timeout:
                n = rig.spool.counts()["pending"]
                print(f"teachd rig: the daemon at {args.url} did not take {n} trials within "
                      f"{args.deliver_timeout:g} s; they stay spooled in {rig.spool.path}: run again to "
                      "deliver them", file=sys.stderr)
                return 1
        if not items:
            time.sleep(args.poll)
    return 0


def _report(result, down: bool) -> bool:
    """Log the daemon going away and coming back (once each, not every try); whether it is down now."""
    if result.ok:
        if down:
            log.info("the daemon answers again: delivered %d spooled trials", result.sent)
        return False
    if not result.backing_off:
        say = log.debug if down else log.warning
        say("daemon unreachable (%s): trials stay spooled; next try in %.1f s",
            result.unavailable, result.retry_in_s or 0.0)
    return True


def _record(rig: Rig, source, items: list[Item], options: RecordOptions) -> None:
    trials, refused = [], []
    for item in items:
        error = item.error
        if error is None:
            try:
                trial = parse_record(item.record, options)
            except RecordError as exc:
                error = exc
            else:
                trials.append(trial)
                for w in trial.warnings:
                    log.warning("line %d (%s): %s", item.number, trial.trial_id, w)
                continue
        log.error("line %d refused: %s", item.number, error)
        refused.append(Refusal(text=item.text[:10_000], error=str(error), line=item.number))
    position = Position(getattr(source, "inode", None), source.offset, source.line) \
        if getattr(source, "offset", None) is not None else None
    recorded = rig.spool.record(trials, refused, source=source.key, position=position)
    for c in recorded.conflicts:
        log.error("%s", c.error)


def _status(spool: Spool) -> int:
    counts = spool.counts()
    print(f"spool {spool.path}: {counts['pending']} to send, {counts['delivered']} delivered, "
          f"{counts['rejected']} refused")
    for r in spool.rejected(20):
        where = f"line {r['line']}" if r["line"] else r["trial_id"] or ""
        print(f"  [{r['stage']}] {where}: {r['error']}")
    spool.close()
    return 0

