"""Linear active disturbance rejection control, bandwidth-parameterized (Gao 2003).

Each wheel, decoupled through b0 = An (the nominal input matrix), is ω̇ = f + v with v = An τ
and f the total disturbance (everything the nominal input term does not explain: here the
lumped uncertainty b(ω) + (A − An)τ + d).  A second-order extended state observer estimates
(ẑ1, ẑ2) ≈ (ω, f); the control law is

    v = ṙ − ẑ2 − ω_c (ẑ1 − r),   τ = An⁻¹ v.

The observer is the current discrete ESO of Miklosovic, Radke & Gao (2006) for the ZOH plant
x_{k+1} = Φ x_k + Γ v_k, Φ = [[1, Δ], [0, 1]], Γ = [Δ, 0]:

    z̄_k = Φ z_{k−1} + Γ v_{k−1},   z_k = z̄_k + L (y_k − z̄_k,1),
    L = [1 − β², (1 − β)² / Δ],  β = exp(−ω_o Δ)  (both observer poles at β),

the discrete image of the continuous observer bandwidth ω_o.  Options: ``omega_c`` [rad/s]
controller bandwidth, ``omega_o`` [rad/s] observer bandwidth (Gao's rule of thumb ω_o ≈ 3–5 ω_c).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from controllers.base import ControllerBase
from controllers.search_space import BANDWIDTH_CEILING, OBSERVER_CEILING, Range


class ADRC(ControllerBase):
    """Linear ADRC with a current discrete ESO per wheel (module docstring)."""

    name = "adrc"
    defaults: dict[str, Any] = {"omega_c": 20.0, "omega_o": 80.0}
    search_space = {"omega_c": Range(5.0, BANDWIDTH_CEILING, log=True),
                    "omega_o": Range(10.0, OBSERVER_CEILING, log=True)}

    def _reset_state(self, shape: tuple[int, ...]) -> None:
        self.z: np.ndarray | None = None  # (B, n, 2 wheels, 2 states)
        self.v_prev = np.zeros(shape + (2,))

    def _control(self, omega: np.ndarray, ref: np.ndarray, ref_dot: np.ndarray, last_tau: np.ndarray,
                 truth: np.ndarray | None) -> np.ndarray:
        dt = self.context.control_dt
        beta = np.exp(-self.opt("omega_o") * dt)
        l1, l2 = 1.0 - beta * beta, (1.0 - beta) ** 2 / dt
        if self.z is None:
            self.z = np.stack([omega, np.zeros_like(omega)], -1)
        else:
            v_applied = self.model.accel(last_tau)  # what the saturated torque actually commanded
            z1 = self.z[..., 0] + dt * self.z[..., 1] + dt * v_applied
            z2 = self.z[..., 1]
            innovation = omega - z1
            self.z = np.stack([z1 + l1 * innovation, z2 + l2 * innovation], -1)
        f_hat = self.z[..., 1]
        v = ref_dot - f_hat - self.opt("omega_c") * (self.z[..., 0] - ref)
        self.estimate = f_hat
        return self.model.torque(v)
