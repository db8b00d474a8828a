"""The one interface every policy of this project implements, and what a controller is told.

Observations are the env's per-agent observations stacked over episodes and robots,
``obs`` shaped ``(B, n, 8)`` (fields in :data:`envs.kernel.OBS_FIELDS`), and actions are
normalized torques ``(B, n, 2)`` in [-1, 1].  The same object drives 1 or 10 000 episodes;
its internal state (integrators, observers, network weights) is allocated at the first
``act`` after ``reset`` and cleared by ``reset``.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Protocol, runtime_checkable

import numpy as np

from envs.dynamics import input_matrix, model_coefficients
from envs.params import PlantParams


@dataclasses.dataclass(frozen=True)
class ControlContext:
    """What a controller is told when built: the sampling, the actuator, the nominal plant."""

    control_dt: float = 0.01
    """Control period Δ [s] (zero-order hold)."""
    torque_limit: float = 0.05
    """Torque that action 1.0 commands [N·m]."""
    nominal: PlantParams = dataclasses.field(default_factory=PlantParams.paper_nominal)
    """The only plant parameters a controller may know (Table 1, nominal column)."""

    def __post_init__(self) -> None:
        if not self.control_dt > 0:
            raise ValueError(f"control_dt must be positive, got {self.control_dt}")
        if not self.torque_limit > 0:
            raise ValueError(f"torque_limit must be positive, got {self.torque_limit}")

    @classmethod
    def from_scenario(cls, scenario: Any, nominal: PlantParams | None = None) -> ControlContext:
        """The context of a controller for ``scenario``: its control period and torque limit.

        The nominal plant is Table 1's unless given: a controller never sees the true parameters.
        """
        return cls(scenario.control_dt, scenario.torque_limit,
                   nominal if nominal is not None else PlantParams.paper_nominal())


@runtime_checkable
class Controller(Protocol):
    """A policy: ``reset`` clears its state, ``act`` maps observations to normalized actions.

    ``uses_ground_truth`` is True only for the oracle, which reads ``truth``
    (``(B, n, 16)`` in :data:`envs.kernel.TRUTH_FIELDS` order); every other policy ignores it.
    ``estimate`` is the lumped uncertainty ω̇ − An·τ [rad/s²] the controller assumed for its last
    action, ``(B, n, 2)``, or None when it forms no such estimate.
    """

    name: str
    uses_ground_truth: bool
    estimate: np.ndarray | None

    def reset(self, seed: int | None = None) -> None:
        """Clear all internal state."""
        ...

    def act(self, obs: np.ndarray, truth: np.ndarray | None = None) -> np.ndarray:
        """Normalized actions ``(B, n, 2)`` for observations ``(B, n, 8)``."""
        ...


class NominalModel:
    """The nominal plant of MODEL.md §1 as a controller sees it (Table 1 nominal column).

    ``An`` (2, 2) and its inverse, and ``drift(ω)`` = b_n(ω) [rad/s²] on arrays ``(..., 2)``.
    """

    def __init__(self, params: PlantParams) -> None:
        self.params = params
        self.An = input_matrix(params)
        self.An_inv = np.linalg.inv(self.An)
        m1, m2, c, _, _ = model_coefficients(*(float(v) for v in params.as_array()))
        self._m1, self._m2, self._c = m1, m2, c

    def drift(self, omega: np.ndarray) -> np.ndarray:
        """b_n(ω), the nominal Coriolis drift, shaped like ``omega``."""
        wR, wL = omega[..., 0], omega[..., 1]
        e = wL - wR
        out = np.empty_like(omega)
        out[..., 0] = self._c * e * (self._m1 * wL + self._m2 * wR)
        out[..., 1] = -self._c * e * (self._m2 * wL + self._m1 * wR)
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


class ControllerBase:
    """Shared plumbing: the context, the nominal model, option checking, observation fields.

    Subclasses set ``name`` and ``defaults`` (option → default value) and implement
    ``_reset_state(shape)`` and ``_control(omega, ref, ref_dot, last_tau, truth) -> tau``.
    Options may be scalars or arrays broadcastable to ``(B, n, 2)`` (one gain set per
    episode, which the tuning script uses to try many gains in one batch).
    """

    name = "base"
    uses_ground_truth = False
    defaults: dict[str, Any] = {}

    def __init__(self, context: ControlContext | None = None, **options: Any) -> None:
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

    def reset(self, seed: int | None = None) -> None:
        """Clear all internal state (it is re-created at the next ``act``)."""
        self._shape = None
        self.estimate = None

    def act(self, obs: np.ndarray, truth: np.ndarray | None = None) -> np.ndarray:
        """Normalized actions ``(B, n, 2)`` for observations ``(B, n, 8)``."""
        obs = np.asarray(obs, dtype=np.float64)
        if obs.ndim != 3 or obs.shape[-1] != 8:
            raise ValueError(f"{self.name}: observations must be shaped (B, n, 8), got {obs.shape}")
        if self._shape != obs.shape[:2]:
            if self._shape is not None:
                raise ValueError(f"{self.name}: observation batch changed from {self._shape} to {obs.shape[:2]} "
                                 f"without reset()")
            self._shape = obs.shape[:2]
            self._reset_state(obs.shape[:2])
        limit = self.context.torque_limit
        tau = self._control(obs[..., 0:2], obs[..., 2:4], obs[..., 4:6], obs[..., 6:8] * limit, truth)
        return np.clip(tau / limit, -1.0, 1.0)

    def _reset_state(self, shape: tuple[int, ...]) -> None:
        """Allocate internal state for ``shape`` = (B, n)."""

    def _control(self, omega: np.ndarray, ref: np.ndarray, ref_dot: np.ndarray, last_tau: np.ndarray,
                 truth: np.ndarray | None) -> np.ndarray:
        """Torques [N·m] ``(B, n, 2)``: measured ω, reference r and ṙ, last applied torque."""
        raise NotImplementedError
