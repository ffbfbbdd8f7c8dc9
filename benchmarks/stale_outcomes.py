"""How many of a PPO tracker's episode outcomes the teacher throws away, with and without ``count_late``.

A vectorised trainer's n envs each have an episode under way when the teacher
moves; those end on the level it left, and more begin there until the trainer
holds the new assignment. Without ``count_late`` every such outcome is
``off_level`` (recorded, never used); with it (the engine's rule 5) an outcome
on the level assigned one decision earlier is ``late``: evidence about that
level. This runs the PPO tracker on the trail world (short episodes, as the
smoke tests do: the plumbing, not the learning, is measured) against a real
daemon on loopback, both ways with the same seed, and prints the verdicts'
shares.

    .venv/bin/python -m benchmarks.stale_outcomes --n-envs 8 --timesteps 40000
"""

from __future__ import annotations

import argparse
import collections
import logging
import time


def run(n_envs: int, timesteps: int, decide_every: int, teacher: str, count_late: bool, seed: int) -> dict:
    import torch

    from clients.http import TeachdClient
    from clients.ppo_tracker import HttpLink, Tracker, student_spec
    from clients.testing import local_server
    from sim.tracking import TrailParams, trail_curriculum

    torch.set_num_threads(1)
    curriculum = trail_curriculum(base=TrailParams(max_steps=40))
    spec = student_spec(teacher, curriculum, n_envs=n_envs, decide_every=decide_every, seed=seed,
                        count_late=count_late)
    with local_server() as (url, key):
        link = HttpLink(url, key, "stale", spec)
        tracker = Tracker("trail", curriculum, link, n_envs=n_envs, vec="dummy", device="cpu", seed=seed,
                          env_kwargs={"obs_size": 64}, ppo_overrides={"n_steps": 128, "batch_size": 64,
                                                                      "n_epochs": 1},
                          run_id=f"stale-{int(time.time())}")
        t0 = time.perf_counter()
        try:
            tracker.learn(timesteps)
            tracker.poster.flush(120)
        finally:
            tracker.close()
        wall = time.perf_counter() - t0
        with TeachdClient(url, key) as client:
            verdicts = collections.Counter(t.verdict for t in client.iter_trials("stale"))
            decisions = sum(1 for _ in client.iter_decisions("stale")) - 1
    total = sum(verdicts.values())
    return {"count_late": count_late, "episodes": total, "decisions": decisions, "wall_s": wall,
            **{v: verdicts.get(v, 0) for v in ("counted", "late", "off_level", "not_counted")},
            "discarded": verdicts.get("off_level", 0) / total if total else 0.0}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--n-envs", type=int, default=8)
    p.add_argument("--timesteps", type=int, default=40_000)
    p.add_argument("--decide-every", type=int, nargs="+", default=[16, 64])
    p.add_argument("--teacher", default="adaptive")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    logging.getLogger("httpx").setLevel(logging.WARNING)
    print(f"PPO tracker, trail world (40-step episodes), {args.n_envs} envs, {args.timesteps} env steps, "
          f"teacher {args.teacher}, seed {args.seed}")
    print("| decide_every | count_late | episodes | decisions | counted | late | off_level (discarded) |")
    print("|---:|:---|---:|---:|---:|---:|---:|")
    for every in args.decide_every:
        for late in (False, True):
            r = run(args.n_envs, args.timesteps, every, args.teacher, late, args.seed)
            print(f"| {every} | {'on' if late else 'off'} | {r['episodes']} | {r['decisions']} | {r['counted']} | "
                  f"{r['late']} | {r['off_level']} ({100 * r['discarded']:.1f}%) |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
