"""``teachd bench envs`` and ``teachd bench tracking`` (issue 7; thesis chapter 4).

* ``envs``: steps per second of both tracking worlds, incremental renderer
  beside the redraw baseline (``sim.tracking.speed``), as a table and JSON
  ``{"trail": {"steps_per_s", "baseline_steps_per_s", ...}, "plume": {...}}``.
* ``tracking``: the Figure 4.2 / 4.4 experiment, one PPO tracker taught by a
  daemon teacher (``clients.ppo_tracker.experiment``; it drives the tracker
  client, so it lives there, and is imported only when this command runs).

Both need the ``rl`` extra; nothing heavy is imported until a command runs, so
the other bench commands work without it.
"""

from __future__ import annotations

import json
import logging
import sys
from pathlib import Path


def _envs(args) -> int:
    from sim.tracking.speed import measure

    doc = measure(steps=args.steps, baseline_steps=args.baseline_steps, episode_steps=args.episode_steps,
                  obs_size=args.size, repeats=args.repeats, reference_steps=args.reference_steps)
    ref = args.reference_steps > 0
    print(f"{'world':8} {'incremental steps/s':>20} {'redraw steps/s':>16} {'speedup':>8}"
          + (f" {'reference-style steps/s':>24} {'speedup':>8}" if ref else ""))
    for w in ("trail", "plume"):
        r = doc[w]
        line = f"{w:8} {r['steps_per_s']:20.0f} {r['baseline_steps_per_s']:16.0f} {r['speedup']:7.1f}x"
        if ref:
            line += f" {r['reference_style_steps_per_s']:24.0f} {r['speedup_vs_reference_style']:7.0f}x"
        print(line)
    m = doc["machine"]
    print(f"obs {args.size}x{args.size}x3, episodes <= {args.episode_steps} steps, one thread, process CPU "
          f"time, best of {args.repeats}; {m['cpus']} CPUs, load average {m['load_avg']}")
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(doc, indent=1))
    return 0


def _tracking(args) -> int:
    from clients.ppo_tracker.experiment import ExperimentConfig, run

    logging.getLogger("httpx").setLevel(logging.WARNING)  # one line per POST would drown the checkpoints
    cfg = ExperimentConfig(world=args.world, teacher=args.teacher, schedule=args.schedule, out=args.out,
                           url=args.url, key=args.key, student_id=args.student_id, n_envs=args.n_envs,
                           decide_every=args.decide_every, block_end_rollouts=args.block_end_rollouts,
                           timesteps=args.timesteps,
                           checkpoint_every=args.checkpoint_every, eval_episodes=args.eval_episodes, seed=args.seed,
                           vec=args.vec, obs_size=args.size, device=args.device, n_steps=args.n_steps,
                           max_wall_s=args.max_wall_s, torch_threads=args.torch_threads,
                           teacher_params=json.loads(args.teacher_params) if args.teacher_params else {})
    doc = run(cfg, resume=args.resume)
    cks = doc["checkpoints"]
    print(f"{len(cks)} checkpoints, {doc['timesteps_done']} env steps, {doc['wall_s']:.0f} s; "
          f"levels {[c['level'] for c in cks]}", file=sys.stderr)
    print(json.dumps({k: doc[k] for k in ("success", "steps_to_success", "timesteps_to_success",
                                          "timesteps_done", "wall_s")}))
    return 0


def register(sub) -> None:
    p = sub.add_parser("envs", help="tracking worlds: env steps/s, incremental renderer vs redraw baseline")
    p.add_argument("--out", help="write the JSON here")
    p.add_argument("--steps", type=int, default=20_000, help="steps timed with the incremental renderer")
    p.add_argument("--baseline-steps", type=int, default=2_000, help="steps timed with the redraw baseline")
    p.add_argument("--episode-steps", type=int, default=200, help="episode length limit")
    p.add_argument("--size", type=int, default=160, help="observation side in pixels")
    p.add_argument("--repeats", type=int, default=5, help="best of this many interleaved timings")
    p.add_argument("--reference-steps", type=int, default=400,
                   help="steps timed with the reference's algorithm, for context (0: skip)")
    p.set_defaults(func=_envs)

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
                   help="also decide every N PPO rollouts, on the episodes pending (the reference decides every 3 "
                   "rollouts of 1024 steps: --block-end-rollouts 3 with a large --decide-every); 0: off")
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
