"""PettingZoo parallel environment of a leader and N followers (differential-drive robots).

Agents
    ``leader``, ``follower_1`` … ``follower_N``: the leader tracks the reference curve's wheel
    speeds; follower i tracks the wheel speeds of the robot ahead of it (the paper's Section 4).

Action (per agent)
    ``Box(-1, 1, (2,), float32)``: normalized wheel torques (right, left); the plant receives
    ``clip(a, -1, 1) · torque_limit`` [N·m], held for one control step (zero-order hold).

Observation (per agent), ``Box(-1e6, 1e6, (8,), float32)``
    0–1  measured wheel speeds (ωR, ωL) [rad/s]: true speeds plus Gaussian noise of std
         ``sensor_noise``, seen ``measurement_delay`` control steps late;
    2–3  reference wheel speeds [rad/s]: the leader's from the reference curve at the current
         time (docs/model.md §3); a follower's is the robot ahead's measured (noisy, delayed) speeds;
    4–5  reference derivative [rad/s²]: the leader's analytic; a follower's is estimated by a
         first-order filtered difference of its reference, T_f = ``derivative_filter`` (0.05 s):
         ``r̂̇_k = r̂̇_{k−1} + Δt/(T_f + Δt) · ((r_k − r_{k−1})/Δt − r̂̇_{k−1})``, starting at 0;
    6–7  the last action applied, clipped to [-1, 1].
    Typical scale: speeds 2.5–10 rad/s and derivatives below 3 rad/s² on the paper scenario.

Reward (per agent)
    ``−(eR² + eL²) − c (aR² + aL²)`` with e = true wheel speed − target [rad/s] after the step,
    the target being the reference curve (leader) or the robot ahead's *true* speeds
    (follower), and c = ``effort_weight`` (1e-3) on the clipped normalized action.

Start
    Wheels on the reference ωd(0); the leader on the curve's start, tangent to it; follower i
    ``i · spacing`` behind it along the initial heading.

Termination and truncation
    If any wheel becomes non-finite or exceeds ``omega_max``, the whole chain terminates (the
    robots are coupled through their references); ``info[agent]["diverged"]`` turns 1.0,
    [`LeaderFollowerParallelEnv.divergence_reason`][] says who and when, and the state stays
    at its last finite value.  The episode truncates at the scenario's ``duration``, which is
    scenario data, so the env truncates itself, or after ``max_cycles`` steps if that is sooner
    (PettingZoo's convention); the final infos then hold ``TimeLimit.truncated`` = 1.0.

Interface
    ``interface=`` (an [`envs.interface.Interface`][] or a dict of its options) changes what the
    agents observe (``tracking``: 14 + 2·history fields), how their action becomes a torque
    (``accel``, ``incremental``) and the reward (``log``); the default is what this docstring says.

Interface for training with a generic client (TorchRL, SuperSuit + SB3, RLlib)
    Pass ``interface={"observation": "tracking", "action": "accel", "reward": "log"}`` (the
    examples/ scripts do).  The default reward is the raw ``−(eR² + eL²)``: about −0.02 per step
    at nominal FL's 0.09 rad/s, but a random policy spins the wheels up to ``omega_max`` (the
    paper scenario diverges near 38 s) and earns down to −1.5e4 per step and −1.3e7 to −1.7e7 per
    episode, a scale that swamps a value function; ``log`` is ``−log(1 + e²/σ²)``, at least −15 per
    step for the same random policy (−7e4 per episode).  ``tracking`` adds the error (reference −
    speed), its integral and history as features, which the raw speeds leave the network to find;
    ``accel`` maps the action through the nominal An⁻¹ (cond 24).  PPO on the paper scenario:
    0.43 rad/s with the default, 0.028 with these (README, "The design, and what each choice bought").

Info (per agent): the same keys at reset and every step, float32 values of fixed shapes (the
table of [`envs.agent_infos`][]): ``time`` and the ground truth ``omega``, ``pose``, ``b``,
``lumped``, ``disturbance``, ``params``, ``target`` (for the oracle and scoring only, never a
policy under evaluation), ``diverged`` (0.0/1.0) and ``TimeLimit.truncated`` (0.0/1.0, 1.0 iff
the last step truncated the episode; a reset does not clear it, so SuperSuit's vectorizer keeps
it).  ``infos="minimal"`` keeps only the last two.

Version history: v0, first release; infos of fixed keys and float32 values, ``max_cycles`` and
``infos=`` (the reward and observation unchanged).
"""

from __future__ import annotations

import functools
import os
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec_wrapper
from pettingzoo.utils.wrappers import OrderEnforcingWrapper

from envs.agent_infos import agent_infos, check_info_mode, minimal_infos
from envs.core import LeaderFollowerCore, ScenarioSampler, check_action
from envs.interface import CoreInterface, Interface
from envs.kernel import OBS_BOUND
from envs.reference_kinds import as_number, short_repr
from envs.scenarios import Scenario, load_scenario

OBS_DIM = 8


def resolve_scenario(scenario: Scenario | str | os.PathLike[str] | ScenarioSampler,
                     followers: int | None) -> Scenario | ScenarioSampler:
    """A scenario object from a name, a file path or an object; ``followers`` overrides its chain length.

    ``ValueError`` for anything else (``scenario=5``) and for a ``followers`` that is not a whole number.
    """
    if isinstance(scenario, str | os.PathLike):
        scenario = load_scenario(os.fspath(scenario))
    elif not isinstance(scenario, Scenario) and not callable(scenario):
        raise ValueError(f"scenario must be a Scenario, a built-in name, a .yaml/.json path or a sampler "
                         f"(a callable of an RNG), got {short_repr(scenario)}")
    if followers is not None:
        if not isinstance(scenario, Scenario):
            raise ValueError("followers= can only override a fixed scenario, not a sampler")
        if isinstance(followers, bool) or not isinstance(followers, int | np.integer):
            raise ValueError(f"followers must be a non-negative integer or None, got {short_repr(followers)}")
        scenario = scenario.replace(followers=int(followers))
    return scenario


def check_seed(seed: Any, who: str = "reset") -> int | None:
    """``seed`` as an int (or None), the RNG seed of ``reset(seed=)``; ``ValueError`` unless a non-negative integer."""
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"{who}(seed=...) must be a non-negative integer or None, got {short_repr(seed)}")
    return int(seed)


def check_weights(effort_weight: Any, derivative_filter: Any) -> tuple[float, float]:
    """The reward's effort weight c (>= 0) and the derivative filter's T_f [s] (> 0) as floats, or ``ValueError``."""
    c = as_number("effort_weight", effort_weight)
    tf = as_number("derivative_filter", derivative_filter)
    if c < 0:
        raise ValueError(f"effort_weight must be >= 0, got {c}")
    if not tf > 0:
        raise ValueError(f"derivative_filter must be > 0 s, got {tf}")
    return c, tf


RENDER_MODES = ("human", "rgb_array")


def core_interface(interface: Interface | dict[str, Any] | None, core: LeaderFollowerCore) -> CoreInterface | None:
    """The views' interface helper, or None for the default interface on the wheel-speed task (the views' fast path)."""
    options = Interface.from_mapping(interface)
    return None if options.is_default and core.task_state is None else CoreInterface(options, core)


def single_episode_core(scenario: Scenario | str | ScenarioSampler, followers: int | None, render_mode: str | None,
                        effort_weight: float, derivative_filter: float) -> tuple[LeaderFollowerCore, Any]:
    """The batch-of-one core of a single env and its render helper (None without a render mode)."""
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise ValueError(f"render_mode {render_mode!r} is not one of {list(RENDER_MODES)}")
    effort_weight, derivative_filter = check_weights(effort_weight, derivative_filter)
    core = LeaderFollowerCore(resolve_scenario(scenario, followers), 1, effort_weight=effort_weight,
                              derivative_filter=derivative_filter)
    view = None
    if render_mode is not None:
        from envs.render import CoreView

        view = CoreView(core.agents, render_mode)
    return core, view


class LeaderFollowerParallelEnv(ParallelEnv):
    """The leader–follower chain as a PettingZoo ``ParallelEnv`` (module docstring is the manual).

    Args:
        scenario: a [`Scenario`][], a built-in name or file path, or a sampler drawing one
            scenario per episode from the env's RNG.
        followers: overrides the scenario's number of followers.
        render_mode: ``None``, ``"rgb_array"`` or ``"human"``.
        effort_weight: c in the reward.
        derivative_filter: T_f [s] of the follower's reference-derivative estimate.
        interface: observation, action and reward options ([`envs.interface`][]; default: the first round's).
        max_cycles: truncate after this many steps (PettingZoo's convention) if sooner than the scenario's
            ``duration``; ``None``: at the duration.
        infos: ``"full"`` (ground truth, ``diverged``, ``TimeLimit.truncated``) or ``"minimal"`` (the last two).
    """

    metadata: dict[str, Any] = {"name": "leader_follower_v0", "render_modes": list(RENDER_MODES), "render_fps": 20,
                                "is_parallelizable": True}

    def __init__(self, scenario: Scenario | str | ScenarioSampler = "paper", followers: int | None = None,
                 render_mode: str | None = None, effort_weight: float = 1e-3,
                 derivative_filter: float = 0.05, interface: Interface | dict[str, Any] | None = None,
                 max_cycles: int | None = None, infos: str = "full") -> None:
        self.render_mode = render_mode
        if max_cycles is not None and (isinstance(max_cycles, bool) or not isinstance(max_cycles, int | np.integer)
                                       or max_cycles < 1):
            raise ValueError(f"max_cycles must be a positive integer or None, got {short_repr(max_cycles)}")
        self.max_cycles = None if max_cycles is None else int(max_cycles)
        self.infos = check_info_mode(infos)
        self._truncated = False
        self.core, self._view = single_episode_core(scenario, followers, render_mode, effort_weight,
                                                    derivative_filter)
        self.interface = Interface.from_mapping(interface)
        self._io = core_interface(self.interface, self.core)
        self.possible_agents: list[str] = list(self.core.agents)
        self.agents: list[str] = []
        self._started = False
        self._closed = False
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        # views of episode 0's action, observation and reward rows (the core never reallocates these arrays)
        self._rows = (self.core.action[0], self.core.obs[0], self.core.reward[0])
        self._running = dict.fromkeys(self.possible_agents, False)  # terminations and truncations while it runs
        self._last_step = 0

    @functools.cache  # noqa: B019 - one space object per agent for the env's lifetime (PettingZoo API)
    def observation_space(self, agent: str) -> spaces.Box:
        """``Box(-1e6, 1e6, (F,), float32)``, F = 8 by default; see the module docstring for the fields."""
        self._check_agent(agent)
        return spaces.Box(-OBS_BOUND, OBS_BOUND, (self.interface.obs_dim(self.core.task),), np.float32)

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> spaces.Box:
        """``Box(-1, 1, (2,), float32)``: normalized (right, left) wheel torques."""
        self._check_agent(agent)
        return spaces.Box(-1.0, 1.0, (2,), np.float32)

    def _check_agent(self, agent: str) -> None:
        if agent not in self._index:
            raise ValueError(f"unknown agent {agent!r}; agents are {self.possible_agents}")

    @property
    def scenario(self) -> Scenario:
        """The scenario of the current episode."""
        return self.core.scenarios[0]

    @property
    def divergence_reason(self) -> str:
        """Who diverged and when, as text, once the episode terminated; ``""`` while it runs."""
        return self.core.divergence_reason(0)

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """Start an episode; ``seed`` reseeds the env's RNG (first reset without one uses the scenario's seed).

        ``ValueError`` unless ``seed`` is None or a non-negative integer.
        """
        seed = check_seed(seed)
        if self._closed:
            raise RuntimeError("reset() called after close(); make a new env")
        self.core.reset(seeds=[seed])
        self.agents = self.possible_agents[:]
        self._started = True
        last = self.core.num_steps.item(0)
        self._last_step = last if self.max_cycles is None else min(last, self.max_cycles)
        if self._view is not None:
            self._view.start(self.core)
        rows = self.core.obs[0] if self._io is None else self._io.start()[0]
        obs = dict(zip(self.possible_agents, rows.copy()))  # noqa: B905
        return obs, self._infos()

    def _infos(self) -> dict[str, dict[str, Any]]:
        return agent_infos(self.core, self.infos, self._truncated, self.possible_agents)

    def step(self, actions: dict[str, Any]) -> tuple[dict[str, np.ndarray], dict[str, float], dict[str, bool],
                                                     dict[str, bool], dict[str, dict[str, Any]]]:
        """Apply one action per live agent; raises ``ValueError`` on bad input, leaving the state as it was."""
        if not self.agents:
            if self._closed:
                raise RuntimeError("step() called after close(); make a new env")
            raise RuntimeError("step() called on a finished episode (or before reset()); call reset() first")
        if not isinstance(actions, dict):
            raise ValueError(f"actions must be a dict of agent name -> action for {self.possible_agents}, "
                             f"got {type(actions).__name__}")
        if actions.keys() != self._index.keys():
            unknown = sorted(set(actions) - set(self._index))
            if unknown:
                raise ValueError(f"unknown agent(s) {unknown}; agents are {self.possible_agents}")
            raise ValueError(f"no action for agent(s) {[a for a in self.possible_agents if a not in actions]}")
        core, agents = self.core, self.possible_agents
        if self._io is None:
            batch = self._rows[0]
            for agent, i in self._index.items():
                a = actions[agent]
                if a.__class__ is np.ndarray and a.shape == (2,) and a.dtype.kind == "f":  # fast path
                    batch[i] = a
                else:
                    batch[i] = check_action(a, (2,), agent)
            if core.advance():  # refused: some action is not finite; name the agent
                for agent in agents:
                    check_action(actions[agent], (2,), agent)
            obs = dict(zip(agents, self._rows[1].copy()))  # noqa: B905
            rewards = dict(zip(agents, self._rows[2].tolist()))  # noqa: B905
        else:
            u = np.stack([check_action(actions[agent], (2,), agent) for agent in agents])
            self._io.apply(u[None])
            core.advance()
            obs = dict(zip(agents, self._io.observe()[0].copy()))  # noqa: B905
            rewards = dict(zip(agents, self._io.reward()[0].tolist()))  # noqa: B905
        # (terminated, truncated) as core.ended(0), with the step limit min(duration, max_cycles) read at reset
        term = core.status.item(0) != 0
        trunc = not term and core.step_count.item(0) >= self._last_step
        self._truncated = trunc
        if self.infos == "minimal":
            infos = minimal_infos(term, trunc, agents)
        else:
            infos = agent_infos(core, self.infos, trunc, agents)
        if term or trunc:
            self.agents = []
            terms, truncs = dict.fromkeys(agents, term), dict.fromkeys(agents, trunc)
        else:
            terms, truncs = self._running.copy(), self._running.copy()
        if self._view is not None:
            self._view.record(core)
        return obs, rewards, terms, truncs, infos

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
        self.agents, self._closed = [], True


def parallel_env(**kwargs: Any) -> LeaderFollowerParallelEnv:
    """The parallel environment (PettingZoo module convention)."""
    return LeaderFollowerParallelEnv(**kwargs)


class _CheckedAEC(parallel_to_aec_wrapper):
    """PettingZoo's AEC view of the parallel env, validating each action at the step of the agent that acts.

    The plain conversion buffers actions until the last agent of a cycle and steps the
    parallel env then, so a bad leader action would surface only at a follower's step.
    An agent whose episode has ended is stepped with ``None`` (PettingZoo's convention); an
    action for it raises ``RuntimeError`` instead of the conversion's bare ``AssertionError``.
    """

    def step(self, action: Any) -> None:  # noqa: D102
        agent = self.agent_selection
        if not (self.terminations.get(agent) or self.truncations.get(agent)):
            check_action(action, (2,), agent)
        elif action is not None:
            raise RuntimeError(f"step() called with an action for {agent}, whose episode has ended; step it with "
                               f"None (PettingZoo's AEC convention) or call reset()")
        super().step(action)


class _OrderEnforcing(OrderEnforcingWrapper):
    """PettingZoo's order enforcement, raising ``RuntimeError`` (as the parallel env does), not asserting or warning.

    Stepping before `reset`, or once every agent is done, raises ``RuntimeError``.
    """

    def step(self, action: Any) -> None:  # noqa: D102
        if not self._has_reset:
            raise RuntimeError("step() called before reset(); call reset() first")
        if not self.agents:
            raise RuntimeError("step() called on a finished episode; call reset() first")
        super().step(action)

    def observe(self, agent: str) -> Any:  # noqa: D102
        if not self._has_reset:
            raise RuntimeError("observe() called before reset(); call reset() first")
        return super().observe(agent)


def raw_env(**kwargs: Any) -> Any:
    """The AEC view of the parallel environment (actions validated at the acting agent's step)."""
    return _OrderEnforcing(_CheckedAEC(LeaderFollowerParallelEnv(**kwargs)))


env = raw_env
