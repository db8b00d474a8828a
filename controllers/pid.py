"""Per-wheel PI(D) with nominal decoupling, feed-forward and back-calculation anti-windup.

In acceleration units, decoupled through the nominal input matrix (e = ω − r):

    a = ṙ − b_n(ω) − kp e − ki ∫e − kd ė_f,   τ = An⁻¹ a,

with ė_f the error derivative through a first-order filter (time constant ``td_filter``).
When τ saturates at ±torque_limit the integrator is corrected by back-calculation
(Åström & Hägglund): ∫e += Δ (e + (a − An τ_sat) / (ki T_t)), tracking time T_t.  The
feed-forward ṙ − b_n(ω) makes this the nominal feedback linearization plus integral action,
the strongest PID a control engineer would field here.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from controllers.base import ControllerBase
from controllers.search_space import BANDWIDTH_CEILING, Range


class PID(ControllerBase):
    """Options: kp [1/s], ki [1/s²], kd [-], td_filter [s], t_track [s] (anti-windup)."""

    name = "pid"
    defaults: dict[str, Any] = {"kp": 20.0, "ki": 100.0, "kd": 0.0, "td_filter": 0.02, "t_track": 0.1}
    search_space = {"kp": Range(5.0, BANDWIDTH_CEILING, log=True), "ki": Range(10.0, 1000.0, log=True),
                    "kd": Range(0.0, 0.05)}  # kd may be 0 (a PI), so linear

    def _reset_state(self, shape: tuple[int, ...]) -> None:
        self.integral = np.zeros(shape + (2,))
        self.deriv = np.zeros(shape + (2,))
        self.prev_error: np.ndarray | None = None

    def _control(self, omega: np.ndarray, ref: np.ndarray, ref_dot: np.ndarray, last_tau: np.ndarray,
                 truth: np.ndarray | None) -> np.ndarray:
        dt = self.context.control_dt
        e = omega - ref
        if self.prev_error is not None:
            alpha = dt / (self.opt("td_filter") + dt)
            self.deriv += alpha * ((e - self.prev_error) / dt - self.deriv)
        self.prev_error = e
        b = self.model.drift(omega)
        ki = self.opt("ki")
        accel = ref_dot - b - self.opt("kp") * e - ki * self.integral - self.opt("kd") * self.deriv
        tau = self.model.torque(accel)
        limit = self.context.torque_limit
        excess = accel - self.model.accel(np.clip(tau, -limit, limit))
        safe_ki = np.where(np.asarray(ki) > 0, ki, 1.0)
        self.integral += dt * (e + np.where(np.asarray(ki) > 0, excess / (safe_ki * self.opt("t_track")), 0.0))
        self.estimate = b + ki * self.integral
        return tau
