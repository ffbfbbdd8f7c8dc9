"""The SB3 quickstart's setup on a fast env, against a real daemon: what reaches the teacher, and what is logged.

The setup of docs/quickstart/sb3.md (``student_spec``, ``HttpLink``,
``OutcomePoster``, ``CurriculumWrapper``, ``TeacherCallback``) with PPO on
``clients.ppo_tracker.reach.ReachEnv`` (episodes of two to eleven steps: a
thousand episodes a second or more), a ``local_server()`` daemon on loopback.
Per run it prints the episodes the trainer finished, those stored (counted by
trial id from ``GET /v1/students/{id}/trials``: lost = finished - stored),
the teacher's verdicts, whether training stopped by itself, and the log lines
of level WARNING and above (those about the outage apart).

    # the daemon SIGKILLed once 1000 episodes are stored, down 90 s, started again on the same database;
    # training goes on until the backlog is posted
    .venv/bin/python -m benchmarks.ppo_outage --outage-s 90
    # the first level changes of 8 runs of 4 DummyVecEnvs (no outage)
    .venv/bin/python -m benchmarks.ppo_outage --n-envs 4 --runs 8 --timesteps 20000
    # decisions far slower than the daemon's wait budget (POMCP, 200,000 simulations)
    .venv/bin/python -m benchmarks.ppo_outage --teacher pomcp --simulations 200000 --timesteps 40000
"""

from __future__ import annotations

import argparse
import collections
import json
import logging
import threading
import time

import httpx


class _Lines(logging.Handler):
    """Counts the log records of WARNING and above, the outage's apart."""

    def __init__(self):
        super().__init__(logging.WARNING)
        self.outage: list[str] = []
        self.other: collections.Counter[str] = collections.Counter()
        self.first_other: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        text = record.getMessage()
        if text.startswith("teacher unreachable"):
            self.outage.append(f"{record.created:.0f} {text[:160]}")
        else:
            self.other[record.name] += 1
            if len(self.first_other) < 3:
                self.first_other.append(text[:200])


def _stored(url: str, key: str, student_id: str) -> list[dict]:
    rows, after = [], 0
    with httpx.Client(base_url=url, headers={"Authorization": f"Bearer {key}"}, timeout=60) as http:
        while True:
            doc = http.get(f"/v1/students/{student_id}/trials", params={"after": after, "limit": 1000}).json()
            rows += doc["items"]
            if doc.get("next_after") is None:
                return rows
            after = doc["next_after"]


def run(*, vec: str = "dummy", n_envs: int = 8, seed: int = 1, timesteps: int = 40_000, outage_s: float = 0.0,
        teacher: str = "adaptive", simulations: int | None = None, wait_budget_s: float | None = None) -> dict:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    from clients.ppo_tracker import CurriculumWrapper, HttpLink, OutcomePoster, TeacherCallback, student_spec
    from clients.ppo_tracker.reach import ReachEnv, reach_curriculum
    from clients.testing import local_server

    torch.set_num_threads(1)
    cur = reach_curriculum()
    params = {"simulations": simulations} if simulations else None
    env_vars = {"TEACHD_DECISION_WAIT_S": str(wait_budget_s)} if wait_budget_s is not None else None
    lines = _Lines()
    logging.getLogger("clients").addHandler(lines)
    done, seen = threading.Event(), {}

    class Until(BaseCallback):
        def _on_step(self) -> bool:
            return not done.is_set()

    try:
        with local_server(env=env_vars) as server:
            spec = student_spec(teacher, cur, n_envs=n_envs, decide_every=4, seed=seed, params=params)
            poster = OutcomePoster(HttpLink(server.url, server.key, "bench", spec))
            first = poster.start()
            fns = [lambda: CurriculumWrapper(ReachEnv(), cur, first.level, first.seq)] * n_envs
            env = SubprocVecEnv(fns) if vec == "subproc" else DummyVecEnv(fns)
            model = PPO("MlpPolicy", env, n_steps=64, batch_size=128, n_epochs=2, seed=seed, device="cpu")
            callback = TeacherCallback(poster)
            callbacks = callback
            if outage_s:
                def controller():
                    try:
                        while poster.stats["stored"] < 1000:
                            time.sleep(0.05)
                        server.kill()
                        seen["killed_at_stored"] = poster.stats["stored"]
                        time.sleep(outage_s)
                        seen["queued_at_restart"] = poster.queued
                        t0 = time.monotonic()
                        server.start()
                        seen["restart_s"] = round(time.monotonic() - t0, 1)
                        while poster.stats["stored"] < seen["killed_at_stored"] + seen["queued_at_restart"]:
                            time.sleep(0.05)
                    finally:
                        done.set()
                threading.Thread(target=controller, daemon=True).start()
                callbacks = CallbackList([callback, Until()])
                timesteps = 10**9
            t0 = time.monotonic()
            stopped = None
            try:
                model.learn(total_timesteps=timesteps, callback=callbacks)
            except Exception as exc:  # noqa: BLE001 (what stopped training is the result)
                stopped = f"{type(exc).__name__}: {str(exc)[:300]}"
            train_s = time.monotonic() - t0
            poster.close()
            env.close()
            if teacher == "pomcp":  # let the daemon finish judging what it holds
                with httpx.Client(base_url=server.url, headers={"Authorization": f"Bearer {server.key}"}) as http:
                    http.get("/v1/students/bench/assignment", params={"wait": 60}, timeout=90)
            rows = _stored(server.url, server.key, "bench")
    finally:
        logging.getLogger("clients").removeHandler(lines)
    ids = [r["trial_id"] for r in rows]
    verdicts = collections.Counter(r["verdict"] for r in rows)
    return {"vec": vec, "n_envs": n_envs, "seed": seed, "teacher": teacher, "outage_s": outage_s, **seen,
            "train_s": round(train_s, 1), "timesteps": int(model.num_timesteps), "stopped": stopped,
            "episodes": callback.outcomes_submitted, "stored": len(ids), "unique_ids": len(set(ids)),
            "lost": callback.outcomes_submitted - len(set(ids)), "unposted": poster.stats["unposted"],
            "counted_or_late": round((verdicts["counted"] + verdicts["late"]) / max(1, len(rows)), 4),
            "verdicts": dict(verdicts), "levels": sorted({r["level"] for r in rows if r["verdict"] == "counted"}),
            "assignments_applied": [(seq, level) for _, level, seq, _ in callback.trajectory],
            "outage_warnings": len(lines.outage), "outage_lines": lines.outage,
            "other_warnings": dict(lines.other), "first_other_warnings": lines.first_other,
            "poster": {k: round(v, 2) if isinstance(v, float) else v for k, v in poster.stats.items()}}


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--vec", choices=("dummy", "subproc"), default="dummy")
    p.add_argument("--n-envs", type=int, default=8)
    p.add_argument("--runs", type=int, default=1, help="runs, seeds --seed, --seed + 1, ...")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--timesteps", type=int, default=40_000, help="without --outage-s")
    p.add_argument("--outage-s", type=float, default=0.0, help="kill the daemon this long, mid-training")
    p.add_argument("--teacher", default="adaptive")
    p.add_argument("--simulations", type=int, default=None, help="POMCP's simulations per decision")
    p.add_argument("--wait-budget-s", type=float, default=None, help="the daemon's TEACHD_DECISION_WAIT_S")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    results = [run(vec=args.vec, n_envs=args.n_envs, seed=args.seed + i, timesteps=args.timesteps,
                   outage_s=args.outage_s, teacher=args.teacher, simulations=args.simulations,
                   wait_budget_s=args.wait_budget_s) for i in range(args.runs)]
    for r in results:
        print(json.dumps(r))
    print(json.dumps({"runs": len(results), "stopped": sum(r["stopped"] is not None for r in results),
                      "lost": sum(r["lost"] for r in results),
                      "min_counted_or_late": min(r["counted_or_late"] for r in results),
                      "outage_warnings": [r["outage_warnings"] for r in results],
                      "other_warnings": sum(sum(r["other_warnings"].values()) for r in results)}))


if __name__ == "__main__":
    main()
