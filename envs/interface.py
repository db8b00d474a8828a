"""What a learning agent observes, how its action becomes a torque, and what it is rewarded: one options object.

[`Interface`][] names the choices; [`AgentInterface`][] applies them to batched arrays
``(B, N, ...)`` of the core (a single env is a batch of one).  Every view (PettingZoo, Gymnasium,
the batched vector env, the SB3 VecEnvs) and the evaluation adapter of trained models call the same
[`AgentInterface`][], so a policy is scored exactly as it was trained.  The default,
``Interface()``, is the first round's design bit for bit: the 8 raw observations, normalized
torques, and the kernel's quadratic reward.

Observation (``observation``):

* ``raw``: the core's 8 fields (ω, ω_ref, ω̇_ref, last action), see [`envs.leader_follower`][];
* ``tracking``: raw + the measured tracking error e = ω_ref − ω [rad/s] (2), its leaky clipped
  integral z ← clip(z·(1 − dt/T_z) + dt·e, ±z_max) [rad] (2), the errors of the ``history`` previous
  steps (2·history) and the policy's previous command c (2): 14 + 2·history fields.  With ``lumped``,
  2 more: the one-step measured lumped uncertainty β_k = ((ω_k − ω_{k−1})/dt − An τ_{k−1}) / a_max, from
  the measured speeds and the torque applied over the last step (the raw observation's last action ×
  τ_max) through the nominal input matrix An: what a disturbance observer reads, unfiltered.  Without
  noise or delay it is the true mean lumped uncertainty of the step (``truth[..., TRUTH.lumped]``) / a_max;
  a memoryless policy given only the error history would have to form that difference itself, with
  weights of order 1/dt on nearly equal inputs.  The integral
  gives a memoryless policy what PID's I-term gives PID (steady bias is the plateau of plain RL);
  the history gives it the error's rate without differentiating noise.  In the formation task
  ``tracking`` also gives each robot its slot error and its slot's velocity in its own frame
  ([`follower_frame`][], 4 fields, zeros for the leader), after the formation fields.
* ``privileged`` (``tracking``, wheel-speed task): [`PRIVILEGED`][] more fields, last, of the ground truth
  ([`privileged_features`][]) for an *asymmetric critic* ([`agents.asymmetric`][]): the value function
  reads them, the actor's input masks them to zero, so the policy stays a fair contestant that acts on
  measurements only.  They are filled only where the core's truth is at hand (the training VecEnv and the
  env views, through [`AgentInterface.set_truth`][]); an evaluation of a trained model leaves them zero,
  which the masked actor cannot tell apart from any other value.

Action (``action``, then ``incremental``):

* ``torque``: the policy's u ∈ [−1, 1]² is the normalized torque (model-free);
* ``accel``: u is a wheel acceleration u·a_max [rad/s²] mapped to torque through the nominal
  decoupling τ = An⁻¹ v (Table 1's nominal parameters; cond(An) ≈ 24, so equal torques on both
  wheels and opposite ones move the wheels 24× differently, and the policy would otherwise have to
  learn that matrix). Such policies use a model: the tables label them "RL + nominal model".
* ``incremental``: the command is c ← clip(c + δ·u, −1, 1) (an integrator in the loop, so holding
  a bias costs the policy nothing), with c what ``action`` maps.

Reward (``reward``), with e the *true* tracking error and a the applied normalized action:

* ``quadratic``: −‖e‖² − c_u‖a‖² (the kernel's, the first round's);
* ``log``: −log(1 + ‖e‖²/σ²) − c_u‖a‖².  It is steep where errors are small (|e| ≈ σ): with
  ``VecNormalize`` on a quadratic reward, the 0.01 rad/s regime a controller must reach is
  numerically flat.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from envs.dynamics import input_matrix
from envs.fields import CONFIG, OBS, TRUTH
from envs.params import PlantParams
from envs.reference_kinds import short_repr
from envs.tasks import Task, get_task, task_names
from envs.tasks.formation import FORMATION_SIGMA, follower_frame

__all__ = ["ACTIONS", "FORMATION_SIGMA", "OBSERVATIONS", "PRIVILEGED", "REWARDS", "AgentInterface", "CoreInterface",
           "Interface", "core_reward", "follower_frame", "privileged_features", "reward"]

OBSERVATIONS = ("raw", "tracking")
ACTIONS = ("torque", "accel")
REWARDS = ("quadratic", "log")
#: Fields of the ``privileged`` observation per robot: the true lumped uncertainty and disturbance / a_max (2 + 2),
#: the true tracking error [rad/s] (2), log(p / p_nominal) of M, d, R, L, J (5), the sensor noise [rad/s], the
#: measurement delay [steps] and log(τ_max / 0.05 N·m) (3).
PRIVILEGED = 14


@dataclasses.dataclass(frozen=True)
class Interface:
    """The observation, action and reward options of a learning agent (module docstring)."""

    observation: str = "raw"
    """``raw`` (8 fields) or ``tracking`` (14 + 2·history fields)."""
    action: str = "torque"
    """``torque`` (model-free) or ``accel`` (through the nominal An⁻¹)."""
    incremental: bool = False
    """The policy commands the change of its command (an integrator in the loop)."""
    reward: str = "quadratic"
    """``quadratic`` or ``log``."""
    sigma: float = 0.05
    """σ of the log reward [rad/s]: the error scale where the reward is steepest."""
    history: int = 3
    """Previous errors in the tracking observation (0.03 s at 100 Hz)."""
    integral_time: float = 2.0
    """T_z, leak time constant of the error integral [s] (long against the 0.5 s tracking horizon)."""
    integral_limit: float = 0.5
    """z_max, bound of the error integral [rad] (anti-windup: 0.25 rad/s of bias for 2 s)."""
    accel_scale: float = 50.0
    """a_max [rad/s²]: the common-mode acceleration the 0.05 N·m limit gives the nominal plant (50.5)."""
    increment: float = 0.05
    """δ, the largest change of the command per control step (20 steps from 0 to full)."""
    lumped: bool = False
    """``tracking`` only: add the one-step measured lumped uncertainty β_k / a_max (2 fields; module docstring)."""
    privileged: bool = False
    """``tracking`` only: add [`PRIVILEGED`][] ground-truth fields for an asymmetric critic (module docstring)."""

    def __post_init__(self) -> None:
        for key, choices in (("observation", OBSERVATIONS), ("action", ACTIONS), ("reward", REWARDS)):
            if getattr(self, key) not in choices:
                raise ValueError(f"interface {key} must be one of {', '.join(choices)}, got {getattr(self, key)!r}")
        for key in ("incremental", "lumped", "privileged"):
            if not isinstance(getattr(self, key), bool):
                raise ValueError(f"interface {key} must be true or false, got {short_repr(getattr(self, key))}")
        if self.lumped and self.observation != "tracking":
            raise ValueError("interface lumped needs observation: tracking (it is one of the tracking fields)")
        if self.privileged and self.observation != "tracking":
            raise ValueError("interface privileged needs observation: tracking (it is one of the tracking fields)")
        if isinstance(self.history, bool) or not isinstance(self.history, int) or not 0 <= self.history <= 100:
            raise ValueError(f"interface history must be an integer in [0, 100], got {self.history!r}")
        for key in ("sigma", "integral_time", "integral_limit", "accel_scale", "increment"):
            value = getattr(self, key)
            try:  # math.isfinite of an integer past 1e308 overflows
                ok = not isinstance(value, bool) and isinstance(value, int | float) and math.isfinite(value) \
                    and value > 0
            except OverflowError:
                ok = False
            if not ok:
                raise ValueError(f"interface {key} must be a positive number, got {short_repr(value)}")

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any] | Interface | None) -> Interface:
        """An interface from a dict (unknown keys refused by name), an Interface, or None (the default)."""
        if data is None:
            return cls()
        if isinstance(data, Interface):
            return data
        if not isinstance(data, Mapping):
            raise ValueError(f"interface must be a mapping of options, got {type(data).__name__}")
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown interface option {unknown[0]!r}; known: {', '.join(sorted(known))}")
        return cls(**dict(data))

    def as_dict(self) -> dict[str, Any]:
        """The options as a plain dict (recorded in meta.json)."""
        return dataclasses.asdict(self)

    @property
    def is_default(self) -> bool:
        """True for the first round's design (raw, torque, quadratic): the views' fast path."""
        return self.observation == "raw" and self.action == "torque" and not self.incremental \
            and self.reward == "quadratic"

    @property
    def uses_model(self) -> bool:
        """True when actions go through the nominal model (label: "RL + nominal model")."""
        return self.action == "accel"

    def obs_dim(self, task: str = "wheel_speed") -> int:
        """Observation fields per robot (the task's follow: formation adds 9, and 4 more in ``tracking``)."""
        t = get_task(task)
        if self.privileged and t.obs_fields:
            raise ValueError(f"interface privileged is for the wheel-speed task, not {task!r}")
        extra = len(t.obs_fields) + (t.tracking_fields if self.observation == "tracking" else 0)
        return extra + (OBS.size if self.observation == "raw" else
                        OBS.size + 6 + 2 * self.history + 2 * self.lumped + PRIVILEGED * self.privileged)

    def privileged_columns(self, task: str = "wheel_speed") -> tuple[int, int]:
        """(start, stop) of the ``privileged`` fields in the observation (an empty range without them)."""
        stop = self.obs_dim(task)
        return (stop - PRIVILEGED, stop) if self.privileged else (stop, stop)


class AgentInterface:
    """The stateful application of an [`Interface`][] to B episodes of N robots.

    Args:
        interface: the options.
        num_envs, num_robots: B and N.
        control_dt: the control period [s] (the integral's step).
        torque_limit: τ_max [N·m] of the normalized torque, one for all episodes or (B,) (``limit``).
        nominal: the nominal plant of the ``accel`` mapping (Table 1's nominal column by default).
        task: the task whose fields follow the 8 wheel fields of the observations ([`envs.tasks`][]); None:
            the registered task with as many fields as the observation has beyond the 8 (the formation task's 9).

    Call [`observe`][] exactly once per observation of the core (``restart`` marks the
    episodes that just started), [`command`][] once per step with the policy's output.
    """

    def __init__(self, interface: Interface, num_envs: int, num_robots: int, control_dt: float,
                 torque_limit: float | np.ndarray, nominal: PlantParams | None = None,
                 task: str | None = None) -> None:
        self.interface = interface
        self.task: Task | None = None if task is None else get_task(task)
        self.dt = float(control_dt)
        nominal = nominal if nominal is not None else PlantParams.paper_nominal()
        An = self.An = input_matrix(nominal)
        # torque per unit command [N·m]: τ = An⁻¹ (a_max c); normalized: a = τ / τ_max
        self.gain = np.linalg.inv(An) * interface.accel_scale if interface.action == "accel" else None
        self.limit = np.broadcast_to(np.asarray(torque_limit, dtype=float), (num_envs,)).copy()
        shape = (num_envs, num_robots, 2)
        self.integral = np.zeros(shape)
        self.errors = np.zeros((num_envs, num_robots, interface.history + 1, 2))
        """The current error (index 0) and the ``history`` previous ones [rad/s]."""
        self.previous = np.zeros(shape)
        """The policy's last command c (in its own units)."""
        self.omega = np.zeros(shape)
        """The last measured wheel speeds [rad/s] (``lumped``)."""
        self.lumped = np.zeros(shape)
        """The one-step measured lumped uncertainty / a_max of the last step (``lumped``; 0 at an episode's start)."""
        self.truth_features = np.zeros((num_envs, num_robots, PRIVILEGED if interface.privileged else 0))
        self.nominal_params = nominal.as_array()
        """(M, d, R, L, J) of the nominal plant: the ``privileged`` parameter ratios' denominators."""
        """The ``privileged`` fields (zero unless [`set_truth`][] is called: what an evaluation's actor gets)."""
        self.decay = 1.0 - self.dt / interface.integral_time

    def features(self, obs: np.ndarray) -> np.ndarray:
        """The agent's observation ``(B, N, obs_dim)`` float32 of the core's observation, state as is.

        ``obs`` is the core's [`observation`][envs.core.LeaderFollowerCore.observation]: the 8 wheel fields, and
        the task's fields after them (the formation task's 9), which come last in the features too, followed
        by the task's ``tracking`` features
        ([`envs.tasks.Task.tracking_features`][envs.tasks.base.Task.tracking_features]).
        """
        if self.interface.observation == "raw":
            return np.asarray(obs, dtype=np.float32)
        B, N = obs.shape[:2]
        parts = [np.asarray(obs[..., :OBS.size], dtype=float), self.errors[:, :, 0], self.integral,
                 self.errors[:, :, 1:].reshape(B, N, -1), self.previous]
        if self.interface.lumped:
            parts.append(self.lumped)
        if self.interface.privileged:
            if obs.shape[-1] > OBS.size:
                raise ValueError("interface privileged is for the wheel-speed task (its observation has 8 fields)")
            parts.append(self.truth_features)
        if obs.shape[-1] > OBS.size:  # the task's fields, then its features (formation: the follower frame)
            fields = np.asarray(obs[..., OBS.size:], dtype=float)
            parts += [fields, *self._task_of(obs).tracking_features(fields)]
        return np.concatenate(parts, axis=-1).astype(np.float32)

    def _task_of(self, obs: np.ndarray) -> Task:
        if self.task is not None:
            return self.task
        width = obs.shape[-1] - OBS.size
        for name in task_names():
            if len(get_task(name).obs_fields) == width:
                return get_task(name)
        raise ValueError(f"observations of {obs.shape[-1]} fields match no task's; give the interface its task")

    def set_truth(self, truth: np.ndarray, config: np.ndarray) -> None:
        """Fill the ``privileged`` fields from the core's ``truth`` (B, N, 20) and ``config`` (B, 5) (no-op without)."""
        if self.interface.privileged:
            self.truth_features[...] = privileged_features(truth, config, self.interface.accel_scale,
                                                           self.nominal_params)

    def observe(self, obs: np.ndarray, restart: np.ndarray | None = None) -> np.ndarray:
        """Advance the state by one step with ``obs`` (B, N, 8) and return [`features`][].

        Episodes in ``restart`` (indices; None for none) start over instead ([`restart`][]).
        Call it once per core observation, before [`command`][] of that step.
        """
        if self.interface.observation == "tracking":
            e = _error(obs)
            self.integral = np.clip(self.integral * self.decay + self.dt * e,
                                    -self.interface.integral_limit, self.interface.integral_limit)
            self.errors[:, :, 1:] = self.errors[:, :, :-1].copy()
            self.errors[:, :, 0] = e
            if self.interface.lumped:
                omega = np.asarray(obs[..., OBS.omega], dtype=float)
                tau = np.asarray(obs[..., OBS.last_action], dtype=float) * self.limit[:, None, None]
                self.lumped = ((omega - self.omega) / self.dt - tau @ self.An.T) / self.interface.accel_scale
                self.omega = omega
        if restart is not None and len(restart):
            self.restart(restart, obs)
        return self.features(obs)

    def restart(self, rows: np.ndarray, obs: np.ndarray) -> None:
        """Start episodes ``rows`` over at their first observation ``obs`` (B, N, 8), leaving the others as they are.

        Integral, command and measured lumped uncertainty become zero, every history slot the current error.
        """
        rows = np.asarray(rows)
        self.errors[rows] = _error(obs[rows])[:, :, None, :]
        self.integral[rows] = 0.0
        self.previous[rows] = 0.0
        self.omega[rows] = obs[rows][..., OBS.omega]
        self.lumped[rows] = 0.0

    def command(self, u: np.ndarray, rows: np.ndarray | slice | list[int] = slice(None)) -> np.ndarray:
        """Normalized torques (…, 2) for the policy outputs ``u`` of robots ``rows`` (updates the command).

        ``u`` has the shape of ``self.previous[:, rows]``; it is clipped to [−1, 1] first.
        """
        u = np.clip(np.asarray(u, dtype=float), -1.0, 1.0)
        if self.interface.incremental:
            c = np.clip(self.previous[:, rows] + self.interface.increment * u, -1.0, 1.0)
        else:
            c = u
        self.previous[:, rows] = c
        return self.to_torque(c)

    def to_torque(self, c: np.ndarray) -> np.ndarray:
        """Normalized torques of commands ``c`` (B, k, 2): c itself (``torque``) or clip(An⁻¹ a_max c / τ_max, ±1)."""
        if self.gain is None:
            return np.asarray(c, dtype=float)
        return np.clip((np.asarray(c, dtype=float) @ self.gain.T) / self.limit[:, None, None], -1.0, 1.0)


def privileged_features(truth: np.ndarray, config: np.ndarray, accel_scale: float,
                        nominal: np.ndarray | None = None) -> np.ndarray:
    """The [`PRIVILEGED`][] ground-truth fields (B, N, 14) of the core's ``truth`` (B, N, 20) and ``config`` (B, 5).

    In order: the true lumped uncertainty ξ and the disturbance d of the last step / a_max (2 + 2), the true
    tracking error target − ω [rad/s] (2), log(p / p_nominal) for M, d, R, L, J (5; ``nominal`` the nominal
    plant's [`as_array`][envs.params.PlantParams.as_array], Table 1's by default), the sensor noise [rad/s], the
    measurement delay [control steps] and log(τ_max / 0.05 N·m) (3, the episode's).
    """
    B, N = truth.shape[:2]
    params = truth[..., TRUTH.params]
    nominal = nominal if nominal is not None else PlantParams.paper_nominal().as_array()
    logs = np.log(np.maximum(params, 1e-300) / nominal)
    episode = np.stack([config[:, CONFIG.sensor_noise], config[:, CONFIG.measurement_delay],
                        np.log(config[:, CONFIG.torque_limit] / 0.05)], axis=-1)
    return np.concatenate([truth[..., TRUTH.lumped] / accel_scale, truth[..., TRUTH.disturbance] / accel_scale,
                           truth[..., TRUTH.target] - truth[..., TRUTH.omega], logs,
                           np.broadcast_to(episode[:, None, :], (B, N, 3))], axis=-1)


def _error(obs: np.ndarray) -> np.ndarray:
    """The measured tracking error ω_ref − ω (…, 2) [rad/s] of observations (…, 8)."""
    return np.asarray(obs[..., OBS.ref], dtype=float) - np.asarray(obs[..., OBS.omega], dtype=float)


class CoreInterface:
    """An [`AgentInterface`][] bound to a core: the calls the env views make with a non-default interface.

    ``start`` after ``core.reset`` (rows: the episodes that restarted), ``apply`` with the agents'
    outputs (B, N, 2) before ``core.advance()``, ``observe`` after it, ``reward`` for the step.
    """

    def __init__(self, interface: Interface, core: Any) -> None:
        self.interface = interface
        self.core = core
        self.io = AgentInterface(interface, core.num_envs, core.num_robots, core.control_dt,
                                 core.config[:, CONFIG.torque_limit], task=core.task)

    def start(self, rows: np.ndarray | None = None) -> np.ndarray:
        """Features (B, N, F) once episodes ``rows`` (None: all) were reset."""
        rows = np.arange(self.core.num_envs) if rows is None else np.asarray(rows)
        self.io.limit[rows] = self.core.config[rows, CONFIG.torque_limit]
        self.io.set_truth(self.core.truth, self.core.config)
        return self.io.observe(self.core.observation, rows)

    def restart(self, rows: np.ndarray) -> np.ndarray:
        """Features (B, N, F) once episodes ``rows`` were reset, the others' state not advanced (same-step reset)."""
        self.io.limit[rows] = self.core.config[rows, CONFIG.torque_limit]
        self.io.restart(rows, self.core.obs)
        self.io.set_truth(self.core.truth, self.core.config)
        return self.io.features(self.core.observation)

    def apply(self, u: np.ndarray) -> None:
        """Write the normalized torques of outputs ``u`` (B, N, 2) (finite, checked by the caller) into the core."""
        self.core.action[...] = self.io.command(u)

    def observe(self) -> np.ndarray:
        """Features (B, N, F) after a step."""
        self.io.set_truth(self.core.truth, self.core.config)
        return self.io.observe(self.core.observation)

    def reward(self) -> np.ndarray:
        """The step's reward (B, N) ([`core_reward`][])."""
        return core_reward(self.interface, self.core)


def core_reward(interface: Interface, core: Any) -> np.ndarray:
    """[`reward`][] of the step the core ([`LeaderFollowerCore`][envs.core.LeaderFollowerCore]) just took."""
    return reward(interface, core.reward, core.truth, core.action, core.effort_weight, core.task_truth, core.task)


def reward(interface: Interface, core_reward: np.ndarray, truth: np.ndarray, action: np.ndarray,
           effort_weight: float, task_truth: np.ndarray | None = None, task: str = "formation") -> np.ndarray:
    """Per-robot reward ``(B, N)``: the core's quadratic one, or the log shape on the true error.

    Args:
        interface: the options (``reward`` and ``sigma`` are read).
        core_reward: the kernel's −‖e‖² − c_u‖a‖² (B, N), returned as is for ``quadratic``.
        truth: the core's ground truth (B, N, 20) after the step (true speeds and targets).
        action: the applied normalized action (B, N, 2), clipped to [−1, 1] here as in the kernel.
        effort_weight: c_u.
        task_truth: the core's task truth (B, N, K), None for the wheel-speed task.
        task: the task it is of: its [`log_reward`][envs.tasks.base.Task.log_reward] puts its term in
            (the formation task's followers' log reward is on their slot error [m], −log(1 + ‖q_i − s_i‖²/σ_f²), σ_f =
            [`FORMATION_SIGMA`][]; their quadratic one, the core's, is already the formation reward).
    """
    if interface.reward == "quadratic":
        return core_reward
    e = truth[..., TRUTH.omega] - truth[..., TRUTH.target]
    scaled = np.sum(e * e, axis=-1) / interface.sigma**2
    if task_truth is not None:
        get_task(task).log_reward(scaled, task_truth)
    a = np.clip(action, -1.0, 1.0)
    return -np.log1p(scaled) - effort_weight * np.sum(a * a, axis=-1)

