"""Env steps per second, incremental renderer against the redraw baseline (``teachd bench envs``).

Three renderers of the same history: ``incremental`` (ours), ``redraw`` (the
baseline: the same image, redrawn from the whole history every step, in plain
Python) and, for context, ``reference`` (the reference's own algorithm, which
also redraws everything but with numpy calls per pixel; its image differs
slightly, see ``render.ReferenceStyleRenderer``).

One process, one thread: a single core. For each world, the same seeded
random actions drive an env with each renderer, on episodes of at most
``episode_steps`` steps (200: the trail's limit; the plume's "3 x start
distance" is replaced by 200 here so that the two worlds are timed alike).
Resets (sampling a new trail or start) are included in the time, as in
training. The baseline runs fewer steps (it is slow), but whole episodes,
because its cost grows along an episode.
"""

from __future__ import annotations

import os
import platform
import time

import numpy as np

from .env import PlumeEnv, TrailEnv


def _run(env, actions: np.ndarray, seed: int) -> tuple[float, float, int]:
    """(CPU seconds, wall seconds, episodes) for stepping through ``actions``."""
    env.reset(seed=seed)
    episodes = 0
    c0, t0 = time.process_time(), time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            episodes += 1
            env.reset()
    return time.process_time() - c0, time.perf_counter() - t0, episodes


def measure_world(world: str, *, steps: int = 20_000, baseline_steps: int = 2_000, episode_steps: int = 200,
                  obs_size: int = 160, seed: int = 0, repeats: int = 5, reference_steps: int = 400) -> dict:
    """Steps per second of each renderer in ``world`` ("trail" or "plume"), best of ``repeats``.

    The renderers' timings are interleaved (one of each per round), so that a
    change in the machine's load touches all of them alike, and counted in
    process CPU time, which another process's load does not stretch (the wall
    clock rates are in the result too). ``reference_steps`` > 0 also times
    ``ReferenceStyleRenderer`` (one round: it is slow).
    """
    cls = TrailEnv if world == "trail" else PlumeEnv
    params = {"max_steps": episode_steps}
    actions = np.random.default_rng(seed).integers(0, 3, size=max(steps, baseline_steps, reference_steps))
    best = {"incremental": [0.0, 0.0, 0], "redraw": [0.0, 0.0, 0], "reference": [0.0, 0.0, 0]}
    for r in range(repeats):
        runs = [("incremental", steps), ("redraw", baseline_steps)]
        if reference_steps and r == 0:
            runs.append(("reference", reference_steps))
        for name, n in runs:
            env = cls(params=params, renderer=name, obs_size=obs_size)
            cpu, wall, episodes = _run(env, actions[:n], seed)
            b = best[name]
            b[0], b[1], b[2] = max(b[0], n / cpu), max(b[1], n / wall), episodes
    inc, red, ref = best["incremental"], best["redraw"], best["reference"]
    doc = {"steps_per_s": inc[0], "baseline_steps_per_s": red[0], "speedup": inc[0] / red[0],
           "wall_steps_per_s": inc[1], "wall_baseline_steps_per_s": red[1],
           "steps": steps, "baseline_steps": baseline_steps, "mean_episode_steps": steps / max(1, inc[2])}
    if reference_steps:
        doc["reference_style_steps_per_s"] = ref[0]
        doc["speedup_vs_reference_style"] = inc[0] / ref[0]
    return doc


def machine() -> dict:
    return {"cpus": os.cpu_count(), "load_avg": [round(x, 2) for x in os.getloadavg()],
            "python": platform.python_version(), "numpy": np.__version__, "processor": platform.processor()}


def measure(worlds=("trail", "plume"), **kwargs) -> dict:
    doc = {w: measure_world(w, **kwargs) for w in worlds}
    doc["config"] = {"obs_size": kwargs.get("obs_size", 160),
                     "episode_steps": kwargs.get("episode_steps", 200),
                     "steps": kwargs.get("steps", 20_000),
                     "baseline_steps": kwargs.get("baseline_steps", 2_000),
                     "reference_steps": kwargs.get("reference_steps", 400),
                     "repeats": kwargs.get("repeats", 5),
                     "timing": "process CPU time, one thread, best of interleaved repeats, resets included"}
    doc["machine"] = machine()
    return doc
