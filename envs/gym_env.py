"""Gymnasium single-agent view of the chain: one policy drives every robot (``LeaderFollower-v0``).

Observation ``Box(-1e6, 1e6, (8 N,), float32)``: the per-agent observations of
[`envs.leader_follower`][] concatenated, leader first.  Action ``Box(-1, 1, (2 N,), float32)``:
the per-agent normalized torques concatenated the same way.  Reward: the sum of the agents'
rewards.  Terminated: divergence; truncated: the scenario's duration (the env truncates
itself, so the registration sets no ``max_episode_steps``).  ``info``: ``time`` [s],
``rewards`` per agent (N,), and ``truth``: agent name → ground-truth dict
([`envs.core.LeaderFollowerCore.agent_infos`][]).  ``step`` before ``reset`` or after the episode ended,
``render`` before ``reset``, and ``step``/``reset`` after ``close`` raise ``RuntimeError`` (the env keeps the
order itself: it is registered with ``order_enforce=False``).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from envs.core import ScenarioSampler, check_action
from envs.interface import Interface
from envs.kernel import OBS_BOUND
from envs.leader_follower import RENDER_MODES, check_seed, core_interface, single_episode_core
from envs.scenarios import Scenario


class LeaderFollowerEnv(gym.Env[np.ndarray, np.ndarray]):
    """One Gymnasium env over a batch of one of the physics core (module docstring is the manual)."""

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 20}

    def __init__(self, scenario: Scenario | str | ScenarioSampler = "paper", followers: int | None = None,
                 render_mode: str | None = None, effort_weight: float = 1e-3,
                 derivative_filter: float = 0.05, interface: Interface | dict[str, Any] | None = None) -> None:
        self.render_mode = render_mode
        self.core, self._view = single_episode_core(scenario, followers, render_mode, effort_weight,
                                                    derivative_filter)
        self.interface = Interface.from_mapping(interface)
        self._io = core_interface(self.interface, self.core)
        n = self.core.num_robots
        self.agents = list(self.core.agents)
        dim = self.interface.obs_dim(self.core.task) * n
        self.observation_space = spaces.Box(-OBS_BOUND, OBS_BOUND, (dim,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (2 * n,), np.float32)
        self._done = True
        self._started = False
        self._closed = False

    @property
    def scenario(self) -> Scenario:
        """The scenario of the current episode."""
        return self.core.scenarios[0]

    def _info(self, rewards: np.ndarray | None = None) -> dict[str, Any]:
        return {"time": int(self.core.step_count[0]) * self.core.control_dt,
                "rewards": (self.core.reward[0] if rewards is None else rewards).copy(),
                "truth": dict(zip(self.agents, self.core.agent_infos(0), strict=True))}

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode; ``seed`` reseeds (the first reset without one uses the scenario's seed).

        ``ValueError`` unless ``seed`` is None or a non-negative integer.
        """
        seed = check_seed(seed)
        if self._closed:
            raise RuntimeError("reset() called after close(); make a new env")
        super().reset(seed=seed)
        self.core.reset(seeds=[seed])
        self._done, self._started = False, True
        if self._view is not None:
            self._view.start(self.core)
        obs = self.core.obs[0] if self._io is None else self._io.start()[0]
        return obs.reshape(-1).copy(), self._info()

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply the concatenated action; ``ValueError`` on bad input (state unchanged)."""
        if self._done:
            if self._closed:
                raise RuntimeError("step() called after close(); make a new env")
            raise RuntimeError("step() called on a finished episode (or before reset()); call reset() first")
        n = self.core.num_robots
        u = check_action(action, (2 * n,), "LeaderFollower-v0").reshape(n, 2)
        if self._io is None:
            self.core.action[0] = u
        else:
            self._io.apply(u[None])
        if self.core.advance():
            raise ValueError("LeaderFollower-v0: action contains NaN or inf")
        terminated, truncated = self.core.ended(0)
        self._done = terminated or truncated
        if self._view is not None:
            self._view.record(self.core)
        if self._io is None:
            obs, rewards = self.core.obs[0], self.core.reward[0]
        else:
            obs, rewards = self._io.observe()[0], self._io.reward()[0]
        return obs.reshape(-1).copy(), float(rewards.sum()), terminated, truncated, self._info(rewards)

    def render(self) -> np.ndarray | None:  # type: ignore[override]
        """Draw robots, their paths and the reference in the plane (the paper's Figure 7).

        ``RuntimeError`` before the first [`reset`][] (there is no episode to draw) or after [`close`][].
        """
        if self._view is not None and (self._closed or not self._started):
            raise RuntimeError("render() called after close(); make a new env" if self._closed else
                               "render() called before reset(); call reset() first")
        return self._view.frame(self.core) if self._view is not None else None

    def close(self) -> None:
        """Release the renderer's figure; the env cannot be stepped or reset after it."""
        if self._view is not None:
            self._view.close()
        self._done, self._closed = True, True
