"""How many of a PPO tracker's episode outcomes the teacher throws away, with and without ``count_late``.

A vectorised trainer's n envs each have an episode under way when the teacher
moves; those end on the level it left, and more begin there until the trainer
holds the new assignment. Without ``count_late`` every such outcome is
``off_level`` (recorded, never used); with it (the engine's rule 5) an outcome
on the level assigned one decision earlier is ``late``: evidence about that
level. This runs the PPO tracker on the trail world against a real daemon on
loopback, both ways with the same seed, and prints the verdicts' shares. The
curriculum is of short trails (lengths 2, 4, 8, 16, 32; episodes of at most
40 steps) so that, within minutes of training, the student succeeds on some
levels and fails on others and the teacher moves it as it would over hours on
the thesis's curriculum: the plumbing of a vectorised trainer, not its
learning, is what this measures.

    .venv/bin/python -m benchmarks.stale_outcomes --n-envs 8 --timesteps 40000
"""

from __future__ import annotations

import argparse
import collections
import logging
import time

SHORT_TRAILS = (2, 4, 8, 16, 32)


def run(n_envs: int, timesteps: int, decide_every: int, teacher: str, count_late: bool, seed: int,
        teacher_defaults: bool = False) -> dict:
    import torch

    from clients.http import TeachdClient
    from clients.ppo_tracker import HttpLink, Tracker, student_spec
    from clients.testing import local_server
    from sim.tracking import TrailParams
    from sim.tracking.curricula import Curriculum

    torch.set_num_threads(1)
    base = TrailParams(max_steps=40)
    curriculum = Curriculum("trail-short", "trail", tuple(base.with_(length=float(n)) for n in SHORT_TRAILS),
                            lambda x: base.with_(length=2.0 + 30.0 * x), tau=0.9)
    spec = student_spec(teacher, curriculum, n_envs=n_envs, decide_every=decide_every, seed=seed,
                        count_late=count_late)
    if teacher_defaults:  # the daemon's defaults (Adaptive: the thesis's tree on an EMA of discount 0.8)
        spec = {**spec, "teacher": {"name": teacher, "params": {}}, "estimator": None}
    with local_server() as (url, key):
        link = HttpLink(url, key, "stale", spec, max_refusals=None)  # measure the off_level, do not stop on them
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
            trials = list(client.iter_trials("stale"))
            decisions = list(client.iter_decisions("stale"))
    verdicts = collections.Counter(t.verdict for t in trials)
    total = sum(verdicts.values())
    return {"count_late": count_late, "episodes": total, "decisions": len(decisions) - 1, "wall_s": wall,
            **{v: verdicts.get(v, 0) for v in ("counted", "late", "off_level", "not_counted")},
            "one_back": _one_decision_back(trials, decisions),
            "discarded": verdicts.get("off_level", 0) / total if total else 0.0}


def _one_decision_back(trials, decisions) -> int:
    """off_level trials that ran at the level the decision in force had just left (the ones rule 5 may keep,
    up to decide_every per decision); the rest ran two or more decisions back."""
    moves = sorted(decisions, key=lambda d: d.seq)
    n, i = 0, 0
    for trial in trials:  # in transcript order; a decision made after k trials applies from trial k + 1
        while i + 1 < len(moves) and moves[i + 1].trial_count < trial.seq:
            i += 1
        d = moves[i]
        moved = d.action in ("increment", "decrement")
        if trial.verdict == "off_level" and moved and trial.level == d.previous_level:
            n += 1
    return n


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--n-envs", type=int, default=8)
    p.add_argument("--timesteps", type=int, default=40_000)
    p.add_argument("--decide-every", type=int, nargs="+", default=[16, 64])
    p.add_argument("--teacher", default="adaptive")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--teacher-defaults", action="store_true",
                   help="the teacher's daemon defaults instead of the tracking preset (clients.ppo_tracker.presets): "
                   "for Adaptive, the thesis's tree on a short EMA, which moves the student far more often")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    logging.getLogger("httpx").setLevel(logging.WARNING)
    logging.getLogger("clients.http").setLevel(logging.ERROR)  # one warning per off_level trial otherwise
    print(f"PPO tracker, trail world (trails of {SHORT_TRAILS}, 40-step episodes), {args.n_envs} envs, "
          f"{args.timesteps} env steps, teacher {args.teacher}"
          f"{' (daemon defaults)' if args.teacher_defaults else ' (tracking preset)'}, seed {args.seed}")
    print("| decide_every | count_late | episodes | decisions | counted | late | off_level (discarded) "
          "| of which one decision back |")
    print("|---:|:---|---:|---:|---:|---:|---:|---:|")
    for every in args.decide_every:
        for late in (False, True):
            r = run(args.n_envs, args.timesteps, every, args.teacher, late, args.seed, args.teacher_defaults)
            print(f"| {every} | {'on' if late else 'off'} | {r['episodes']} | {r['decisions']} | {r['counted']} | "
                  f"{r['late']} | {r['off_level']} ({100 * r['discarded']:.1f}%) | {r['one_back']} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
