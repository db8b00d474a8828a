"""Native batched environments: B episodes stepped by one kernel call, no subprocesses.

* [`LeaderFollowerVectorEnv`][] is a Gymnasium ``VectorEnv`` (autoreset ``NEXT_STEP``, the
  Gymnasium default): the step after an episode ends resets it and returns its first
  observation with reward 0.  It is the ``vector_entry_point`` of ``LeaderFollower-v0``.
* [`envs.sb3_vec_env.LeaderFollowerSB3VecEnv`][] is a stable-baselines3 ``VecEnv`` over it (SB3
  resets in the same step and puts the last observation in ``info["terminal_observation"]``; its own
  module, as it imports SB3 and torch).

Both observe and act like [`envs.gym_env.LeaderFollowerEnv`][], one row per episode:
observations ``(B, 8 N)`` float32, actions ``(B, 2 N)``, reward the sum over agents.
Episode ``b`` seeded with ``s`` reproduces the single env reset with seed ``s``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector.utils import batch_space
from gymnasium.vector.vector_env import AutoresetMode

from envs.core import LeaderFollowerCore, ScenarioSampler, check_action
from envs.interface import Interface
from envs.kernel import OBS_BOUND
from envs.leader_follower import check_seed, check_weights, core_interface, resolve_scenario
from envs.reference_kinds import short_repr
from envs.scenarios import Scenario


def _seeds(seed: int | Sequence[int | None] | None, n: int) -> list[int | None]:
    if seed is None:
        return [None] * n
    if isinstance(seed, int | np.integer) and not isinstance(seed, bool):
        first = int(seed) if check_seed(seed) is not None else 0
        return [first + i for i in range(n)]
    if not isinstance(seed, Sequence) or isinstance(seed, str | bytes):
        raise ValueError(f"reset(seed=...) must be None, a non-negative integer or a list of {n} (each one or None), "
                         f"got {short_repr(seed)}")
    seeds = [check_seed(s) for s in seed]
    if len(seeds) != n:
        raise ValueError(f"got {len(seeds)} seeds for {n} environments")
    return seeds


class LeaderFollowerVectorEnv(gym.vector.VectorEnv):
    """B leader–follower episodes as one Gymnasium ``VectorEnv`` (see the module docstring).

    Args:
        num_envs: B.
        scenario: one scenario for all, a sequence of B, a name/file, or a sampler.
        followers, effort_weight, derivative_filter, interface: as in [`envs.gym_env.LeaderFollowerEnv`][].

    ``info`` holds arrays over the batch: ``time`` (B,), ``rewards`` (B, N) and ``truth``
    (B, N, 20) named in [`envs.fields.TRUTH`][] (ground truth for scoring only).
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, scenario: Scenario | Sequence[Scenario] | str | ScenarioSampler = "paper",
                 followers: int | None = None, effort_weight: float = 1e-3, derivative_filter: float = 0.05,
                 render_mode: str | None = None, interface: Interface | dict[str, Any] | None = None) -> None:
        if render_mode is not None:
            raise ValueError("the batched env does not render; render a single env instead")
        source = scenario if isinstance(scenario, Sequence) and not isinstance(scenario, str) else \
            resolve_scenario(scenario, followers)  # type: ignore[arg-type]
        effort_weight, derivative_filter = check_weights(effort_weight, derivative_filter)
        self.core = LeaderFollowerCore(source, num_envs, effort_weight=effort_weight,
                                       derivative_filter=derivative_filter)
        self.interface = Interface.from_mapping(interface)
        self._io = core_interface(self.interface, self.core)
        n = self.core.num_robots
        self.num_envs = num_envs
        self.render_mode = None
        self.single_observation_space = spaces.Box(-OBS_BOUND, OBS_BOUND, (self.interface.obs_dim(self.core.task) * n,),
                                                   np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, (2 * n,), np.float32)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._needs_reset = np.zeros(num_envs, dtype=bool)
        self._started = False
        self._closed = False

    def _info(self, rewards: np.ndarray | None = None) -> dict[str, Any]:
        return {"time": self.core.time.copy(), "rewards": (self.core.reward if rewards is None else rewards).copy(),
                "truth": self.core.truth.copy()}

    def features(self, restart: np.ndarray | None = None) -> np.ndarray:
        """The agents' observations ``(B, F N)`` after a reset of episodes ``restart`` (all: None) or a step.

        With the default interface these are the core's; otherwise the interface's features, its
        state advanced once (so call it once per reset or step).
        """
        if self._io is None:
            return self.core.obs.reshape(self.num_envs, -1).copy()
        feats = self._io.start(restart) if restart is not None else self._io.observe()
        return feats.reshape(self.num_envs, -1).copy()

    def restarted(self, rows: np.ndarray) -> np.ndarray:
        """Observations ``(B, F N)`` once episodes ``rows`` were reset after this step's [`features`][].

        Same-step autoreset: the other episodes' interface state was already advanced this step and
        is left as it is; the restarted ones start over.
        """
        if self._io is None:
            return self.core.obs.reshape(self.num_envs, -1).copy()
        return self._io.restart(rows).reshape(self.num_envs, -1).copy()

    def apply(self, acts: np.ndarray) -> None:
        """Write the checked outputs ``(B, 2 N)`` into the core, mapped by the interface."""
        u = acts.reshape(self.num_envs, self.core.num_robots, 2)
        if self._io is None:
            self.core.action[...] = u
        else:
            self._io.apply(u)

    def rewards(self) -> np.ndarray:
        """The step's per-robot rewards (B, N)."""
        return self.core.reward if self._io is None else self._io.reward()

    def reset(self, *, seed: int | Sequence[int | None] | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every episode; an int seed s seeds episode b with s + b."""
        seeds = _seeds(seed, self.num_envs)
        if self._closed:
            raise RuntimeError("reset() called after close(); make a new env")
        self.core.reset(seeds=seeds)
        self._needs_reset[:] = False
        self._started = True
        return self.features(np.arange(self.num_envs)), self._info()

    def close(self, **kwargs: Any) -> None:
        """Close the batch: it cannot be stepped or reset after it."""
        self._closed = True
        super().close(**kwargs)

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every episode; those that ended on the previous step are reset instead.

        ``RuntimeError`` before the first [`reset`][] (Gymnasium's order) or after [`close`][].
        """
        if self._closed or not self._started:
            raise RuntimeError("step() called after close(); make a new env" if self._closed else
                               "step() called before reset(); call reset() first")
        n = self.core.num_robots
        acts = check_action(actions, (self.num_envs, 2 * n), "LeaderFollowerVectorEnv", batch="env")
        self.apply(acts)
        self.core.advance()
        rewards = self.rewards()
        reward = rewards.sum(axis=1)
        terminated = self.core.terminated.copy()
        truncated = self.core.truncated.copy()
        idx = np.flatnonzero(self._needs_reset)
        if len(idx):
            self.core.reset(indices=idx)
            reward[idx] = 0.0
            terminated[idx] = False
            truncated[idx] = False
        obs = self.features(idx)
        self._needs_reset = terminated | truncated
        return obs, reward, terminated, truncated, self._info(rewards)
