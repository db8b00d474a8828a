"""The one interface every policy of this project implements, and what a controller is told.

Observations are the env's per-agent observations stacked over episodes and robots,
``obs`` shaped ``(B, n, 8)`` (fields in [`envs.kernel.OBS_FIELDS`][]), and actions are
normalized torques ``(B, n, 2)`` in [-1, 1].  The same object drives 1 or 10 000 episodes;
its internal state (integrators, observers, network weights) is allocated at the first
``act`` after ``reset()`` and cleared by it; ``reset(indices)`` clears the state of those
episodes alone (an episode of a batch that ended and restarted), so one object serves a
batch whose episodes end at different times.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np

from controllers.search_space import SearchSpace
from envs.dynamics import coriolis, input_matrix, model_coefficients
from envs.fields import OBS
from envs.params import PlantParams
from envs.tasks import get_task


@dataclasses.dataclass(frozen=True)
class ControlContext:
    """What a controller is told when built: the sampling, the actuator, the nominal plant."""

    control_dt: float = 0.01
    """Control period Δ [s] (zero-order hold)."""
    torque_limit: float = 0.05
    """Torque that action 1.0 commands [N·m]."""
    nominal: PlantParams = dataclasses.field(default_factory=PlantParams.paper_nominal)
    """The only plant parameters a controller may know (Table 1, nominal column)."""
    formation_offset: float = 0.1
    """Formation task: d [m], where a follower's reference point is ahead of its axle (its sensor's point)."""

    def __post_init__(self) -> None:
        if not self.control_dt > 0:
            raise ValueError(f"control_dt must be positive, got {self.control_dt}")
        if not self.torque_limit > 0:
            raise ValueError(f"torque_limit must be positive, got {self.torque_limit}")
        if not self.formation_offset > 0:
            raise ValueError(f"formation_offset must be positive, got {self.formation_offset}")

    @classmethod
    def from_scenario(cls, scenario: Any, nominal: PlantParams | None = None) -> ControlContext:
        """The context of a controller for ``scenario``: its control period, torque limit and its task's offset.

        The nominal plant is Table 1's unless given: a controller never sees the true parameters.
        """
        return cls(scenario.control_dt, scenario.torque_limit,
                   nominal if nominal is not None else PlantParams.paper_nominal(),
                   get_task(getattr(scenario, "task", "wheel_speed")).control_offset(scenario))


@runtime_checkable
class Controller(Protocol):
    """A policy: ``reset`` clears its state, ``act`` maps observations to normalized actions.

    ``uses_ground_truth`` is True only for the oracle, which reads ``truth``
    (``(B, n, 20)``, named in [`envs.fields.TRUTH`][]); every other policy ignores it.
    ``estimate`` is the lumped uncertainty ω̇ − An·τ [rad/s²] the controller assumed for its last
    action, ``(B, n, 2)``, or None when it forms no such estimate.  A policy with a true attribute
    ``observes_task`` (or its older name ``observes_formation``) is given the task's whole observation,
    the 8 wheel fields and the task's after them (``(B, n, 17)`` for the formation task,
    [`envs.core.LeaderFollowerCore.observation`][]); every other policy the 8 wheel fields.

    Evaluation holds every policy to these shapes: ``act`` returning anything but an array
    ``(B, n, 2)``, or an ``estimate`` other than None or ``(B, n, 2)``, fails the batch's episodes
    with that reason ([`evaluation.rollout.rollout`][]), and a plug-in doing so on its first
    observation is refused before anything is simulated ([`policies.checks.check_policies`][]).
    """

    name: str
    uses_ground_truth: bool
    estimate: np.ndarray | None

    def reset(self, indices: Sequence[int] | np.ndarray | None = None) -> None:
        """Clear the internal state of episodes ``indices`` of the batch (all of it if None)."""
        ...

    def act(self, obs: np.ndarray, truth: np.ndarray | None = None) -> np.ndarray:
        """Normalized actions ``(B, n, 2)`` for observations ``(B, n, 8)``."""
        ...


def observation_for(policy: Any, observation: np.ndarray) -> np.ndarray:
    """What ``policy`` is given of the core's observation: all of it if it observes the task, else the 8 fields."""
    if observation.shape[-1] == OBS.size or getattr(policy, "observes_task", False) \
            or getattr(policy, "observes_formation", False):
        return observation
    return observation[..., :OBS.size]


class NominalModel:
    """The nominal plant of docs/model.md §1 as a controller sees it (Table 1 nominal column).

    ``An`` (2, 2) and its inverse, and ``drift(ω)`` = b_n(ω) [rad/s²] on arrays ``(..., 2)``.
    """

    def __init__(self, params: PlantParams) -> None:
        self.params = params
        self.An = input_matrix(params)
        self.An_inv = np.linalg.inv(self.An)
        m1, m2, c, _, _ = model_coefficients(*(float(v) for v in params.as_array()))
        self._m1, self._m2, self._c = m1, m2, c

    def drift(self, omega: np.ndarray) -> np.ndarray:
        """b_n(ω), the nominal Coriolis drift of [`envs.dynamics.coriolis`][], shaped like ``omega``."""
        out = np.empty_like(omega)
        out[..., 0], out[..., 1] = coriolis(omega[..., 0], omega[..., 1], self._m1, self._m2, self._c)
        return out

    def torque(self, accel: np.ndarray) -> np.ndarray:
        """τ = An⁻¹ · accel, for desired wheel accelerations ``(..., 2)`` [rad/s²] → [N·m]."""
        return _apply(self.An_inv, accel)

    def accel(self, tau: np.ndarray) -> np.ndarray:
        """An · τ [rad/s²] for torques ``(..., 2)``."""
        return _apply(self.An, tau)


def _apply(M: np.ndarray, x: np.ndarray) -> np.ndarray:
    """M x for a 2×2 matrix on ``(..., 2)``, written elementwise.

    A batch then gives bit for bit the results of its episodes run alone (a batched matmul
    may reorder the floating-point sums).
    """
    out = np.empty(np.shape(x))
    out[..., 0] = M[0, 0] * x[..., 0] + M[0, 1] * x[..., 1]
    out[..., 1] = M[1, 0] * x[..., 0] + M[1, 1] * x[..., 1]
    return out


#: Information tiers: the law runs on the nominal model (with observers of a lumped disturbance over it),
#: identifies part of the plant online (adapted weights, an input gain), or reads the ground truth (the bound).
NOMINAL_MODEL, IDENTIFIED_ONLINE, GROUND_TRUTH = "nominal model", "identified online", "ground truth"
INFORMATION_TIERS = (NOMINAL_MODEL, IDENTIFIED_ONLINE, GROUND_TRUTH)


class ControllerBase:
    """Shared plumbing: the context, the nominal model, option checking, observation fields.

    Subclasses set ``name`` and ``defaults`` (option → default value) and implement
    ``_reset_state(shape)`` and ``_control(omega, ref, ref_dot, last_tau, truth) -> tau``.
    Options may be scalars or arrays broadcastable to ``(B, n, 2)`` (one gain set per
    episode, which the tuning script uses to try many gains in one batch).

    Per-episode reset (``reset(indices)``) is generic: at the next ``act`` a fresh instance
    acts on those episodes alone and its state replaces theirs.  The state is every array
    attribute whose first axis is the batch (and such arrays inside tuples and inside the
    objects named in ``_state_objects``); a subclass keeps its per-episode state there.
    """

    name = "base"
    uses_ground_truth = False
    information = NOMINAL_MODEL
    """What the law knows of the plant ([`INFORMATION_TIERS`][]), for the tables' information column."""
    search_space: SearchSpace = {}
    """The options the tuning protocol searches ([`agents.gain_tuning`][]) and their ranges; empty: not tuned."""
    tuning_margins: tuple[tuple[int, float], ...] = ()
    """Margins a tuned gain set must keep, as (steps of measurement delay, actuator gain factor) on the paper
    scenario: each run must not fail and must track at least as well as untuned nominal FL (the protocol's
    admissibility; a design requirement the validation IQM cannot see, as it trims the worst quarter)."""
    defaults: dict[str, Any] = {}
    fixed: dict[str, Any] = {}
    """An ablation's options held at these values (a different value is refused by name)."""
    gains_from = ""
    """An ablation: the policy whose tuned gains it runs with (the registry reads it)."""
    ablation = ""
    """An ablation: what it removes, for the tables' kind column."""
    _state_objects: tuple[str, ...] = ()
    _not_state = ("context", "model", "options", "_shape", "_pending")

    def __init__(self, context: ControlContext | None = None, **options: Any) -> None:
        for key, value in self.fixed.items():
            if key in options and not np.all(np.asarray(options[key], dtype=float) == value):
                raise ValueError(f"{self.name}: {key} is fixed at {value} (the ablation); use {self.gains_from} "
                                 f"to vary it")
        options = {**options, **self.fixed}
        unknown = sorted(set(options) - set(self.defaults))
        if unknown:
            raise ValueError(f"{self.name}: unknown option(s) {unknown}; options are {sorted(self.defaults)}")
        self.context = context if context is not None else ControlContext()
        self.model = NominalModel(self.context.nominal)
        self.options = {**self.defaults, **options}
        for key, value in self.options.items():
            arr = np.asarray(value, dtype=float)
            if np.any(np.isnan(arr)):
                raise ValueError(f"{self.name}: option {key} must be a number, got {value!r}")
        self.estimate: np.ndarray | None = None
        self._shape: tuple[int, ...] | None = None
        self._pending: np.ndarray | None = None

    @property
    def fingerprint(self) -> str:
        """Short hash of the name and every option: results made with other gains are told apart."""
        import hashlib
        import json

        options = {k: np.asarray(v, dtype=float).tolist() for k, v in sorted(self.options.items())}
        text = json.dumps({"name": self.name, "options": options}, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def opt(self, key: str) -> Any:
        """An option as a float or a float array."""
        value = self.options[key]
        return float(value) if np.ndim(value) == 0 else np.asarray(value, dtype=float)

    def reset(self, indices: Sequence[int] | np.ndarray | None = None) -> None:
        """Clear the state of episodes ``indices`` (all if None: it is re-created at the next ``act``)."""
        if indices is None or self._shape is None:
            self._shape = None
            self.estimate = None
            self._pending = None
            return
        idx = np.unique(np.asarray(indices, dtype=np.int64))
        if idx.size and (idx[0] < 0 or idx[-1] >= self._shape[0]):
            raise ValueError(f"{self.name}: reset indices {idx.tolist()} outside the batch of {self._shape[0]}")
        self._pending = idx if self._pending is None else np.union1d(self._pending, idx)

    def act(self, obs: np.ndarray, truth: np.ndarray | None = None) -> np.ndarray:
        """Normalized actions ``(B, n, 2)`` for observations ``(B, n, 8)``."""
        obs = np.asarray(obs, dtype=np.float64)
        if obs.ndim != 3 or obs.shape[-1] != OBS.size:
            raise ValueError(f"{self.name}: observations must be shaped (B, n, {OBS.size}), got {obs.shape}")
        if self._shape != obs.shape[:2]:
            if self._shape is not None:
                raise ValueError(f"{self.name}: observation batch changed from {self._shape} to {obs.shape[:2]} "
                                 f"without reset()")
            self._shape = obs.shape[:2]
            self._reset_state(obs.shape[:2])
        limit = self.context.torque_limit
        tau = self._control(obs[..., OBS.omega], obs[..., OBS.ref], obs[..., OBS.ref_dot],
                            obs[..., OBS.last_action] * limit, truth)
        action = np.clip(tau / limit, -1.0, 1.0)
        if self._pending is not None and self._pending.size:
            action[self._pending] = self._restart(self._pending, obs, truth)
        self._pending = None
        return action

    def _restart(self, idx: np.ndarray, obs: np.ndarray, truth: np.ndarray | None) -> np.ndarray:
        """Act for episodes ``idx`` as a fresh controller would, and take its state for those rows."""
        B = obs.shape[0]
        options = {k: (np.asarray(v)[idx] if np.ndim(v) and np.shape(v)[0] == B else v)
                   for k, v in self.options.items()}
        fresh = type(self)(self.context, **options)
        action = fresh.act(obs[idx], None if truth is None else truth[idx])
        _splice(self, fresh, idx, B, self._not_state, self._state_objects)
        return action

    def _reset_state(self, shape: tuple[int, ...]) -> None:
        """Allocate internal state for ``shape`` = (B, n)."""

    def _control(self, omega: np.ndarray, ref: np.ndarray, ref_dot: np.ndarray, last_tau: np.ndarray,
                 truth: np.ndarray | None) -> np.ndarray:
        """Torques [N·m] ``(B, n, 2)``: measured ω, reference r and ṙ, last applied torque."""
        raise NotImplementedError


def _splice(target: Any, source: Any, idx: np.ndarray, B: int, skip: tuple[str, ...],
            objects: tuple[str, ...]) -> None:
    """Copy rows ``idx`` of the per-episode state of ``target`` from ``source`` (a batch of ``len(idx)``).

    Per-episode state is an array whose first axis is the batch (B in ``target``, ``len(idx)`` in
    ``source``, the other axes equal), alone or in a tuple; ``objects`` name attributes whose own
    attributes are searched the same way.
    """
    def rows(old: Any, new: Any) -> Any:
        if isinstance(old, np.ndarray) and old.ndim and old.shape[0] == B and isinstance(new, np.ndarray) \
                and new.shape == (len(idx),) + old.shape[1:]:
            out = old.copy()
            out[idx] = new
            return out
        return None

    for name, value in list(vars(target).items()):
        if name in skip:
            continue
        new = getattr(source, name, None)
        if name in objects:
            _splice(value, new, idx, B, skip, ())
        elif isinstance(value, tuple) and isinstance(new, tuple) and len(value) == len(new):
            parts = [rows(a, b) for a, b in zip(value, new, strict=True)]
            if value and all(p is not None for p in parts):
                setattr(target, name, tuple(parts))
        else:
            out = rows(value, new)
            if out is not None:
                setattr(target, name, out)
