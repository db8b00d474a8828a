"""The training slots as one rsl_rl ``VecEnv``: whole torch arrays of every slot, SB3's normalization.

[`BatchedAgentEnv`][] wraps an [`agents.vec_env.AgentVecEnv`][] (the same observation, action,
reward, residual, driver and agent options, stepped by the same [`step_slots`][agents.vec_env.AgentVecEnv.step_slots])
and hands the batched trainer ([`agents.batched_trainer`][]) torch tensors of all ``S`` slots at once,
with no per-slot Python per step: SB3's path builds an ``infos`` dict per slot per step and
``VecNormalize`` loops over the slots for the terminal observations, which is what costs the time at
thousands of slots.

Normalization is [`SlotNormalizer`][]: SB3 ``VecNormalize``'s arithmetic (running mean and variance
of the raw observations, of the discounted return for the reward; the same clip and epsilon, the same
order of update and use), so a model trained here exports to a ``VecNormalize`` with the same
statistics ([`agents.batched_export.export_sb3`][]).

The step's ``extras`` follow rsl_rl's convention: ``time_outs`` (S,) float, 1 where the episode ended at
its time limit, and, since rsl_rl bootstraps a time-out from the value of the observation *before* the
step, ``terminal_obs`` (S, F), the ended slots' normalized last observations, so the trainer can
bootstrap as SB3 does, with the value of the terminal observation.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from rsl_rl.env import VecEnv
from stable_baselines3.common.running_mean_std import RunningMeanStd
from tensordict import TensorDict

from agents.vec_env import AgentVecEnv

#: The keys of the hyperparameter files' ``normalize`` block, with SB3 ``VecNormalize``'s defaults.
NORMALIZE_DEFAULTS: dict[str, Any] = {"norm_obs": True, "norm_reward": True, "clip_obs": 10.0, "clip_reward": 10.0,
                                      "epsilon": 1e-8}


class SlotNormalizer:
    """SB3 ``VecNormalize``'s observation and reward normalization on whole arrays of ``S`` slots.

    Args:
        num_slots: S; obs_dim: F; gamma: the discount of the running return the reward is scaled by.
        norm_obs, norm_reward, clip_obs, clip_reward, epsilon: as ``VecNormalize``'s.
    """

    def __init__(self, num_slots: int, obs_dim: int, gamma: float, norm_obs: bool = True, norm_reward: bool = True,
                 clip_obs: float = 10.0, clip_reward: float = 10.0, epsilon: float = 1e-8) -> None:
        self.obs_rms = RunningMeanStd(shape=(obs_dim,))
        self.ret_rms = RunningMeanStd(shape=())
        self.returns = np.zeros(num_slots)
        self.gamma, self.norm_obs, self.norm_reward = float(gamma), bool(norm_obs), bool(norm_reward)
        self.clip_obs, self.clip_reward, self.epsilon = float(clip_obs), float(clip_reward), float(epsilon)
        self.training = True

    def obs(self, obs: np.ndarray, update: bool) -> np.ndarray:
        """(S, F) float32 normalized observations (the running statistics first updated with ``obs`` if ``update``)."""
        if not self.norm_obs:
            return obs.astype(np.float32, copy=False)
        if update and self.training:
            self.obs_rms.update(obs)
        return self.normalize_obs(obs)

    def normalize_obs(self, obs: np.ndarray) -> np.ndarray:
        """(S, F) float32: ``clip((obs − mean) / sqrt(var + ε), ±clip_obs)``, the statistics frozen."""
        if not self.norm_obs:
            return obs.astype(np.float32, copy=False)
        out = np.clip((obs - self.obs_rms.mean) / np.sqrt(self.obs_rms.var + self.epsilon), -self.clip_obs,
                      self.clip_obs)
        return out.astype(np.float32)

    def reward(self, reward: np.ndarray, dones: np.ndarray) -> np.ndarray:
        """(S,) float32 rewards ``clip(r / sqrt(var(return) + ε), ±clip_reward)`` (returns of ended slots restart)."""
        if self.training:
            self.returns = self.returns * self.gamma + reward
            self.ret_rms.update(self.returns)
        out = (np.clip(reward / np.sqrt(self.ret_rms.var + self.epsilon), -self.clip_reward, self.clip_reward)
               if self.norm_reward else reward)
        self.returns[dones] = 0.0
        return np.asarray(out, dtype=np.float32)

    def reset(self) -> None:
        """All returns restart (every episode reset)."""
        self.returns[:] = 0.0

    def state(self) -> dict[str, Any]:
        """The statistics as plain numbers and tensors (a ``torch.load(weights_only=True)`` checkpoint holds them)."""
        return {"obs_mean": torch.as_tensor(self.obs_rms.mean), "obs_var": torch.as_tensor(self.obs_rms.var),
                "obs_count": float(self.obs_rms.count), "ret_mean": float(self.ret_rms.mean),
                "ret_var": float(self.ret_rms.var), "ret_count": float(self.ret_rms.count),
                "returns": torch.as_tensor(self.returns)}

    def load_state(self, state: dict[str, Any]) -> None:
        """Restore [`state`][]."""
        self.obs_rms.mean = state["obs_mean"].numpy().astype(np.float64)
        self.obs_rms.var = state["obs_var"].numpy().astype(np.float64)
        self.obs_rms.count = float(state["obs_count"])
        self.ret_rms.mean = np.array(state["ret_mean"], dtype=np.float64)
        self.ret_rms.var = np.array(state["ret_var"], dtype=np.float64)
        self.ret_rms.count = float(state["ret_count"])
        self.returns = state["returns"].numpy().astype(np.float64).copy()


class BatchedAgentEnv(VecEnv):
    """rsl_rl ``VecEnv`` of the learning slots of an [`AgentVecEnv`][agents.vec_env.AgentVecEnv] (module docstring).

    Observations are a ``TensorDict`` with one group, ``policy`` (S, F) float32; actions (S, 2) in [-1, 1]
    (clipped by the env, as in SB3's path); rewards (S,) float32 and dones (S,) bool.

    Args:
        venv: the slots.
        normalize: the hyperparameter file's ``normalize`` block (None: raw observations and rewards).
        gamma: the return's discount for the reward scale.
        stagger_seed: if given, each episode's *first* run ends early, at a time limit drawn uniformly from
            its control steps (seeded), and is then restarted as usual: thousands of episodes that start
            together would otherwise all be at the same second of the scenario in every rollout (rsl_rl's
            environments randomize the first episode's length for the same reason).  None: every episode
            runs its whole duration (what SB3's path does).
    """

    def __init__(self, venv: AgentVecEnv, normalize: dict[str, Any] | None, gamma: float,
                 stagger_seed: int | None = None) -> None:
        self.venv = venv
        self.num_envs = venv.num_envs
        self.num_actions = 2
        self.device = "cpu"
        self.cfg: dict[str, Any] = {}
        first = venv.core.scenarios[0]
        self.max_episode_length = int(round(first.duration / first.control_dt))
        self.episode_length_buf = torch.zeros(self.num_envs, dtype=torch.long)
        dim = int(venv.observation_space.shape[0])  # type: ignore[index]
        options = {**NORMALIZE_DEFAULTS, **(normalize or {})} if normalize is not None else \
            {**NORMALIZE_DEFAULTS, "norm_obs": False, "norm_reward": False}
        self.normalizer = SlotNormalizer(self.num_envs, dim, gamma, **options)
        self._obs: TensorDict | None = None
        self._first_cut: np.ndarray | None = None
        self._t = 0
        if stagger_seed is not None:
            episodes = venv.episodes
            self._first_cut = np.random.default_rng(stagger_seed).integers(1, self.max_episode_length + 1, episodes)
        self._in_first = np.ones(venv.episodes, dtype=bool)

    def _wrap(self, obs: np.ndarray) -> TensorDict:
        return TensorDict({"policy": torch.from_numpy(obs)}, batch_size=[self.num_envs])

    def reset(self) -> TensorDict:
        """Reset every episode (the first time from ``seed + b``); returns the normalized first observations."""
        raw = self.venv.reset()
        self._t = 0
        self._in_first[:] = True
        self.normalizer.reset()
        self.episode_length_buf.zero_()
        self._obs = self._wrap(self.normalizer.obs(raw, update=True))
        return self._obs

    def get_observations(self) -> TensorDict:
        """The current normalized observations (the first call resets)."""
        return self._obs if self._obs is not None else self.reset()

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict[str, Any]]:
        """Step every slot with ``actions`` (S, 2); ``extras``: ``time_outs`` (S,), ``terminal_obs`` (S, F) or None."""
        self.venv.step_async(actions.detach().numpy())
        self._t += 1
        cut = None
        if self._first_cut is not None:
            cut = self._in_first & (self._first_cut == self._t)
        step = self.venv.step_slots(cut)
        if self._first_cut is not None:  # an episode that ended (cut, diverged or at its limit) runs whole from now
            self._in_first &= ~step.dones.reshape(self.venv.episodes, -1)[:, 0]
            if not self._in_first.any():
                self._first_cut = None
        obs = self.normalizer.obs(step.obs, update=True)
        reward = self.normalizer.reward(step.reward, step.dones)
        terminal = (torch.from_numpy(self.normalizer.normalize_obs(step.terminal_obs))
                    if step.terminal_obs is not None else None)
        self.episode_length_buf += 1
        self.episode_length_buf[torch.from_numpy(step.dones)] = 0
        self._obs = self._wrap(obs)
        extras = {"time_outs": torch.from_numpy(step.truncated.astype(np.float32)), "terminal_obs": terminal}
        return self._obs, torch.from_numpy(reward), torch.from_numpy(step.dones), extras
