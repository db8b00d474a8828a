"""A trained stable-baselines3 model behind the :class:`~controllers.base.Controller` Protocol.

One ``predict`` call serves every learning robot of every episode.  Observation normalization
(SB3 ``VecNormalize`` statistics saved with the model) is applied exactly as in training, with
frozen statistics.  Robots the model does not drive are driven by the controller named in its
metadata; a residual model adds its correction to its base controller's action.  The model's
observation and action mapping are its run's :class:`~envs.interface.Interface` (recorded in
meta.json), applied by the same :class:`~envs.interface.AgentInterface` as in training.  A recurrent
model (RecurrentPPO) keeps its LSTM state per episode, restarted by :meth:`SB3Policy.reset`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

import controllers
from agents.residual import residual_action, set_command
from agents.vec_env import check_residual_level, controlled_robots
from controllers.base import ControlContext, Controller, observation_for
from envs.interface import AgentInterface, Interface


class SB3Policy:
    """Controller adapter of an SB3 model (see the module docstring).

    Args:
        name: the policy's name in the registry.
        model: a loaded SB3 algorithm (PPO, SAC, TD3).
        normalizer: the SB3 ``VecNormalize`` the model was trained with (its ``normalize_obs``
            applies the statistics without updating them), or None.
        agent: ``leader``, ``follower`` or ``shared`` (which robots the model drives).
        driver: controller of the other robots; residual: base controller (or None);
        residual_scale: β of the residual; context: control period and torque limit.
        interface: the observation and action options the model was trained with.
        task: ``wheel_speed`` or ``formation``, the task it was trained for (a formation model is given
            the formation task's whole observation, and passes its drivers what each observes).
        residual_level: ``torque`` or ``command`` (:mod:`agents.residual`).
    """

    uses_ground_truth = False
    fingerprint = ""
    """sha256 prefix of the model's and normalizer's bytes (set by :func:`agents.loading.load_policy`)."""

    def __init__(self, name: str, model: Any, normalizer: Any, agent: str, driver: str | None, residual: str | None,
                 residual_scale: float,
                 context: ControlContext | None = None, interface: Interface | None = None,
                 task: str = "wheel_speed", residual_level: str = "torque") -> None:
        self.name = name
        self.task = task
        self.observes_formation = task == "formation"
        self.model = model
        self.normalizer = normalizer
        self.agent = agent
        context = context if context is not None else ControlContext()
        self.driver: Controller | None = controllers.make(driver, context) if driver else None
        self.base: Controller | None = controllers.make(residual, context) if residual else None
        self.residual_scale = residual_scale
        self.residual_level = residual_level
        self.context = context
        self.interface = interface if interface is not None else Interface()
        self.io: AgentInterface | None = None
        self.recurrent = type(model).__name__ == "RecurrentPPO"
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
                                     self.context.nominal)
            self._restart, self._lstm = np.arange(B), None
        starts = self._restart if self._restart is not None else np.zeros(0, dtype=np.int64)
        self._restart = None
        return self.io.observe(obs, starts), starts

    def normalize(self, rows: np.ndarray) -> np.ndarray:
        """VecNormalize's observation transform with the frozen training statistics, as float32."""
        out = rows if self.normalizer is None else self.normalizer.normalize_obs(rows)
        return np.asarray(out, dtype=np.float32)

    def act(self, obs: np.ndarray, truth: np.ndarray | None = None) -> np.ndarray:
        """Normalized actions ``(B, n, 2)`` for observations ``(B, n, 8)``."""
        # The driver and the base see the observation as given (a base under the formation law gets the law's
        # float64 references: a zero residual is then its base bit for bit); the network sees it as float32.
        given = np.asarray(obs)
        obs = np.asarray(given, dtype=np.float32)  # no copy when the core's float32 observation comes in
        B, n = obs.shape[:2]
        robots = controlled_robots(self.agent, n)
        full = np.zeros((B, n, 2))
        if self.driver is not None and len(robots) < n:
            full = np.asarray(self.driver.act(observation_for(self.driver, given)), dtype=float).copy()
        features, starts = self._features(obs, robots)
        rows = features[:, robots]
        base = None
        command = check_residual_level(self.residual_level, self.base, robots)
        if self.base is not None and not command:
            base = np.asarray(self.base.act(observation_for(self.base, given)), dtype=float)
            rows = np.concatenate([rows, base[:, robots].astype(np.float32)], axis=-1)
            self.estimate = getattr(self.base, "estimate", None)
        flat = self.normalize(rows.reshape(B * len(robots), -1))
        if self.recurrent:
            first = np.zeros((B, len(robots)), dtype=bool)
            first[starts] = True
            action, self._lstm = self.model.predict(flat, state=self._lstm, episode_start=first.reshape(-1),
                                                    deterministic=True)
        else:
            action, _ = self.model.predict(flat, deterministic=True)
        assert self.io is not None
        action = self.io.command(np.asarray(action, dtype=float).reshape(B, len(robots), 2), robots)
        if command:
            assert self.base is not None
            set_command(self.base, robots, n, action, self.residual_scale)
            full[:, robots] = np.asarray(self.base.act(observation_for(self.base, given)), dtype=float)[:, robots]
            self.estimate = getattr(self.base, "estimate", None)
        elif base is not None:
            full[:, robots] = residual_action(base[:, robots], action, self.residual_scale)
        else:
            full[:, robots] = action
        return full
