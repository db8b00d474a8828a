"""stable-baselines3 ``VecEnv`` over the batched core (same-step autoreset, SB3's convention)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn

from envs.core import check_action
from envs.vector_env import LeaderFollowerVectorEnv


class LeaderFollowerSB3VecEnv(VecEnv):
    """B episodes as an SB3 ``VecEnv``; arguments as [`envs.vector_env.LeaderFollowerVectorEnv`][].

    ``infos[b]`` is empty except at an episode's end, where it holds ``terminal_observation``,
    ``TimeLimit.truncated`` and, after a divergence, ``diverged``.
    """

    def __init__(self, num_envs: int = 1, scenario: Any = "paper", **kwargs: Any) -> None:
        self.venv = LeaderFollowerVectorEnv(num_envs, scenario, **kwargs)
        self.core = self.venv.core
        super().__init__(num_envs, self.venv.single_observation_space, self.venv.single_action_space)
        self._actions: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        """Reset all episodes with the seeds given to `seed` (used once)."""
        self.core.reset(seeds=self._seeds)
        self._reset_seeds()
        self._reset_options()
        return self.venv.features(np.arange(self.num_envs))

    def step_async(self, actions: np.ndarray) -> None:
        """Store the actions ``(B, 2 N)``."""
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        """Step all episodes; finished ones are reset at once (same-step autoreset)."""
        n = self.core.num_robots
        acts = check_action(self._actions, (self.num_envs, 2 * n), "LeaderFollowerSB3VecEnv", batch="env")
        self.venv.apply(acts)
        self.core.advance()
        reward = self.venv.rewards().sum(axis=1).astype(np.float32)
        obs = self.venv.features()
        terminated, truncated = self.core.terminated, self.core.truncated
        dones = terminated | truncated
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if dones.any():
            idx = np.flatnonzero(dones)
            for b in idx:
                infos[b]["terminal_observation"] = obs[b].copy()
                infos[b]["TimeLimit.truncated"] = bool(truncated[b])
                if terminated[b]:
                    infos[b]["diverged"] = self.core.divergence_reason(int(b))
            self.core.reset(indices=idx)
            obs[idx] = self.venv.restarted(idx)[idx]
        return obs, reward, dones, infos

    def close(self) -> None:
        """Nothing to release."""

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """The attribute of the (shared) batched env, once per index."""
        return [getattr(self.venv, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute of the batched env (shared by all indices)."""
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:
        """Call a method of the batched env once per index."""
        return [getattr(self.venv, method_name)(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        """No sub-env is wrapped."""
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        """The batched env does not render."""
        return [None for _ in range(self.num_envs)]
