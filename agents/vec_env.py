"""The training view of the chain for stable-baselines3: some robots learn, a controller drives the rest.

``AgentVecEnv`` is an SB3 ``VecEnv`` over the batched core (no subprocesses, no SuperSuit).
Each of its sub-environments is one *learning slot*: one controlled robot of one episode.

* ``agent="leader"``: the leader learns, the followers are driven by ``driver``;
* ``agent="follower"``: every follower learns (one shared policy), the leader is driven;
* ``agent="shared"``: every robot learns with one shared policy (parameter sharing).

The reward is the env's ([`envs.leader_follower`][]) minus ``divergence_penalty`` (100: as
much as 5 000 steps, 50 s, at 0.1 rad/s of error on both wheels) on the step an
episode diverges, so that ending an episode early by diverging never pays.

With B episodes and k learning robots per episode there are B·k slots.  What a slot observes,
how its 2 outputs become torques and what it is rewarded are the ``interface`` options
([`envs.interface`][]; the default is the robot's 8 raw observations, normalized torques and the
kernel's reward).  With ``residual`` set, a slot's mapped output is a correction added to the
``residual`` controller's action by [`agents.residual.residual_action`][]
(``a = clip(a_base + β a_rl, −1, 1)``, β = ``residual_scale``), and the slot also observes
``a_base`` (2 more observations).  The driver and the residual base are each one controller for the
whole batch; an episode that ends resets its rows alone (``reset(indices)``).

Autoreset is SB3's (same step, ``terminal_observation`` in ``infos``); episodes of one batch
start together, and every slot of an episode ends with it.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn

from agents.residual import RESIDUAL_LEVELS, residual_action, set_command
from agents.train_config import AGENT_MODES
from controllers.base import ControlContext, Controller, observation_for
from controllers.classical import make as make_controller
from envs.core import LeaderFollowerCore, ScenarioSampler
from envs.interface import AgentInterface, Interface, core_reward
from envs.kernel import OBS_BOUND
from envs.scenarios import Scenario


def controlled_robots(agent: str, num_robots: int) -> list[int]:
    """Indices of the learning robots for an agent mode."""
    if agent == "leader":
        return [0]
    if agent == "follower":
        if num_robots < 2:
            raise ValueError("agent='follower' needs at least one follower")
        return list(range(1, num_robots))
    if agent == "shared":
        return list(range(num_robots))
    raise ValueError(f"agent must be one of {AGENT_MODES}, got {agent!r}")


def check_residual_level(level: str, base: Controller | None, robots: list[int]) -> bool:
    """True for a command-level residual; ``ValueError`` if ``level`` is unknown or its base cannot take a command."""
    if level not in RESIDUAL_LEVELS:
        raise ValueError(f"residual level must be one of {', '.join(RESIDUAL_LEVELS)}, got {level!r}")
    if level == "torque":
        return False
    if base is None or not hasattr(base, "correction"):
        raise ValueError("a command-level residual needs a formation layer as its base (formation:NAME or "
                         "velocity:NAME)")
    if 0 in robots:
        raise ValueError("a command-level residual drives followers only (agent='follower')")
    return True


def slot_observation(obs: np.ndarray, robots: list[int], base_action: np.ndarray | None) -> np.ndarray:
    """Per-slot observations ``(B·k, F (+2 with a base))`` float32 from the agent features ``(B, N, F)``."""
    rows = obs[:, robots]
    if base_action is not None:
        rows = np.concatenate([rows, base_action[:, robots].astype(np.float32)], axis=-1)
    return rows.reshape(-1, rows.shape[-1]).astype(np.float32, copy=False)


class SlotStep(NamedTuple):
    """One step of every learning slot, as whole arrays (``S`` = B·k slots, ``F`` observation width)."""

    obs: np.ndarray
    """(S, F) float32: the next observation (an ended episode's slots: its restart's first one)."""
    reward: np.ndarray
    """(S,) float32: the reward of the step (the divergence penalty included)."""
    dones: np.ndarray
    """(S,) bool: the slot's episode ended (terminated or truncated)."""
    truncated: np.ndarray
    """(S,) bool: it ended at the time limit (SB3's ``TimeLimit.truncated``: the return is bootstrapped)."""
    terminal_obs: np.ndarray | None
    """(S, F) float32: the last observation of the ended slots (rows of running slots: theirs before the
    restart); None when no episode ended."""


class AgentVecEnv(VecEnv):
    """SB3 ``VecEnv`` of learning slots over B episodes (module docstring).

    Args:
        num_episodes: B.
        scenario: a scenario, B scenarios, or a sampler drawing one per episode (training).
        agent: ``leader``, ``follower`` or ``shared``.
        driver: controller of the robots that do not learn (ignored for ``shared``).
        residual: base controller of a residual policy (None: plain RL).
        residual_scale: β, the largest correction in normalized action units.
        seed: seeds episode b with ``seed + b`` at the first reset.
        interface: observation, action and reward options ([`envs.interface.Interface`][] or a dict).
        residual_level: ``torque`` (the residual corrects the base's action) or ``command`` (the formation
            task: it corrects the formation layer's follower velocity, [`agents.residual`][]).
    """

    def __init__(self, num_episodes: int, scenario: Scenario | Sequence[Scenario] | ScenarioSampler,
                 agent: str = "shared", driver: str | None = None, residual: str | None = None,
                 residual_scale: float = 0.05, seed: int = 0, effort_weight: float = 1e-3,
                 divergence_penalty: float = 100.0,
                 interface: Interface | dict[str, Any] | None = None, residual_level: str = "torque") -> None:
        self.core = LeaderFollowerCore(scenario, num_episodes, effort_weight=effort_weight)
        self.robots = controlled_robots(agent, self.core.num_robots)
        self.agent = agent
        needs_driver = len(self.robots) < self.core.num_robots
        if needs_driver and driver is None:
            raise ValueError(f"agent={agent!r} needs a driver controller for the other robots")
        first = self.core.scenarios[0]
        context = ControlContext.from_scenario(first)
        if any(s.torque_limit != first.torque_limit for s in self.core.scenarios):
            raise ValueError("training scenarios must share one torque limit (controllers are built for one)")
        self.driver: Controller | None = make_controller(driver, context) if needs_driver and driver else None
        self.base: Controller | None = make_controller(residual, context) if residual else None
        self.residual = residual
        self.command_level = check_residual_level(residual_level, self.base, self.robots)
        self.residual_scale = float(residual_scale)
        self.divergence_penalty = float(divergence_penalty)
        self.episodes = num_episodes
        self.interface = Interface.from_mapping(interface)
        self.io = AgentInterface(self.interface, num_episodes, self.core.num_robots, first.control_dt,
                                 first.torque_limit, task=self.core.task)
        dim = self.interface.obs_dim(self.core.task) + (2 if residual is not None and not self.command_level else 0)
        obs_space = spaces.Box(-OBS_BOUND, OBS_BOUND, (dim,), np.float32)
        act_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.render_mode = None
        super().__init__(num_episodes * len(self.robots), obs_space, act_space)
        self._base_seed = seed
        self._first = True
        self._actions: np.ndarray | None = None
        self._base: np.ndarray | None = None

    def _act(self, policy: Controller) -> np.ndarray:
        truth = self.core.truth if policy.uses_ground_truth else None
        return np.asarray(policy.act(observation_for(policy, self.core.observation), truth), dtype=float)

    def _controllers_act(self) -> None:
        self._driven = (self._act(self.driver) if self.driver is not None
                        else np.zeros((self.episodes, self.core.num_robots, 2)))
        # a command-level base acts once the policy's correction is known (step_wait)
        self._base = self._act(self.base) if self.base is not None and not self.command_level else None

    def _reset_controllers(self, episodes: np.ndarray | None) -> None:
        for c in (self.driver, self.base):
            if c is not None:
                c.reset(episodes)

    def _observe(self, features: np.ndarray) -> np.ndarray:
        """Slot observations of the interface ``features`` (B, N, F), the controllers acting on this observation."""
        self._controllers_act()
        return slot_observation(features, self.robots, self._base)

    def reset(self) -> np.ndarray:
        """Reset all episodes (seeds from `seed`, else ``seed + b`` the first time)."""
        seeds: list[int | None] = list(self._seeds)
        if self._first and all(s is None for s in seeds):
            seeds = [self._base_seed + b for b in range(self.episodes)]
        else:
            seeds = seeds[: self.episodes] if len(seeds) >= self.episodes else [None] * self.episodes
        self._first = False
        self.core.reset(seeds=seeds)
        self._reset_controllers(None)
        self._reset_seeds()
        self._reset_options()
        self.io.set_truth(self.core.truth, self.core.config)
        return self._observe(self.io.observe(self.core.observation, np.arange(self.episodes)))

    def step_async(self, actions: np.ndarray) -> None:
        """Store the slots' actions ``(B·k, 2)``."""
        self._actions = np.asarray(actions, dtype=np.float64)

    def step_wait(self) -> VecEnvStepReturn:
        """Step every episode; finished episodes reset at once, their slots' last observation in ``infos``."""
        step = self.step_slots()
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if step.terminal_obs is not None:
            for slot in np.flatnonzero(step.dones):
                infos[slot]["terminal_observation"] = step.terminal_obs[slot].copy()
                infos[slot]["TimeLimit.truncated"] = bool(step.truncated[slot])
        return step.obs, step.reward, step.dones, infos

    def step_slots(self, cut: np.ndarray | None = None) -> SlotStep:
        """Step every episode with the stored actions, as whole arrays of the slots (no per-slot Python).

        What [`step_wait`][] returns, with the ended slots' last observations as one array instead of
        ``infos`` dicts (the batched trainer's view, [`agents.batched_env`][]).  ``cut`` (B,) bool: episodes
        to end after this step at a time limit of their own (truncated; the batched trainer staggers the
        first episodes so that its slots do not all see the same second of an episode at once).
        """
        assert self._actions is not None
        k = len(self.robots)
        rl = np.clip(self._actions.reshape(self.episodes, k, 2), -1.0, 1.0)
        full = self._driven.copy()
        mapped = self.io.command(rl, self.robots)
        if self.command_level:
            assert self.base is not None
            set_command(self.base, self.robots, self.core.num_robots, mapped, self.residual_scale)
            full[:, self.robots] = self._act(self.base)[:, self.robots]
        elif self._base is not None:
            full[:, self.robots] = residual_action(self._base[:, self.robots], mapped, self.residual_scale)
        else:
            full[:, self.robots] = mapped
        self.core.step(full)
        terminated, truncated = self.core.terminated.copy(), self.core.truncated.copy()
        if cut is not None:
            truncated |= cut & ~terminated
        rewards = core_reward(self.interface, self.core)  # with the action the core applied: ``full``
        per_robot = rewards[:, self.robots] - self.divergence_penalty * terminated[:, None]
        reward = per_robot.reshape(-1).astype(np.float32)
        done_ep = terminated | truncated
        self.io.set_truth(self.core.truth, self.core.config)  # the critic's fields (interface privileged)
        features = self.io.observe(self.core.observation)  # every episode's state advances once, the ended ones' too
        last = None
        if done_ep.any():
            # The base action at the terminal observation, from a copy of the base: the real one must
            # not step twice (it acts once below, on the running episodes and the restarted ones).
            base_last = (self._act(copy.deepcopy(self.base)) if self.base is not None and not self.command_level
                         else None)
            last = slot_observation(features, self.robots, base_last).copy()
            idx = np.flatnonzero(done_ep)
            self.core.reset(indices=idx)
            self._reset_controllers(idx)
            self.io.restart(idx, self.core.obs)  # the ended episodes start over at their new first observation
            self.io.set_truth(self.core.truth, self.core.config)
            features = self.io.features(self.core.observation)
        return SlotStep(self._observe(features), reward, np.repeat(done_ep, k), np.repeat(truncated, k), last)

    def close(self) -> None:
        """Nothing to release."""

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """An attribute of this env, once per index."""
        return [getattr(self, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute of this env (shared by every slot)."""
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:
        """Call a method of this env once per index."""
        return [getattr(self, method_name)(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        """No slot is wrapped."""
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        """Slots do not render."""
        return [None for _ in range(self.num_envs)]

