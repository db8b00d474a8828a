"""A batched-trained actor and critic as the shipped format: an SB3 ``PPO`` and its ``VecNormalize``.

The one place that knows both layouts (the coordinator adapts it when the run-folder format
changes): rsl_rl's ``MLPModel`` is ``Linear, act, …, Linear`` with a state-independent Gaussian
(``log_std_param``); SB3's ``MlpPolicy`` is ``mlp_extractor.policy_net`` (the hidden layers),
``action_net`` (the last layer) and ``log_std``, and the same for the value side.  The copy is exact,
so the exported model's ``predict(deterministic=True)`` is the trained actor's mean.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces

from agents.batched_env import SlotNormalizer

#: rsl_rl activation names -> SB3 ``activation_fn`` classes.
_ACTIVATIONS = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU, "elu": torch.nn.ELU}


class _Spaces(gym.Env):  # type: ignore[type-arg]
    """An env that only has the spaces: SB3 builds a model and a ``VecNormalize`` around it, never steps it."""

    def __init__(self, obs_dim: int) -> None:
        self.observation_space = spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)


def _linears(model: Any) -> list[torch.nn.Linear]:
    return [m for m in model.mlp if isinstance(m, torch.nn.Linear)]


def export_sb3(actor: Any, critic: Any, normalizer: SlotNormalizer | None,
               hidden: list[int], activation: str, obs_dim: int, gamma: float) -> tuple[Any, Any]:
    """(SB3 ``PPO``, ``VecNormalize`` or None) with the weights of ``actor``/``critic`` and the statistics.

    ``hidden``: the hidden widths of both networks; ``obs_dim``: F.  The ``VecNormalize`` is frozen
    (``training = False``); ``model.save`` / ``vec_normalize.save`` write the shipped files.
    """
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    venv: Any = DummyVecEnv([lambda: _Spaces(obs_dim)])
    vn = None
    if normalizer is not None and (normalizer.norm_obs or normalizer.norm_reward):
        vn = VecNormalize(venv, training=False, norm_obs=normalizer.norm_obs, norm_reward=normalizer.norm_reward,
                          clip_obs=normalizer.clip_obs, clip_reward=normalizer.clip_reward, gamma=gamma,
                          epsilon=normalizer.epsilon)
        vn.obs_rms = _copy_rms(normalizer.obs_rms)
        vn.ret_rms = _copy_rms(normalizer.ret_rms)
        venv = vn
    # SB3 draws the new model's initial weights from torch's global generator: the training's stream of
    # action noise must not depend on how often it exported (seed=None: SB3 reseeds nothing)
    rng = torch.get_rng_state()
    try:
        model = PPO("MlpPolicy", venv, device="cpu", verbose=0, seed=None,
                    policy_kwargs={"net_arch": list(hidden), "activation_fn": _ACTIVATIONS[activation]})
    finally:
        torch.set_rng_state(rng)
    policy: Any = model.policy
    with torch.no_grad():
        for src, net, head in ((_linears(actor), policy.mlp_extractor.policy_net, policy.action_net),
                               (_linears(critic), policy.mlp_extractor.value_net, policy.value_net)):
            dst = [m for m in net if isinstance(m, torch.nn.Linear)] + [head]
            if len(dst) != len(src):
                raise ValueError(f"export: {len(src)} layers do not map onto SB3's {len(dst)}")
            for s, d in zip(src, dst, strict=True):
                d.weight.copy_(s.weight)
                d.bias.copy_(s.bias)
        policy.log_std.copy_(log_std(actor))
    return model, vn


def log_std(actor: Any) -> torch.Tensor:
    """The actor's log σ (2,), from rsl_rl's Gaussian in either parameterization."""
    dist = actor.distribution
    if getattr(dist, "std_type", "log") == "log":
        return dist.log_std_param.detach().clamp(*dist.log_std_range)
    return torch.log(dist.std_param.detach().clamp(*dist.std_range))


def _copy_rms(rms: Any) -> Any:
    from stable_baselines3.common.running_mean_std import RunningMeanStd

    out = RunningMeanStd(shape=np.shape(rms.mean))
    out.mean, out.var, out.count = np.array(rms.mean, dtype=np.float64), np.array(rms.var, dtype=np.float64), \
        float(rms.count)
    return out
