"""A trained stable-baselines3 model behind the [`Controller`][controllers.base.Controller] Protocol.

One ``predict`` call serves every learning robot of every episode.  Observation normalization
(SB3 ``VecNormalize`` statistics saved with the model) is applied exactly as in training, with
frozen statistics.  Robots the model does not drive are driven by the controller named in its
metadata; a residual model adds its correction to its base controller's action (both are built by the
caller, [`agents.loading.load_policy`][], and handed in as objects).  The model's
observation and action mapping are its run's [`Interface`][envs.interface.Interface] (recorded in
meta.json), applied by the same [`AgentInterface`][envs.interface.AgentInterface] as in training.  A recurrent
model (RecurrentPPO) keeps its LSTM state per episode, restarted by [`SB3Policy.reset`][].

Speed: the actors [`agents.inference`][] knows (PPO, A2C, SAC, TQC, TD3 MLPs) are computed with numpy
float32 instead of ``model.predict`` (equal to float32 round-off, 10–40× cheaper a call), and the frozen
normalization is applied with the ``VecNormalize``'s own arithmetic without its per-call deep copy (bit for
bit).  Other models (recurrent ones, other layers, test doubles) go through ``predict`` as before.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from agents.inference import NumpyActor, numpy_actor, threads_for, torch_threads
from agents.residual import residual_action, set_command
from agents.vec_env import check_residual_level, controlled_robots
from controllers.base import ControlContext, Controller, observation_for
from envs.interface import AgentInterface, Interface
from envs.tasks import get_task


class SB3Policy:
    """Controller adapter of an SB3 model (see the module docstring).

    Args:
        name: the policy's name in the registry.
        model: a loaded SB3 algorithm (PPO, SAC, TD3).
        normalizer: the SB3 ``VecNormalize`` the model was trained with (its ``normalize_obs``
            applies the statistics without updating them), or None.
        agent: ``leader``, ``follower`` or ``shared`` (which robots the model drives).
        driver: the controller of the other robots (or None); base: a residual's base controller (or None),
            both built for ``context``;
        residual_scale: β of the residual; context: control period and torque limit.
        interface: the observation and action options the model was trained with.
        task: ``wheel_speed`` or ``formation``, the task it was trained for (a formation model is given
            the formation task's whole observation, and passes its drivers what each observes).
        residual_level: ``torque`` or ``command`` ([`agents.residual`][]).
    """

    uses_ground_truth = False
    fingerprint = ""
    """sha256 prefix of the model's and normalizer's bytes (set by [`agents.loading.load_policy`][])."""

    def __init__(self, name: str, model: Any, normalizer: Any, agent: str, driver: Controller | None,
                 base: Controller | None, residual_scale: float,
                 context: ControlContext | None = None, interface: Interface | None = None,
                 task: str = "wheel_speed", residual_level: str = "torque") -> None:
        self.name = name
        self.task = task
        self.observes_task = bool(get_task(task).obs_fields)
        """Given the task's whole observation ([`controllers.base.observation_for`][]): the formation task's."""
        self.model = model
        self.normalizer = normalizer
        self.agent = agent
        context = context if context is not None else ControlContext()
        self.driver = driver
        self.base = base
        self.residual_scale = residual_scale
        self.residual_level = residual_level
        self.context = context
        self.interface = interface if interface is not None else Interface()
        self.io: AgentInterface | None = None
        self.recurrent = bool(getattr(model, "recurrent", False)) or type(model).__name__ == "RecurrentPPO"
        self.actor: NumpyActor | None = None if self.recurrent else numpy_actor(model)
        """The numpy computation of ``model.predict(obs, deterministic=True)`` (None: ``predict`` is called)."""
        self._lstm: Any = None
        self._restart: np.ndarray | None = None
        self.estimate: np.ndarray | None = None

    def reset(self, indices: Any = None) -> None:
        """Restart episodes ``indices`` (None: all): driver, base, interface state and LSTM state."""
        for c in (self.driver, self.base):
            if c is not None:
                c.reset(indices)
        if indices is None:
            self.io, self._lstm, self._restart = None, None, None
        else:
            rows = np.asarray(indices, dtype=np.int64).reshape(-1)
            self._restart = rows if self._restart is None else np.union1d(self._restart, rows)
        self.estimate = None

    def _features(self, obs: np.ndarray, robots: list[int]) -> tuple[np.ndarray, np.ndarray]:
        """The interface features (B, N, F) of ``obs`` and the episodes that start at this step."""
        B, n = obs.shape[:2]
        if self.io is None or self.io.previous.shape[:2] != (B, n):
            self.io = AgentInterface(self.interface, B, n, self.context.control_dt, self.context.torque_limit,
                                     self.context.nominal, task=self.task)
            self._restart, self._lstm = np.arange(B), None
        starts = self._restart if self._restart is not None else np.zeros(0, dtype=np.int64)
        self._restart = None
        return self.io.observe(obs, starts), starts

    def normalize(self, rows: np.ndarray) -> np.ndarray:
        """VecNormalize's observation transform with the frozen training statistics, as float32 (rows, F).

        ``clip((x − mean) / sqrt(var + ε), ±clip_obs)`` in float64, SB3's own expression, read from the
        normalizer at every call; a normalizer of another shape (dict observations) is asked itself.
        """
        vn = self.normalizer
        # VecNormalize(norm_obs=False) normalizes only rewards and has no obs_rms: asked for one, a VecNormalize
        # without an env below it recursed in VecEnvWrapper.__getattr__ and every episode failed at its first step
        if vn is None or getattr(vn, "__dict__", {}).get("norm_obs") is False:
            return np.asarray(rows, dtype=np.float32)
        rms: Any = getattr(vn, "obs_rms", None)
        if not getattr(vn, "norm_obs", False) or not isinstance(getattr(rms, "mean", None), np.ndarray):
            return np.asarray(vn.normalize_obs(rows), dtype=np.float32)
        scaled = (rows - rms.mean) / np.sqrt(rms.var + vn.epsilon)
        # np.clip's bits through two ufuncs (np.clip's Python wrapper costs more than the arithmetic here)
        return np.minimum(np.maximum(scaled, -vn.clip_obs, out=scaled), vn.clip_obs, out=scaled).astype(np.float32)

    def predict(self, flat: np.ndarray) -> np.ndarray:
        """Deterministic actions (rows, 2) of normalized observations ``flat`` (rows, F) float32 (not recurrent)."""
        if self.actor is not None:
            return self.actor(flat)
        with torch_threads(threads_for(len(flat))):
            action, _ = self.model.predict(flat, deterministic=True)
        return np.asarray(action)

    def act(self, obs: np.ndarray, truth: np.ndarray | None = None) -> np.ndarray:
        """Normalized actions ``(B, n, 2)`` for observations ``(B, n, 8)``."""
        # The driver and the base see the observation as given (a base under the formation law gets the law's
        # float64 references: a zero residual is then its base bit for bit); the network sees it as float32.
        given = np.asarray(obs)
        obs = np.asarray(given, dtype=np.float32)  # no copy when the core's float32 observation comes in
        B, n = obs.shape[:2]
        robots = controlled_robots(self.agent, n)
        # every robot learning (the shipped wheel-speed models): slices are views, no index copies
        sel: list[int] | slice = slice(None) if len(robots) == n else robots
        full: np.ndarray | None = None
        if self.driver is not None and len(robots) < n:
            full = np.asarray(self.driver.act(observation_for(self.driver, given)), dtype=float).copy()
        features, starts = self._features(obs, robots)
        rows = features[:, sel]
        base = None
        command = check_residual_level(self.residual_level, self.base, robots)
        if self.base is not None and not command:
            base = np.asarray(self.base.act(observation_for(self.base, given)), dtype=float)
            rows = np.concatenate([rows, base[:, sel].astype(np.float32)], axis=-1)
            self.estimate = getattr(self.base, "estimate", None)
        flat = self.normalize(rows.reshape(B * len(robots), -1))
        if self.recurrent:
            first = np.zeros((B, len(robots)), dtype=bool)
            first[starts] = True
            with torch_threads(threads_for(len(flat))):
                action, self._lstm = self.model.predict(flat, state=self._lstm, episode_start=first.reshape(-1),
                                                        deterministic=True)
        else:
            action = self.predict(flat)
        assert self.io is not None
        action = self.io.command(np.asarray(action, dtype=float).reshape(B, len(robots), 2), sel)
        if command:
            assert self.base is not None
            set_command(self.base, robots, n, action, self.residual_scale)
            action = np.asarray(self.base.act(observation_for(self.base, given)), dtype=float)[:, sel]
            self.estimate = getattr(self.base, "estimate", None)
        elif base is not None:
            action = residual_action(base[:, sel], action, self.residual_scale)
        if full is None and isinstance(sel, slice):
            return np.array(action, dtype=float)  # a fresh array: the caller may keep it
        full = np.zeros((B, n, 2)) if full is None else full
        full[:, sel] = action
        return full
