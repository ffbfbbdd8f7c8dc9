"""Env steps per second, incremental renderer against the redraw baseline (``teachd bench envs``).

Three renderers of the same history: ``incremental`` (ours), ``redraw`` (the
baseline: the same image, redrawn from the whole history every step, in plain
Python) and, for context, ``reference`` (the reference's own algorithm, which
also redraws everything but with numpy calls per pixel; its image differs
slightly, see ``render.ReferenceStyleRenderer``).

One process, one thread: a single core. For each world, the same seeded
random actions drive an env with the incremental renderer and one with the
redraw baseline, on episodes of at most ``episode_steps`` steps (200: the trail's
limit; the plume's "3 x start distance" is replaced by 200 here so that the two
worlds are timed alike). Resets (sampling a new trail or start) are included in
the time, as in training. The baseline runs fewer steps (it is slow), but whole
episodes, because its cost grows along an episode.
"""

from __future__ import annotations

import os
import platform
import time

import numpy as np

from .env import PlumeEnv, TrailEnv


def _run(env, actions: np.ndarray, seed: int) -> tuple[float, int, int]:
    env.reset(seed=seed)
    episodes = 0
    t0 = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            episodes += 1
            env.reset()
    return time.perf_counter() - t0, len(actions), episodes


def measure_world(world: str, *, steps: int = 20_000, baseline_steps: int = 2_000, episode_steps: int = 200,
                  obs_size: int = 160, seed: int = 0, repeats: int = 3, reference_steps: int = 400) -> dict:
    """Best-of-``repeats`` steps/s for the renderers in ``world`` ("trail" or "plume").

    ``reference_steps`` > 0 also times ``ReferenceStyleRenderer`` (the
    reference's algorithm; for context, one repeat, it is slow).
    """
    cls, params = (TrailEnv, {"max_steps": episode_steps}) if world == "trail" else \
        (PlumeEnv, {"max_steps": episode_steps})
    actions = np.random.default_rng(seed).integers(0, 3, size=max(steps, baseline_steps))
    out = {}
    runs = [("incremental", steps, repeats), ("redraw", baseline_steps, repeats)]
    if reference_steps:
        runs.append(("reference", reference_steps, 1))
    for name, n, reps in runs:
        best, episodes = 0.0, 0
        for _ in range(reps):
            env = cls(params=params, renderer=name, obs_size=obs_size)
            secs, k, episodes = _run(env, actions[:n], seed)
            best = max(best, k / secs)
        out[name] = {"steps_per_s": best, "steps": n, "episodes": episodes}
    doc = {"steps_per_s": out["incremental"]["steps_per_s"],
           "baseline_steps_per_s": out["redraw"]["steps_per_s"],
           "speedup": out["incremental"]["steps_per_s"] / out["redraw"]["steps_per_s"],
           "steps": steps, "baseline_steps": baseline_steps,
           "mean_episode_steps": steps / max(1, out["incremental"]["episodes"])}
    if reference_steps:
        doc["reference_style_steps_per_s"] = out["reference"]["steps_per_s"]
        doc["speedup_vs_reference_style"] = doc["steps_per_s"] / doc["reference_style_steps_per_s"]
    return doc


def machine() -> dict:
    return {"cpus": os.cpu_count(), "load_avg": [round(x, 2) for x in os.getloadavg()],
            "python": platform.python_version(), "numpy": np.__version__, "processor": platform.processor()}


def measure(worlds=("trail", "plume"), **kwargs) -> dict:
    doc = {w: measure_world(w, **kwargs) for w in worlds}
    doc["config"] = {"obs_size": kwargs.get("obs_size", 160), "episode_steps": kwargs.get("episode_steps", 200),
                     "steps": kwargs.get("steps", 20_000), "baseline_steps": kwargs.get("baseline_steps", 2_000),
                     "reference_steps": kwargs.get("reference_steps", 400),
                     "timing": "best of repeats, one thread, resets included"}
    doc["machine"] = machine()
    return doc
