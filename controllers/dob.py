"""Nonlinear disturbance observer with the nominal model (Chen, Ballance, Gawthrop & O'Reilly 2000).

For ω̇ = b_n(ω) + An τ + δ, δ everything the nominal model misses, the observer

    δ̂ = z + p(ω),  ż = −l (z + p(ω)) − l (b_n(ω) + An τ),  p(ω) = l ω,

gives δ̂̇ = l (δ − δ̂): a first-order estimate of δ with bandwidth l, without differentiating ω.
Forward Euler at Δ keeps it exact for the sampled plant: δ̂_{k+1} = δ̂_k + lΔ (δ̄_k − δ̂_k),
δ̄_k the mean of δ over the step; stable for 0 < lΔ < 2.  The control law is the nominal
feedback linearization with the estimate removed:

    τ = An⁻¹ ( ṙ − b_n(ω) − δ̂ − k (ω − r) ).

Options: ``k`` [1/s], ``l`` observer gain [1/s].
"""

from __future__ import annotations

from typing import Any

import numpy as np

from controllers.base import ControllerBase
from controllers.search_space import BANDWIDTH_CEILING, OBSERVER_CEILING, Range


class DOB(ControllerBase):
    """Nominal FL plus the nonlinear disturbance observer (module docstring)."""

    name = "dob"
    defaults: dict[str, Any] = {"k": 20.0, "l": 50.0}
    search_space = {"k": Range(5.0, BANDWIDTH_CEILING, log=True), "l": Range(5.0, OBSERVER_CEILING, log=True)}

    def _reset_state(self, shape: tuple[int, ...]) -> None:
        self.z: np.ndarray | None = None
        self.prev: tuple[np.ndarray, np.ndarray] | None = None

    def _control(self, omega: np.ndarray, ref: np.ndarray, ref_dot: np.ndarray, last_tau: np.ndarray,
                 truth: np.ndarray | None) -> np.ndarray:
        dt, gain = self.context.control_dt, self.opt("l")
        if self.z is None:
            self.z = -gain * omega  # δ̂ = 0 at the start
        else:
            w_prev, b_prev = self.prev  # type: ignore[misc]
            delta_prev = self.z + gain * w_prev
            self.z = self.z + dt * (-gain * delta_prev - gain * (b_prev + self.model.accel(last_tau)))
        b = self.model.drift(omega)
        self.prev = (omega, b)
        delta_hat = self.z + gain * omega
        self.estimate = b + delta_hat
        return self.model.torque(ref_dot - b - delta_hat - self.opt("k") * (omega - ref))
