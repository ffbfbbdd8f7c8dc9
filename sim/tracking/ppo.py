"""The tracking student: stable-baselines3 PPO with the thesis's hyperparameters.

Thesis 4.1.4, B.6, B.7; spec 5.4.

``ppo_hyperparameters(world)`` is the table of B.6 / B.7 as SB3 arguments:
1024 steps per env per rollout (x 8 envs), batch 256, 5 epochs, learning rate
1e-4, discount 0.98, GAE 0.9, clip range 0.2, max gradient norm 1, NatureCNN
features (SB3's ``CnnPolicy`` default, images scaled by 1/255), two 128-unit
ReLU layers each for the policy and the value heads. Two readings to note:

* B.6's "value function clip range 0.36" is ``vf_coef=0.36`` in the
  reference code (spec 5.4, 10.7); SB3's ``clip_range_vf`` stays off.
* The entropy coefficient is 0.1 for trails; for plumes the thesis says 0.25
  and the reference's HEAD uses 0.05 (spec 10.5). Default: the thesis (0.25);
  ``plume_ent_coef="reference"`` picks 0.05.

The training envs (8 by default, ``N_ENVS``, as the reference) are built by
``clients.ppo_tracker.envs``, which adds the curriculum wrapper. Imports torch
and stable-baselines3 at call time only.
"""

from __future__ import annotations

from typing import Any

N_ENVS = 8
N_STEPS = 1024

_COMMON: dict[str, Any] = {"n_steps": N_STEPS, "batch_size": 256, "n_epochs": 5, "learning_rate": 1e-4,
                           "gamma": 0.98, "gae_lambda": 0.9, "clip_range": 0.2, "max_grad_norm": 1.0,
                           "vf_coef": 0.36}
ENT_COEF = {"trail": 0.1, "plume": {"thesis": 0.25, "reference": 0.05}}


def ppo_hyperparameters(world: str, plume_ent_coef: str = "thesis") -> dict[str, Any]:
    """SB3 ``PPO`` keyword arguments for ``world`` ("trail" or "plume"), without the policy kwargs."""
    if world == "trail":
        ent = ENT_COEF["trail"]
    elif world == "plume":
        ent = ENT_COEF["plume"][plume_ent_coef]
    else:
        raise ValueError(f"unknown world {world!r}; known: trail, plume")
    return {**_COMMON, "ent_coef": ent}


def policy_kwargs() -> dict[str, Any]:
    import torch

    return {"net_arch": {"pi": [128, 128], "vf": [128, 128]}, "activation_fn": torch.nn.ReLU}


def make_ppo(world: str, env, *, seed: int | None = None, device: str = "auto", verbose: int = 0,
             plume_ent_coef: str = "thesis", **overrides):
    """A fresh PPO student on the vectorised ``env`` (``overrides`` replace any hyperparameter)."""
    from stable_baselines3 import PPO

    kwargs = {**ppo_hyperparameters(world, plume_ent_coef), **overrides}
    return PPO("CnnPolicy", env, policy_kwargs=policy_kwargs(), seed=seed, device=device, verbose=verbose,
               **kwargs)


def world_env_class(world: str):
    from .env import PlumeEnv, TrailEnv

    try:
        return {"trail": TrailEnv, "plume": PlumeEnv}[world]
    except KeyError:
        raise ValueError(f"unknown world {world!r}; known: trail, plume") from None
