"""The ``teachd bench`` commands that drive a daemon through ``clients``.

They register into ``teachd bench`` through the ``teachd.bench`` entry points
(pyproject.toml), which ``sim.bench.cli`` loads after its own benchmarks: sim
never imports clients, the arrows point one way. Each registrar is
``register(bench_subparsers)``. Nothing heavy is imported until a command runs.

* ``teachd bench sequence --via-http URL``: the Figure 3.7 grid with every run
  a student of the daemon at URL (``clients.sequence_student``; the same seeds
  and decisions as in-process).
* ``teachd bench cohort --daemon [URL]``: a cohort taught one after another
  through the daemon, its prior refit by the daemon, cross-checked with the
  in-process run (``clients.cohort_bench``).
* ``teachd bench tracking``: the Figure 4.2 / 4.4 experiment, one PPO tracker
  taught by a daemon teacher (``clients.ppo_tracker.experiment``; the ``rl``
  extra).
"""

from __future__ import annotations

import json
import logging
import os
import sys


def register_sequence_via_http(sub) -> None:
    """``--via-http``, ``--key`` and ``--concurrency`` on ``teachd bench sequence``."""
    p = sub.choices["sequence"]
    p.add_argument("--via-http", metavar="URL", default=None,
                   help="run every student through the daemon at URL (same seeds, same decisions)")
    p.add_argument("--key", default=None, help="API key for --via-http (default $TEACHD_KEY)")
    p.add_argument("--concurrency", type=int, default=8, help="--via-http: students in flight at once")
    p.add_argument("--lag-blocks", type=int, default=0,
                   help="--via-http: each student trains at the assignment answered this many posts earlier (a "
                   "rig or env that switches late)")
    p.add_argument("--count-late", action="store_true",
                   help="--via-http: create the students with count_late (late outcomes kept as evidence)")
    in_process = p.get_default("func")
    p.set_defaults(func=lambda a: _sequence(a, in_process))


def _sequence(args, in_process) -> int:
    if args.via_http is None:
        return in_process(args)
    from sim.bench.figures import FIG_3_7_TEACHERS, FIG_3_7_TITLE, run_figure

    return run_figure(args, FIG_3_7_TEACHERS, FIG_3_7_TITLE, grid=_grid_via_http)


def _grid_via_http(args, teachers) -> dict | None:
    """The grid, each run a student of the daemon at ``--via-http``; None (exit 2) when it cannot be."""
    if args.base_seed != [0]:
        print("teachd bench sequence --via-http: runs the bench's usual seeds (--base-seed 0) only",
              file=sys.stderr)
        return None
    if args.sigma is not None or "oracle" in teachers:
        print("teachd bench sequence --via-http: the daemon teaches from transcripts alone; drop --sigma and "
              "the oracle teacher", file=sys.stderr)
        return None
    from clients.sequence_student.driver import run_grid_via_http

    doc = run_grid_via_http(args.via_http, args.key or os.environ.get("TEACHD_KEY"), teachers, args.levels,
                            args.eps, args.repeats, cap_factor=args.cap_factor, cap=args.cap,
                            concurrency=args.concurrency, progress=not args.quiet,
                            lag_blocks=args.lag_blocks, count_late=args.count_late)
    h = doc["http"]
    print(f"via {args.via_http}: {h['interactions']:.0f} interactions ({h['trials_per_s']:.0f} trials/s), "
          f"{h['interactions_per_s']:.0f} interactions/s at concurrency {args.concurrency}", file=sys.stderr)
    return doc


#: ``teachd bench cohort --daemon`` without a URL: a daemon of its own (``clients.testing.local_server``).
LOCAL_DAEMON = "local"


def register_cohort_via_daemon(sub) -> None:
    """``--daemon [URL]`` and its options on ``teachd bench cohort``."""
    p = sub.choices["cohort"]
    p.add_argument("--daemon", metavar="URL", nargs="?", const=LOCAL_DAEMON, default=None,
                   help="teach the cohort through the daemon at URL (without URL: a daemon of its own on a temporary "
                   "SQLite file), its prior refit by the daemon; cross-checked with the in-process run")
    p.add_argument("--key", default=None, help="--daemon URL: API key (default $TEACHD_KEY)")
    p.add_argument("--db", default=None, help="--daemon URL: its database, for the replay check (teachd replay)")
    p.add_argument("--tenant", default=None, help="--daemon URL: the key's tenant, for teachd replay")
    p.add_argument("--refit", choices=["auto", "driver"], default="auto",
                   help="--daemon: the daemon refits after every --refit-every finished students (auto), or the "
                   "driver asks for each fit once a group is archived (driver)")
    p.add_argument("--concurrency", type=int, default=None,
                   help="--daemon: students taught at once (default --refit-every)")
    p.add_argument("--flat-via-daemon", action="store_true",
                   help="--daemon: teach the flat arm through the daemon too (default: the in-process run's)")
    p.add_argument("--compare", metavar="F.json", default=None,
                   help="--daemon: the in-process run to compare with (an earlier --out of the same options); "
                   "without it the in-process run is made first")
    in_process = p.get_default("func")
    p.set_defaults(func=lambda a: _cohort(a, in_process))


def _cohort(args, in_process) -> int:
    from clients.cohort_bench import command

    return command(args, in_process)


def register_tracking(sub) -> None:
    """``teachd bench tracking``."""
    p = sub.add_parser("tracking", help="Figures 4.2/4.4: a PPO tracker taught by a teachd teacher (hours)")
    p.add_argument("--world", choices=["trail", "plume"], default="trail")
    p.add_argument("--teacher", default="adaptive", help="any daemon teacher name (see GET /v1/teachers)")
    p.add_argument("--teacher-params", help="JSON object of teacher parameters over the tracking preset")
    p.add_argument("--schedule", choices=["thesis", "reference", "continuous"], default="thesis",
                   help="continuous: difficulty on the daemon's continuous grid, for the *-cont teachers")
    p.add_argument("--url", help="teachd URL; without it the teacher runs in this process")
    p.add_argument("--key", help="API key for --url")
    p.add_argument("--student-id", help="student id at the daemon (default: tracker-WORLD-TEACHER-sSEED)")
    p.add_argument("--out", default="results/tracking", help="folder for the run's files")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its last checkpoint")
    p.add_argument("--n-envs", type=int, default=8)
    p.add_argument("--decide-every", type=int, default=64, help="episodes per teacher decision")
    p.add_argument("--block-end-rollouts", type=int, default=0,
                   help="also decide every N PPO rollouts, on the episodes pending (the reference decides "
                   "every 3 rollouts of 1024 steps: --block-end-rollouts 3 with a large --decide-every); "
                   "0: off")
    p.add_argument("--timesteps", type=int, default=None, help="budget (default 2M trail, 3M plume)")
    p.add_argument("--checkpoint-every", type=int, default=24_576, help="env transitions per checkpoint")
    p.add_argument("--eval-episodes", type=int, default=20)
    p.add_argument("--n-steps", type=int, default=1024, help="PPO rollout steps per env")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--vec", choices=["subproc", "dummy"], default="subproc")
    p.add_argument("--size", type=int, default=160, help="observation side in pixels")
    p.add_argument("--device", default="auto")
    p.add_argument("--max-wall-s", type=float, default=None, help="stop (resumably) after this long")
    p.add_argument("--torch-threads", type=int, default=None,
                   help="torch CPU threads (default: all; 1 is faster on a loaded 2-core machine)")
    p.set_defaults(func=_tracking)


def _tracking(args) -> int:
    from clients.ppo_tracker.experiment import ExperimentConfig, run

    logging.getLogger("httpx").setLevel(logging.WARNING)  # one line per POST would drown the checkpoints
    cfg = ExperimentConfig(world=args.world, teacher=args.teacher, schedule=args.schedule, out=args.out,
                           url=args.url, key=args.key, student_id=args.student_id, n_envs=args.n_envs,
                           decide_every=args.decide_every, block_end_rollouts=args.block_end_rollouts,
                           timesteps=args.timesteps, checkpoint_every=args.checkpoint_every,
                           eval_episodes=args.eval_episodes, seed=args.seed, vec=args.vec, obs_size=args.size,
                           device=args.device, n_steps=args.n_steps, max_wall_s=args.max_wall_s,
                           torch_threads=args.torch_threads,
                           teacher_params=json.loads(args.teacher_params) if args.teacher_params else {})
    doc = run(cfg, resume=args.resume)
    cks = doc["checkpoints"]
    print(f"{len(cks)} checkpoints, {doc['timesteps_done']} env steps, {doc['wall_s']:.0f} s; "
          f"levels {[c['level'] for c in cks]}", file=sys.stderr)
    print(json.dumps({k: doc[k] for k in ("success", "steps_to_success", "timesteps_to_success",
                                          "timesteps_done", "wall_s")}))
    return 0
