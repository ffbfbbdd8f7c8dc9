"""``teachd bench tracking``: thesis Figures 4.2 / 4.4, a PPO tracker taught through teachd (spec 5, 6).

One run: a fresh PPO student (``sim.tracking.ppo``) on ``n_envs`` training
envs of one world, taught by one daemon teacher (``--url``) or by the engine
in-process (no ``--url``). Every ``checkpoint_every`` env transitions (24,576 =
3 x 1024 vector steps x 8 envs: one teacher step of the reference, spec 5.1) the
run is checkpointed (PPO weights, the teacher's trajectory, the in-process
teacher state) and the student is evaluated on 20 deterministic episodes at its
current level, as the reference's ``_test_student``. The run *succeeds* at the
first checkpoint where the student is on the final level and the evaluation
reaches the curriculum's ``tau`` (0.95 trail, 0.9 plume; the reference's stop
rule), and "steps to success" is that checkpoint's number, in the reference's
teacher-step units. The daemon's own graduation (on training episodes) is
recorded beside it.

Resumable: rerun the same command with ``--resume`` and it continues from the
last checkpoint (the daemon keeps the teacher's state; the in-process state is
in the output folder). Writes ``run.json`` (config, checkpoints, every
assignment), ``trajectory.png`` (level and evaluation per checkpoint) and
``paths.png`` (the agent on four worlds of its highest level, like Figures
4.3 / 4.5). Meant for a GPU or a long CPU run; not part of ``make test``.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sim.tracking.curricula import make_curriculum
from sim.tracking.ppo import N_ENVS, N_STEPS, world_env_class

from .links import HttpLink, InProcessLink, new_run_id
from .presets import DECIDE_EVERY, student_spec

log = logging.getLogger(__name__)

TIMESTEPS = {"trail": 2_000_000, "plume": 3_000_000}  # the reference's budgets (spec 5.4)


@dataclass
class ExperimentConfig:
    world: str = "trail"
    teacher: str = "adaptive"
    schedule: str = "thesis"
    out: str = "results/tracking"
    url: str | None = None
    key: str | None = None
    student_id: str | None = None
    n_envs: int = N_ENVS
    decide_every: int = DECIDE_EVERY
    block_end_rollouts: int = 0  # >0: also decide every that many PPO rollouts (the reference's timing)
    timesteps: int | None = None
    checkpoint_every: int = 3 * N_STEPS * N_ENVS
    eval_episodes: int = 20
    seed: int = 0
    vec: str = "subproc"
    obs_size: int = 160
    device: str = "auto"
    n_steps: int = N_STEPS
    max_wall_s: float | None = None
    teacher_params: dict = field(default_factory=dict)
    torch_threads: int | None = None  # None: torch's default (all cores); 1 suits a shared small machine

    def run_dir(self) -> Path:
        return Path(self.out) / f"{self.world}-{self.teacher}-s{self.seed}"


def evaluate(model, world: str, params, episodes: int, seed: int, obs_size: int) -> float:
    """Success rate of the deterministic policy on ``episodes`` fresh worlds of ``params``."""
    env = world_env_class(world)(params=params, obs_size=obs_size)
    wins = 0
    for i in range(episodes):
        obs, _ = env.reset(seed=seed + i)
        while True:
            action, _ = model.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = env.step(int(action))
            if terminated or truncated:
                wins += bool(info["is_success"])
                break
    return wins / episodes


def run(cfg: ExperimentConfig, resume: bool = False) -> dict:
    from .tracker import Tracker

    if cfg.torch_threads:
        import torch

        torch.set_num_threads(cfg.torch_threads)
    cur = make_curriculum(cfg.world, cfg.schedule)
    timesteps = cfg.timesteps or TIMESTEPS[cfg.world]
    out = cfg.run_dir()
    out.mkdir(parents=True, exist_ok=True)
    doc_path, model_path, engine_path = out / "run.json", out / "model.zip", out / "engine.json"
    doc = {"config": dataclasses.asdict(cfg), "curriculum": cur.name, "levels": cur.n_levels, "tau": cur.tau,
           "checkpoints": [], "assignments": [], "segments": 0, "timesteps_done": 0, "success": False,
           "steps_to_success": None, "timesteps_to_success": None, "wall_s": 0.0}
    if resume and doc_path.exists():
        doc = json.loads(doc_path.read_text())
        log.info("resuming %s at %d timesteps", out, doc["timesteps_done"])
    elif doc_path.exists() and not resume:
        raise SystemExit(f"{doc_path} exists: pass --resume to continue it, or choose another --out")
    segment = doc["segments"]
    doc["segments"] += 1
    # Trial ids are {run}.{segment}.{env}.{episode}: a run id of its own (kept on resume) keeps a second run
    # under the same student id from posting into this one's transcript.
    run_id = doc.setdefault("run_id", new_run_id())

    spec = student_spec(cfg.teacher, cur, n_envs=cfg.n_envs, decide_every=cfg.decide_every, seed=cfg.seed,
                        params=cfg.teacher_params or None)
    student_id = cfg.student_id or f"tracker-{cfg.world}-{cfg.teacher}-s{cfg.seed}"
    if cfg.url:
        # A student that holds trials is refused unless this run resumes (an old run's student is not a new
        # run's: its level, graduated maybe, would be taken for this one's).
        link = HttpLink(cfg.url, cfg.key, student_id, spec, resume=resume)
    else:
        link = InProcessLink(spec)
        if resume and engine_path.exists():
            link.restore(json.loads(engine_path.read_text()))
    tracker = Tracker(cfg.world, cur, link, n_envs=cfg.n_envs, seed=cfg.seed + 1000 * segment, vec=cfg.vec,
                      env_kwargs={"obs_size": cfg.obs_size}, ppo_overrides={"n_steps": cfg.n_steps},
                      run_id=run_id, segment=segment, device=cfg.device,
                      model_path=str(model_path) if resume and model_path.exists() else None,
                      block_end_rollouts=cfg.block_end_rollouts)
    t_start = time.perf_counter()
    wall0 = doc["wall_s"]
    seen = 0  # entries of the callback's trajectory already in doc["assignments"]
    try:
        while doc["timesteps_done"] < timesteps and not doc["success"]:
            tracker.learn(cfg.checkpoint_every)
            tracker.poster.flush()
            a = tracker.assignment
            done = int(tracker.model.num_timesteps)
            ev = evaluate(tracker.model, cfg.world, cur.params(a.level), cfg.eval_episodes,
                          seed=10_000 * (len(doc["checkpoints"]) + 1), obs_size=cfg.obs_size)
            wall = wall0 + time.perf_counter() - t_start
            ck = {"checkpoint": len(doc["checkpoints"]) + 1, "timesteps": done, "level": a.level,
                  "eval_success": ev, "seq": a.seq, "decision": a.decision, "graduated": a.graduated,
                  "episodes_posted": tracker.poster.stats["posted"], "wall_s": round(wall, 1),
                  "load_avg": round(os.getloadavg()[0], 2)}
            doc["checkpoints"].append(ck)
            doc["timesteps_done"], doc["wall_s"] = done, wall
            for t, lv, s, d in tracker.callback.trajectory[seen:]:
                last = doc["assignments"][-1] if doc["assignments"] else None
                if last is None or (s, lv) != (last["seq"], last["level"]):  # a resumed run re-applies the last
                    doc["assignments"].append({"timesteps": t, "level": lv, "seq": s, "decision": d})
            seen = len(tracker.callback.trajectory)
            if a.level == cur.n_levels and ev >= cur.tau:
                doc["success"] = True
                doc["steps_to_success"], doc["timesteps_to_success"] = ck["checkpoint"], done
            log.info("checkpoint %d: %d steps, level %d, eval %.2f, %.0f s",
                     ck["checkpoint"], done, a.level, ev, wall)
            tracker.save(str(model_path))
            if isinstance(link, InProcessLink):
                engine_path.write_text(json.dumps(link.snapshot()))
            doc_path.write_text(json.dumps(doc, indent=1))
            if cfg.max_wall_s and time.perf_counter() - t_start > cfg.max_wall_s:
                log.info("wall-time budget reached; resume with --resume")
                break
        plot_trajectory(doc, out / "trajectory.png")
        plot_paths(tracker.model, cfg, cur, max((c["level"] for c in doc["checkpoints"]), default=1),
                   out / "paths.png")
    finally:
        tracker.close()
    return doc


def plot_trajectory(doc: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cks = doc["checkpoints"]
    fig, ax = plt.subplots(1, 2, figsize=(11, 3.8))
    if cks:
        x = [c["checkpoint"] for c in cks]
        ax[0].step(x, [c["level"] for c in cks], where="post", color="C3")
        ax[1].plot(x, [c["eval_success"] for c in cks], "o-", ms=3)
    ax[0].set(xlabel="teacher step (24,576 env transitions)", ylabel="level", ylim=(0.5, doc["levels"] + 0.5),
              title=f"{doc['config']['teacher']} on {doc['curriculum']}")
    ax[1].axhline(doc["tau"], color="k", lw=0.8, ls="--")
    ax[1].set(xlabel="teacher step", ylabel="deterministic eval success", ylim=(-0.05, 1.05))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_paths(model, cfg: ExperimentConfig, cur, level: int, path: Path, n: int = 4) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    env = world_env_class(cfg.world)(params=cur.params(level), obs_size=cfg.obs_size, render_mode="rgb_array")
    fig, axs = plt.subplots(1, n, figsize=(3.2 * n, 3.8))
    for i, ax in enumerate(np.atleast_1d(axs)):
        obs, _ = env.reset(seed=777 + i)
        while True:
            action, _ = model.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = env.step(int(action))
            if terminated or truncated:
                break
        ax.imshow(env.render())
        ax.set_title(f"{cur.describe(level)}\n{'found' if info['is_success'] else 'not found'} "
                     f"in {info['steps']} steps", fontsize=8)
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
